//! Corrected SPH operators on a cloud: the renormalisation matrix, the corrected kernel
//! gradient $\nabla^* W_{IJ} = A_I \nabla_I W_{IJ}$ (docs/method.md §3), and the first-order
//! consistent gradient and divergence (docs/method.md §3)
//!
//! $$\langle\nabla f\rangle^*_I = \sum_J V_J (f_J - f_I)\, \nabla^* W_{IJ}, \qquad
//! \langle\nabla\cdot q\rangle^*_I = \sum_J V_J (q_J - q_I)\cdot \nabla^* W_{IJ},$$
//!
//! with $B_I = \sum_J V_J F_{IJ}\, x_{IJ} \otimes x_{IJ}$, $A_I = B_I^{-1}$,
//! $x_{IJ} = r_J - r_I$ and $\nabla_I W_{IJ} = F_{IJ} x_{IJ}$. Both are exact for linear
//! fields at every particle, boundary particles included, on any cloud whose neighbourhoods
//! span $\mathbb{R}^D$.

use crate::cloud::ParticleCloud;
use crate::error::{Error, Result};
use crate::geometry::{dot, inverse, mat_vec, norm, sub, Matrix, Vector};
use crate::kernel::{Kernel, KernelKind};
use crate::neighbours::NeighbourList;
use rayon::prelude::*;

mod one_sided;
mod quadratic;
mod support;
pub use quadratic::{GradientRow, QuadraticGradient, FLUX_DIAGONAL_RATIO, LEBESGUE_LIMIT};
pub use support::{check_support, check_support_of, shepard_sums, INCOMPLETE_SUPPORT};

/// Per-pair kernel weights and corrected gradient weights of a cloud.
#[derive(Clone, Debug)]
pub struct SphOperators<'a, const D: usize> {
    /// The cloud.
    pub cloud: &'a ParticleCloud<D>,
    /// Its neighbour list (radius = kernel support $\cdot h$).
    pub neighbours: &'a NeighbourList,
    /// The kernel.
    pub kernel: KernelKind,
    /// $F_{IJ} = -W'(r_{IJ})/r_{IJ}$, aligned with the neighbour pairs.
    pub weight: Vec<f64>,
    /// $A_I = B_I^{-1}$ per particle.
    pub renormalisation: Vec<Matrix<D>>,
    /// $V_J \nabla^* W_{IJ} = V_J F_{IJ} A_I x_{IJ}$, aligned with the pairs.
    pub gradient_weight: Vec<Vector<D>>,
    /// $\sum_J V_J \nabla^* W_{IJ}$ per particle.
    pub gradient_weight_sum: Vec<Vector<D>>,
    /// The quadratic-exact gradient (see [`SphOperators::with_quadratic_gradient`]); `None`
    /// unless requested.
    pub quadratic_gradient: Option<QuadraticGradient<D>>,
}

/// Which discrete gradient the velocity and the deviatoric part use.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum GradientKind {
    /// The corrected gradient $\langle\nabla f\rangle^*$: exact for linear fields (default).
    #[default]
    Corrected,
    /// Local weighted least squares with a quadratic basis on the SPH neighbourhood: exact for
    /// quadratic fields on any cloud.
    Quadratic,
}

impl std::fmt::Display for GradientKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl GradientKind {
    /// The name used in case files.
    pub fn name(self) -> &'static str {
        match self {
            GradientKind::Corrected => "corrected",
            GradientKind::Quadratic => "quadratic",
        }
    }
}

impl std::str::FromStr for GradientKind {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "corrected" => Ok(GradientKind::Corrected),
            "quadratic" => Ok(GradientKind::Quadratic),
            _ => Err(Error::parameter(
                "gradient",
                format!("unknown gradient `{s}` (expected corrected or quadratic)"),
            )),
        }
    }
}

impl<'a, const D: usize> SphOperators<'a, D> {
    /// Computes the weights; parallel over particles.
    ///
    /// # Errors
    /// [`Error::TooFewNeighbours`] for the first particle with fewer than $D$ neighbours;
    /// [`Error::SingularRenormalisation`] for the first whose neighbours do not span
    /// $\mathbb{R}^D$ (all on a line or a plane).
    pub fn new(
        cloud: &'a ParticleCloud<D>,
        neighbours: &'a NeighbourList,
        kernel: &KernelKind,
    ) -> Result<Self> {
        let x = &cloud.positions;
        if let Some(i) = (0..cloud.len()).find(|&i| neighbours.row(i).len() < D) {
            return Err(Error::TooFewNeighbours {
                particle: i,
                position: x[i].to_vec(),
                neighbours: neighbours.row(i).len(),
                needed: D,
            });
        }
        let v = &cloud.volumes;
        let mut weight = vec![0.0; neighbours.pairs()];
        neighbours.par_map_rows(&mut weight, |i, w| {
            for (slot, &j) in w.iter_mut().zip(neighbours.row(i)) {
                let (j, h) = (j as usize, cloud.pair_smoothing_length(i, j as usize));
                *slot = kernel.weight::<D>(norm(&sub(&x[j], &x[i])), h);
            }
        });
        // the lowest singular particle, whatever order the threads met them in
        let singular = std::sync::atomic::AtomicUsize::new(usize::MAX);
        let renormalisation: Vec<Matrix<D>> = (0..cloud.len())
            .into_par_iter()
            .map(|i| {
                let mut b = [[0.0; D]; D];
                for (&j, &f) in neighbours.row(i).iter().zip(&weight[neighbours.range(i)]) {
                    let j = j as usize;
                    let xij = sub(&x[j], &x[i]);
                    let s = v[j] * f;
                    for r in 0..D {
                        for c in 0..D {
                            b[r][c] += s * xij[r] * xij[c];
                        }
                    }
                }
                inverse(&b).unwrap_or_else(|| {
                    singular.fetch_min(i, std::sync::atomic::Ordering::Relaxed);
                    [[f64::NAN; D]; D]
                })
            })
            .collect();
        let i = singular.into_inner();
        if i != usize::MAX {
            return Err(Error::SingularRenormalisation {
                particle: i,
                position: x[i].to_vec(),
                neighbours: neighbours.row(i).len(),
            });
        }
        let mut gradient_weight = vec![[0.0; D]; neighbours.pairs()];
        neighbours.par_map_rows(&mut gradient_weight, |i, out| {
            let a = &renormalisation[i];
            let w = &weight[neighbours.range(i)];
            for ((slot, &j), &f) in out.iter_mut().zip(neighbours.row(i)).zip(w) {
                let j = j as usize;
                let g = mat_vec(a, &sub(&x[j], &x[i]));
                *slot = std::array::from_fn(|k| v[j] * f * g[k]);
            }
        });
        let gradient_weight_sum = (0..cloud.len())
            .into_par_iter()
            .map(|i| {
                let mut s = [0.0; D];
                for g in &gradient_weight[neighbours.range(i)] {
                    for k in 0..D {
                        s[k] += g[k];
                    }
                }
                s
            })
            .collect();
        Ok(Self {
            cloud,
            neighbours,
            kernel: *kernel,
            weight,
            renormalisation,
            gradient_weight,
            gradient_weight_sum,
            quadratic_gradient: None,
        })
    }

    /// Row `k` of the gradient of `kind` (the corrected one if the quadratic one was not
    /// built): its columns and their weights, $G_K f = \sum_L w_L (f_L - f_K)$. The corrected
    /// gradient's row is the neighbour row; a widened quadratic row reaches further.
    #[inline]
    pub fn gradient_row(&self, kind: GradientKind, k: usize) -> (&[u32], &[Vector<D>]) {
        match (kind, &self.quadratic_gradient) {
            (GradientKind::Quadratic, Some(q)) => q.row(self.neighbours, k),
            _ => (
                self.neighbours.row(k),
                &self.gradient_weight[self.neighbours.range(k)],
            ),
        }
    }

    /// The gradient of `kind` at every particle.
    pub fn gradient_of_kind(&self, f: &[f64], kind: GradientKind) -> Vec<Vector<D>> {
        self.gradient_by_rows(f, |i| self.gradient_row(kind, i))
    }

    /// The gradient of `f` at every particle from the rows `row(i)` (columns and weights,
    /// $G_i f = \sum_L w_L (f_L - f_i)$).
    pub fn gradient_by_rows<'r>(
        &self,
        f: &[f64],
        row: impl Fn(usize) -> (&'r [u32], &'r [Vector<D>]) + Sync,
    ) -> Vec<Vector<D>> {
        assert_eq!(f.len(), self.len(), "gradient: field length");
        (0..self.len())
            .into_par_iter()
            .map(|i| {
                let mut g = [0.0; D];
                let (columns, weights) = row(i);
                for (&j, wj) in columns.iter().zip(weights) {
                    let df = f[j as usize] - f[i];
                    for k in 0..D {
                        g[k] += wj[k] * df;
                    }
                }
                g
            })
            .collect()
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.cloud.len()
    }

    /// True if the cloud is empty.
    pub fn is_empty(&self) -> bool {
        self.cloud.is_empty()
    }

    /// $x_{IJ} = r_J - r_I$.
    #[inline]
    pub fn offset(&self, i: usize, j: usize) -> Vector<D> {
        sub(&self.cloud.positions[j], &self.cloud.positions[i])
    }

    /// The corrected gradient $\langle\nabla f\rangle^*$ at every particle.
    pub fn gradient(&self, f: &[f64]) -> Vec<Vector<D>> {
        self.gradient_of_kind(f, GradientKind::Corrected)
    }

    /// The corrected divergence $\langle\nabla\cdot q\rangle^*$ at every particle.
    pub fn divergence(&self, q: &[Vector<D>]) -> Vec<f64> {
        assert_eq!(q.len(), self.len(), "divergence: field length");
        (0..self.len())
            .into_par_iter()
            .map(|i| {
                let mut s = 0.0;
                for (&j, w) in self
                    .neighbours
                    .row(i)
                    .iter()
                    .zip(&self.gradient_weight[self.neighbours.range(i)])
                {
                    let dq = sub(&q[j as usize], &q[i]);
                    s += dot(w, &dq);
                }
                s
            })
            .collect()
    }

    /// $F^*_{IJ} = F_{IJ}\, e_{IJ}\cdot A_I e_{IJ}$ for the neighbours of `i`, in row order,
    /// computed on the fly (not stored: at 10⁷ particles the array would take 1.6 GB).
    pub fn corrected_weights(&self, i: usize) -> impl Iterator<Item = f64> + '_ {
        self.corrected_weight_parts(i)
            .map(|(num, r2)| if r2 > 0.0 { num / r2 } else { 0.0 })
    }

    /// [`SphOperators::corrected_weights`] before its division: $(F_{IJ}\, x_{IJ}\cdot A_I
    /// x_{IJ},\ |x_{IJ}|^2)$ for the neighbours of `i`, in row order, so that a scheme can fold
    /// the division into one of its own. $F^*_{IJ}$ is the quotient, or 0 where $|x_{IJ}| = 0$.
    pub fn corrected_weight_parts(&self, i: usize) -> impl Iterator<Item = (f64, f64)> + '_ {
        let a = &self.renormalisation[i];
        self.neighbours
            .row(i)
            .iter()
            .zip(&self.weight[self.neighbours.range(i)])
            .map(move |(&j, &f)| {
                let xij = self.offset(i, j as usize);
                (f * dot(&xij, &mat_vec(a, &xij)), dot(&xij, &xij))
            })
    }

    /// Schwaiger's corrected moments at particle `i` (docs/method.md §3): the corrected weights
    /// $F^*_{IJ} = F_{IJ}\, e_{IJ}\cdot A_I e_{IJ}$ (written to `fstar`, aligned with row `i`),
    /// $N^*_I = 2\sum_J V_J F^*_{IJ} x_{IJ}$ and $\tau_I = \operatorname{tr}(\Gamma^{*-1}_I)/D$.
    ///
    /// Returns `None` for $\tau$ if $\Gamma^*_I$ is singular.
    pub fn corrected_moments(&self, i: usize, fstar: &mut Vec<f64>) -> (Vector<D>, Option<f64>) {
        fstar.clear();
        let a = &self.renormalisation[i];
        let v = &self.cloud.volumes;
        let mut n = [0.0; D];
        let mut gamma = [[0.0; D]; D];
        for (&j, &f) in self
            .neighbours
            .row(i)
            .iter()
            .zip(&self.weight[self.neighbours.range(i)])
        {
            let j = j as usize;
            let xij = self.offset(i, j);
            let r2 = dot(&xij, &xij);
            let fs = if r2 > 0.0 {
                f * dot(&xij, &mat_vec(a, &xij)) / r2
            } else {
                0.0
            };
            fstar.push(fs);
            let s = v[j] * fs;
            for r in 0..D {
                n[r] += 2.0 * s * xij[r];
                for c in 0..D {
                    gamma[r][c] += s * xij[r] * xij[c];
                }
            }
        }
        let tau = inverse(&gamma).map(|g| crate::geometry::trace(&g) / D as f64);
        (n, tau)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cloud::{lattice, Distribution};
    use crate::geometry::Aabb;
    use crate::kernel::KernelKind;
    use crate::neighbours::cell_grid;

    fn check_linear_exactness<const D: usize>(dist: Distribution, n: usize, kernel: KernelKind) {
        let cloud = lattice::<D>(&Aabb::unit(), n, 1.3, dist).unwrap();
        let nl = cell_grid(&cloud.positions, kernel.support() * cloud.smoothing_length);
        let ops = SphOperators::new(&cloud, &nl, &kernel).unwrap();
        let c: [f64; D] = std::array::from_fn(|k| 0.7 - 1.3 * k as f64);
        let f: Vec<f64> = cloud.positions.iter().map(|p| 2.0 + dot(&c, p)).collect();
        for (i, g) in ops.gradient(&f).iter().enumerate() {
            for k in 0..D {
                assert!(
                    (g[k] - c[k]).abs() <= 1e-10 * 1.3,
                    "{dist} D={D} particle {i}: {g:?}"
                );
            }
        }
        // q(x) = B x + b is linear: divergence tr(B) at every particle
        let q: Vec<[f64; D]> = cloud
            .positions
            .iter()
            .map(|p| std::array::from_fn(|k| 0.3 + (k as f64 + 1.0) * p[k] + 0.5 * p[(k + 1) % D]))
            .collect();
        let tr: f64 = (1..=D).map(|k| k as f64).sum::<f64>() + if D == 1 { 0.5 } else { 0.0 };
        for (i, d) in ops.divergence(&q).iter().enumerate() {
            assert!(
                (d - tr).abs() <= 1e-10 * tr,
                "{dist} D={D} particle {i}: {d} vs {tr}"
            );
        }
    }

    #[test]
    fn gradient_and_divergence_are_exact_for_linear_fields_everywhere() {
        for kernel in KernelKind::ALL {
            for dist in [
                Distribution::Uniform,
                Distribution::Jitter {
                    amplitude: 0.3,
                    seed: 3,
                },
                Distribution::Smooth { amplitude: 0.05 },
            ] {
                check_linear_exactness::<1>(dist, 20, kernel);
                check_linear_exactness::<2>(dist, 12, kernel);
                check_linear_exactness::<3>(dist, 6, kernel);
            }
        }
    }

    #[test]
    fn quadratic_gradient_is_exact_for_quadratics_on_distorted_clouds() {
        let cloud = lattice::<2>(
            &Aabb::unit(),
            14,
            1.3,
            Distribution::Jitter {
                amplitude: 0.3,
                seed: 2,
            },
        )
        .unwrap();
        let nl = cell_grid(&cloud.positions, 2.0 * cloud.smoothing_length);
        let ops = SphOperators::new(&cloud, &nl, &KernelKind::CubicSpline)
            .unwrap()
            .with_quadratic_gradient();
        let f: Vec<f64> = cloud
            .positions
            .iter()
            .map(|p| 1.0 + p[0] - 2.0 * p[1] + p[0] * p[0] - 3.0 * p[0] * p[1] + 0.5 * p[1] * p[1])
            .collect();
        let g = ops.gradient_of_kind(&f, GradientKind::Quadratic);
        let g1 = ops.gradient(&f);
        let (mut worst, mut worst1) = (0.0f64, 0.0f64);
        for (i, p) in cloud.positions.iter().enumerate() {
            let exact = [1.0 + 2.0 * p[0] - 3.0 * p[1], -2.0 - 3.0 * p[0] + p[1]];
            for k in 0..2 {
                worst = worst.max((g[i][k] - exact[k]).abs());
                worst1 = worst1.max((g1[i][k] - exact[k]).abs());
            }
        }
        assert_eq!(ops.quadratic_gradient.as_ref().unwrap().fallbacks, 0);
        assert!(worst < 1e-9, "quadratic gradient error {worst:e}");
        assert!(
            worst1 > 1e-3,
            "corrected gradient should not be exact here ({worst1:e})"
        );
    }

    #[test]
    fn interior_moments_are_trivial_on_a_lattice() {
        let cloud = lattice::<2>(&Aabb::unit(), 20, 1.3, Distribution::Uniform).unwrap();
        let k = KernelKind::CubicSpline;
        let nl = cell_grid(&cloud.positions, 2.0 * cloud.smoothing_length);
        let ops = SphOperators::new(&cloud, &nl, &k).unwrap();
        let mid = 10 + 21 * 10;
        let mut fs = Vec::new();
        let (n, tau) = ops.corrected_moments(mid, &mut fs);
        assert!(n.iter().all(|c| c.abs() < 1e-10), "{n:?}");
        assert!((tau.unwrap() - 1.0).abs() < 1e-12);
        // Shepard sum: sum_J V_J W_IJ + V_I W(0) ~ 1 in the interior of a lattice
        let h = cloud.smoothing_length;
        let s: f64 = nl
            .row(mid)
            .iter()
            .map(|&j| {
                cloud.volumes[j as usize] * k.value::<2>(norm(&ops.offset(mid, j as usize)), h)
            })
            .sum::<f64>()
            + cloud.volumes[mid] * k.value::<2>(0.0, h);
        assert!((s - 1.0).abs() < 0.01, "Shepard sum {s}");
    }

    #[test]
    fn isolated_particle_is_reported() {
        let mut cloud = lattice::<2>(&Aabb::unit(), 4, 1.3, Distribution::Uniform).unwrap();
        cloud.positions.push([3.0, 3.0]);
        cloud.volumes.push(0.01);
        cloud.kinds.push(crate::cloud::ParticleKind::Interior);
        cloud.faces.push(0);
        let nl = cell_grid(&cloud.positions, 2.0 * cloud.smoothing_length);
        let e = SphOperators::new(&cloud, &nl, &KernelKind::CubicSpline).unwrap_err();
        assert!(
            e.to_string().contains("particle 25") && e.to_string().contains("0 neighbours"),
            "{e}"
        );
        assert!(e.is_input_error());
    }
}
