//! Seeded lognormal random media: $M(r) = e^{Y(r)}\,T(r)$ with $Y$ a stationary Gaussian random
//! field of mean $\mu$, variance $\sigma^2$ and Gaussian covariance
//! $C(d) = \sigma^2 \exp\!\big(-\tfrac12 \sum_k d_k^2 / \ell_k^2\big)$ (one correlation length per
//! axis: anisotropic correlation), for SPE10-like heterogeneity tests.
//!
//! $Y$ is the randomised spectral (random Fourier feature) sum
//! $Y(r) = \mu + \sigma\sqrt{2/K}\sum_{k=1}^{K} \cos(\omega_k\cdot r + \varphi_k)$,
//! $\omega_{k,j} \sim N(0, 1/\ell_j^2)$, $\varphi_k \sim U[0, 2\pi)$: Gaussian in the limit of many
//! modes, with exactly the covariance $C$ in expectation, evaluable at any point (no grid), and
//! the same at a particle whatever the cloud. Seeded with ChaCha8: reproducible everywhere.

use crate::error::{Error, Result};
use crate::geometry::Point;
use rand::{Rng, SeedableRng};

/// Parameters of a lognormal field.
#[derive(Clone, Debug, PartialEq)]
pub struct LognormalParams<const D: usize> {
    /// $\mu$, the mean of $\log$ of the factor.
    pub mean: f64,
    /// $\sigma^2$, the variance of $\log$ of the factor.
    pub variance: f64,
    /// $\ell_k$ per axis.
    pub correlation_length: [f64; D],
    /// Number of Fourier modes $K$ (default 1000 (anisph's choice)).
    pub modes: usize,
    /// Seed.
    pub seed: u64,
}

/// A realisation of $Y$.
#[derive(Clone, Debug)]
pub struct LognormalField<const D: usize> {
    params: LognormalParams<D>,
    frequencies: Vec<[f64; D]>,
    phases: Vec<f64>,
}

/// The most Fourier modes a field may have: each costs a cosine per particle (10⁶ modes on 10⁶
/// particles is already 10¹² cosines).
pub const MAX_MODES: usize = 1_000_000;

impl<const D: usize> LognormalField<D> {
    /// Draws the modes.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for a negative variance, a non-positive correlation length or
    /// zero modes.
    pub fn new(params: LognormalParams<D>) -> Result<Self> {
        if !(params.variance.is_finite() && params.variance >= 0.0 && params.mean.is_finite()) {
            return Err(Error::parameter(
                "random.variance",
                format!(
                    "needs a finite mean and a variance >= 0, got mean {}, variance {}",
                    params.mean, params.variance
                ),
            ));
        }
        if let Some(l) = params
            .correlation_length
            .iter()
            .find(|l| !(l.is_finite() && **l > 0.0))
        {
            return Err(Error::parameter(
                "random.correlation_length",
                format!("must be positive, got {l}"),
            ));
        }
        if !(1..=MAX_MODES).contains(&params.modes) {
            return Err(Error::parameter(
                "random.modes",
                format!("must be between 1 and {MAX_MODES}, got {}", params.modes),
            ));
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(params.seed);
        let mut frequencies = Vec::with_capacity(params.modes);
        let mut phases = Vec::with_capacity(params.modes);
        for _ in 0..params.modes {
            frequencies.push(std::array::from_fn(|k| {
                standard_normal(&mut rng) / params.correlation_length[k]
            }));
            phases.push(rng.random_range(0.0..std::f64::consts::TAU));
        }
        Ok(Self {
            params,
            frequencies,
            phases,
        })
    }

    /// The parameters.
    pub fn params(&self) -> &LognormalParams<D> {
        &self.params
    }

    /// $Y(r)$.
    pub fn log_value(&self, r: &Point<D>) -> f64 {
        let s: f64 = self
            .frequencies
            .iter()
            .zip(&self.phases)
            .map(|(w, phi)| {
                let arg: f64 = (0..D).map(|k| w[k] * r[k]).sum::<f64>() + phi;
                arg.cos()
            })
            .sum();
        self.params.mean + (self.params.variance * 2.0 / self.frequencies.len() as f64).sqrt() * s
    }

    /// $e^{Y(r)}$.
    pub fn value(&self, r: &Point<D>) -> f64 {
        self.log_value(r).exp()
    }
}

/// Box–Muller.
fn standard_normal(rng: &mut impl Rng) -> f64 {
    let u1: f64 = 1.0 - rng.random_range(0.0..1.0); // (0, 1]
    let u2: f64 = rng.random_range(0.0..1.0);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field(l: [f64; 2], seed: u64) -> LognormalField<2> {
        LognormalField::new(LognormalParams {
            mean: 0.5,
            variance: 2.0,
            correlation_length: l,
            modes: 1000,
            seed,
        })
        .unwrap()
    }

    /// Sample statistics over a domain much larger than the correlation length.
    #[test]
    fn mean_variance_and_correlation_match_the_parameters() {
        let f = field([0.05, 0.05], 3);
        let pts: Vec<[f64; 2]> = (0..200)
            .flat_map(|i| (0..200).map(move |j| [i as f64 * 0.025, j as f64 * 0.025]))
            .collect();
        let y: Vec<f64> = pts.iter().map(|p| f.log_value(p)).collect();
        let n = y.len() as f64;
        let mean = y.iter().sum::<f64>() / n;
        let var = y.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
        assert!((mean - 0.5).abs() < 0.1, "mean {mean}");
        assert!((var - 2.0).abs() < 0.3, "variance {var}");
        // correlation at lag l along x: exp(-1/2)
        let lag: Vec<(f64, f64)> = pts
            .iter()
            .map(|p| {
                (
                    f.log_value(p) - mean,
                    f.log_value(&[p[0] + 0.05, p[1]]) - mean,
                )
            })
            .collect();
        let rho = lag.iter().map(|(a, b)| a * b).sum::<f64>() / n / var;
        assert!((rho - (-0.5f64).exp()).abs() < 0.08, "correlation {rho}");
    }

    #[test]
    fn anisotropic_correlation_is_longer_along_the_longer_axis() {
        let f = field([0.2, 0.02], 5);
        let pts: Vec<[f64; 2]> = (0..100)
            .flat_map(|i| (0..100).map(move |j| [i as f64 * 0.1, j as f64 * 0.1]))
            .collect();
        let corr = |d: [f64; 2]| {
            pts.iter()
                .map(|p| (f.log_value(p) - 0.5) * (f.log_value(&[p[0] + d[0], p[1] + d[1]]) - 0.5))
                .sum::<f64>()
                / pts.len() as f64
                / 2.0
        };
        let (along, across) = (corr([0.05, 0.0]), corr([0.0, 0.05]));
        assert!(
            along > 0.8 && across < 0.1,
            "along {along}, across {across}"
        );
    }

    #[test]
    fn seeded_and_reproducible() {
        let (a, b, c) = (
            field([0.1, 0.1], 1),
            field([0.1, 0.1], 1),
            field([0.1, 0.1], 2),
        );
        let p = [0.3, 0.7];
        assert_eq!(a.value(&p), b.value(&p));
        assert_ne!(a.value(&p), c.value(&p));
        assert!(LognormalField::new(LognormalParams {
            correlation_length: [0.0, 1.0],
            ..a.params().clone()
        })
        .is_err());
    }
}
