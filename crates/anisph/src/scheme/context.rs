//! [`SchemeContext`]'s construction and its pair mobilities.

use super::SchemeContext;
use crate::error::{Error, Result};
use crate::geometry::{Matrix, SymTensor, Vector};
use crate::operators::SphOperators;
use rayon::prelude::*;

impl<'a, const D: usize> SchemeContext<'a, D> {
    /// Splits the mobility and computes the corrected moments; parallel over particles.
    ///
    /// # Errors
    /// [`Error::SingularRenormalisation`] if $\Gamma^*_I$ is singular at a particle.
    pub fn new(ops: &'a SphOperators<'a, D>, mobility: &[SymTensor<D>]) -> Result<Self> {
        assert_eq!(mobility.len(), ops.len(), "one tensor per particle");
        let spherical: Vec<f64> = mobility.iter().map(SymTensor::spherical).collect();
        let deviatoric: Vec<Matrix<D>> = mobility.iter().map(SymTensor::deviatoric).collect();
        let anisotropic = deviatoric
            .iter()
            .zip(&spherical)
            .any(|(d, s)| d.iter().flatten().any(|v| v.abs() > 1e-14 * s));
        // F*_IJ itself is not stored (SphOperators::corrected_weights recomputes it)
        let moments: Vec<(Vector<D>, Option<f64>)> = (0..ops.len())
            .into_par_iter()
            .map_init(Vec::new, |fs, i| ops.corrected_moments(i, fs))
            .collect();
        let mut boundary_vector = Vec::with_capacity(ops.len());
        let mut normalisation = Vec::with_capacity(ops.len());
        for (i, (n, tau)) in moments.into_iter().enumerate() {
            boundary_vector.push(n);
            normalisation.push(tau.ok_or_else(|| Error::SingularRenormalisation {
                particle: i,
                position: ops.cloud.positions[i].to_vec(),
                neighbours: ops.neighbours.row(i).len(),
            })?);
        }
        Ok(Self {
            ops,
            spherical,
            deviatoric,
            boundary_vector,
            normalisation,
            seibold: None,
            tensor_normalisation: None,
            gradient: crate::operators::GradientKind::default(),
            pair_spherical: None,
            anisotropic,
        })
    }

    /// True if $M_D \ne 0$ somewhere.
    pub fn is_anisotropic(&self) -> bool {
        self.anisotropic
    }

    /// The pair's effective spherical mobility and the mobility that multiplies the
    /// first-moment (boundary-vector) term of the corrected schemes: $m_S(I)$, except for a
    /// pair across a jump, where it is the pair's line-harmonic mean $2M^{\rm eff}_S$, so that
    /// the term estimates the continuous normal flux $m\nabla p$ instead of $m_I$ times a
    /// gradient taken across the kink of $p$.
    #[inline]
    pub fn pair_mobilities(&self, i: usize, j: usize) -> (f64, f64) {
        if let Some(p) = &self.pair_spherical {
            let row = self.ops.neighbours.row(i);
            if let Ok(k) = row.binary_search(&(j as u32)) {
                return p[self.ops.neighbours.range(i).start + k];
            }
        }
        two_point_mobilities(self.spherical[i], self.spherical[j])
    }

    /// [`SchemeContext::pair_mobilities`] for every neighbour of `i`, in row order, each pair's
    /// slot read directly rather than searched for in the row.
    pub fn row_pair_mobilities(&self, i: usize) -> impl Iterator<Item = (f64, f64)> + '_ {
        let nl = self.ops.neighbours;
        let pairs = self.pair_spherical.as_deref().map(|p| &p[nl.range(i)]);
        let (m, a) = (&self.spherical, self.spherical[i]);
        nl.row(i)
            .iter()
            .enumerate()
            .map(move |(k, &j)| match pairs {
                Some(p) => p[k],
                None => two_point_mobilities(a, m[j as usize]),
            })
    }

    /// For a medium whose mobility jumps (layers): replaces the two-point harmonic mean of
    /// each pair whose end values differ by more than 1 % with half the harmonic mean along the
    /// segment, $\tfrac12\big(\int_0^1 ds / m_S(r_I + s\,r_{JI})\big)^{-1}$, the series
    /// resistance of the layers the segment crosses. Each jump is located by bisection on
    /// `spherical_at` (8 sub-intervals, 50 halvings) and the smooth pieces are integrated by
    /// 3-point Gauss–Legendre. For smooth fields it agrees with the two-point mean to $O(h^2)$,
    /// and where the interface sits at the midpoint of the pair it equals it. The same pairs get
    /// the flux-consistent first-moment mobility of [`SchemeContext::pair_mobilities`]; without
    /// it the corrected schemes do not converge across a jump on jittered clouds (measured:
    /// errors that stall or grow from n = 60 to 140).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming `problem.tensor` where $m_S$ is not positive (or not
    /// finite) at a point the segment samples: M must be positive definite everywhere in the
    /// domain, not only at the particles.
    pub fn with_line_harmonic_mobility(
        mut self,
        spherical_at: impl Fn(&[f64; D]) -> f64 + Sync,
    ) -> Result<Self> {
        let ops = self.ops;
        let x = &ops.cloud.positions;
        // where m_S is not positive: the first pair (i, j) in order, whatever the threads did
        let bad = std::sync::Mutex::new(None::<((usize, usize), [f64; D], f64)>);
        let per_row: Vec<Vec<(f64, f64)>> = (0..ops.len())
            .into_par_iter()
            .map(|i| {
                ops.neighbours
                    .row(i)
                    .iter()
                    .map(|&j| {
                        let j = j as usize;
                        let (a, b) = (self.spherical[i], self.spherical[j]);
                        if (a - b).abs() <= 0.01 * a.max(b) {
                            return two_point_mobilities(a, b);
                        }
                        let at = |s: f64| -> f64 {
                            let p: [f64; D] =
                                std::array::from_fn(|k| x[i][k] + s * (x[j][k] - x[i][k]));
                            let m = spherical_at(&p);
                            if !(m.is_finite() && m > 0.0) {
                                let mut first = bad.lock().unwrap_or_else(|e| e.into_inner());
                                if first.as_ref().is_none_or(|f| (i, j) < f.0) {
                                    *first = Some(((i, j), p, m));
                                }
                            }
                            m
                        };
                        let harmonic = 1.0 / line_resistance(&at);
                        (0.5 * harmonic, harmonic)
                    })
                    .collect()
            })
            .collect();
        if let Some((_, p, m)) = bad.into_inner().unwrap_or_else(|e| e.into_inner()) {
            return Err(Error::parameter(
                "problem.tensor",
                format!(
                    "its spherical part tr M / D is {m:.3e} at {} (between two particles; the harmonic mean across a jump samples the segment): M must be positive definite everywhere in the domain, not only at the particles",
                    crate::error::fmt_point(&p)
                ),
            ));
        }
        self.pair_spherical = Some(per_row.into_iter().flatten().collect());
        Ok(self)
    }
}

/// The deck's harmonic mean $m_I m_J / (m_I + m_J)$ of a pair and its first-moment mobility
/// $m_I$ (see [`SchemeContext::pair_mobilities`]).
#[inline]
fn two_point_mobilities(a: f64, b: f64) -> (f64, f64) {
    (a * b / (a + b), a)
}

/// $\int_0^1 ds / m(s)$ for a piecewise smooth $m > 0$ with jumps.
fn line_resistance(m: &impl Fn(f64) -> f64) -> f64 {
    const GAUSS: [(f64, f64); 3] = [
        (-0.774_596_669_241_483_4, 5.0 / 9.0),
        (0.0, 8.0 / 9.0),
        (0.774_596_669_241_483_4, 5.0 / 9.0),
    ];
    let smooth = |lo: f64, hi: f64| -> f64 {
        let (c, r) = (0.5 * (lo + hi), 0.5 * (hi - lo));
        GAUSS.iter().map(|(t, w)| w * r / m(c + r * t)).sum()
    };
    let pieces = 8;
    let mut total = 0.0;
    for k in 0..pieces {
        let (lo, hi) = (k as f64 / pieces as f64, (k + 1) as f64 / pieces as f64);
        // sample just inside the ends so a jump exactly at an end is not split
        let (ml, mh) = (m(lo + 1e-12), m(hi - 1e-12));
        if (ml - mh).abs() <= 0.01 * ml.max(mh) {
            total += smooth(lo, hi);
            continue;
        }
        // bisect for the jump (harmless on a steep smooth stretch: the pieces still cover it)
        let (mut a, mut b) = (lo, hi);
        for _ in 0..50 {
            let c = 0.5 * (a + b);
            if (m(c) - ml).abs() < (m(c) - mh).abs() {
                a = c;
            } else {
                b = c;
            }
        }
        total += smooth(lo, a) + smooth(b, hi);
    }
    total
}
