//! The quadratic-exact gradient (docs/method.md §6): at each particle the weighted
//! least-squares fit $f_L - f_K \approx g\cdot x_{KL} + \tfrac12 x_{KL}\cdot H x_{KL}$, whose
//! $g$ is exact for quadratic $f$ wherever the fit is well posed.
//!
//! The fit is first made on the kernel support with the weights $V_L F_{KL}$. Its quality is
//! measured by the row's Lebesgue constant $\Lambda_K = \sum_L |w_L|\,|x_{KL}|$, the factor by
//! which the row can amplify the data: about 2 in the interior and 6–8 at boundary particles of
//! lattices and jittered clouds, but 10² to 10⁴, growing as $h$ falls, at boundary particles of
//! a smoothly stretched cloud, where the one-sided support holds fewer than three layers of
//! particles in the normal direction (measured on the smooth map $\delta = 0.1$, κ = 1.3:
//! gradient errors of $O(1)$ there, and a deviatoric truncation error of $O(1/h)$). Where
//! $\Lambda_K >$ [`LEBESGUE_LIMIT`] the row is refitted on a widened neighbourhood: the
//! particles within 1.5, then 2 times the kernel's support radius among the neighbours of its
//! neighbours, with the kernel's weights at a smoothing length widened by the same factor. The
//! first widened fit under the limit is kept, else the best of all. Rows where no fit is well
//! posed keep the corrected gradient and are counted.

use super::SphOperators;
use crate::geometry::{dot, norm, Vector};
use crate::kernel::Kernel;
use crate::linalg::solve_small;
use crate::neighbours::NeighbourList;
use rayon::prelude::*;

/// The largest Lebesgue constant $\Lambda_K$ accepted for a fit on the kernel support before
/// the row is widened. Measured maxima: 2.0–3.3 at interior particles, 6.1 (lattice) to 7.8
/// (jitter ε = 0.3) at boundary particles of the deck's clouds; 147–10⁴ where the fit fails
/// (boundary particles of the smooth map δ = 0.1). The limit sits well between the two.
pub const LEBESGUE_LIMIT: f64 = 20.0;

/// The least diagonal ratio $\rho$ of a flux row's gradient accepted before it is refitted
/// (see [`SphOperators::flux_gradient_row`]). Measured on the jittered plate with holes
/// (ε = 0.3, seeds 7–9, n = 80): median 0.33, 95th percentile 0.52, and 4–7 of its 108 flux
/// rows at or below 0; a lattice's one-sided difference has 0.6.
pub const FLUX_DIAGONAL_RATIO: f64 = 0.1;

/// The radii tried for a widened fit, in units of the kernel's support radius.
const WIDENING: [f64; 2] = [1.5, 2.0];

/// One row of a gradient fitted on its own columns: $G_K f = \sum_L w_L (f_L - f_K)$.
#[derive(Clone, Debug, PartialEq)]
pub struct GradientRow<const D: usize> {
    /// The columns $L$, ascending.
    pub columns: Vec<u32>,
    /// Their weights $w_L$.
    pub weights: Vec<Vector<D>>,
    /// $\Lambda_K = \sum_L |w_L|\,|x_{KL}|$.
    pub lebesgue: f64,
}

/// The quadratic-exact gradient of a cloud: weights aligned with the neighbour pairs, and the
/// rows that were fitted on a widened neighbourhood.
#[derive(Clone, Debug)]
pub struct QuadraticGradient<const D: usize> {
    /// Aligned with the neighbour pairs (the corrected weights at rows that fell back, unused
    /// at widened rows).
    weights: Vec<Vector<D>>,
    /// Per particle, its index in `widened`, or `u32::MAX` (empty if no row was widened).
    widened_of: Vec<u32>,
    widened: Vec<GradientRow<D>>,
    /// Rows where no fit was well posed and the corrected gradient is used.
    pub fallbacks: usize,
}

impl<const D: usize> QuadraticGradient<D> {
    /// Row `k`: its columns and weights.
    #[inline]
    pub fn row<'s>(&'s self, nl: &'s NeighbourList, k: usize) -> (&'s [u32], &'s [Vector<D>]) {
        match self.widened_of.get(k) {
            Some(&w) if w != u32::MAX => {
                let r = &self.widened[w as usize];
                (&r.columns, &r.weights)
            }
            _ => (nl.row(k), &self.weights[nl.range(k)]),
        }
    }

    /// Rows fitted on a widened neighbourhood.
    pub fn widened_rows(&self) -> usize {
        self.widened.len()
    }
}

/// How row `i` was fitted.
enum Fitted<const D: usize> {
    /// On the kernel support (weights aligned with the neighbour row).
    Support(Vec<Vector<D>>),
    /// On a widened neighbourhood.
    Widened(GradientRow<D>),
}

impl<const D: usize> SphOperators<'_, D> {
    /// Adds the quadratic-exact gradient (see the module), fitted at every particle in parallel.
    pub fn with_quadratic_gradient(mut self) -> Self {
        let rows: Vec<Option<Fitted<D>>> = (0..self.len())
            .into_par_iter()
            .map(|i| self.fit_row(i))
            .collect();
        let nl = self.neighbours;
        let mut weights = Vec::with_capacity(self.gradient_weight.len());
        let (mut widened_of, mut widened, mut fallbacks) = (Vec::new(), Vec::new(), 0);
        for (i, r) in rows.into_iter().enumerate() {
            match r {
                Some(Fitted::Support(w)) => weights.extend(w),
                Some(Fitted::Widened(row)) => {
                    if widened_of.is_empty() {
                        widened_of = vec![u32::MAX; self.len()];
                    }
                    widened_of[i] = widened.len() as u32;
                    widened.push(row);
                    weights.extend_from_slice(&self.gradient_weight[nl.range(i)]);
                }
                None => {
                    fallbacks += 1;
                    weights.extend_from_slice(&self.gradient_weight[nl.range(i)]);
                }
            }
        }
        self.quadratic_gradient = Some(QuadraticGradient {
            weights,
            widened_of,
            widened,
            fallbacks,
        });
        self
    }

    /// The quadratic-exact gradient's row at particle `i` as [`SphOperators::with_quadratic_gradient`]
    /// fits it, or `None` where no fit is well posed.
    pub fn quadratic_gradient_row(&self, i: usize) -> Option<GradientRow<D>> {
        match self.fit_row(i)? {
            Fitted::Support(weights) => {
                Some(self.gradient_row_of(i, self.neighbours.row(i).to_vec(), weights))
            }
            Fitted::Widened(row) => Some(row),
        }
    }

    /// The gradient of a flux row at boundary particle `i` whose flux is `direction`$\cdot\nabla
    /// p$ ($\mathbf{d} = M\mathbf{n}$, outward): the quadratic-exact fit whose row is
    /// [diagonally signed](FLUX_DIAGONAL_RATIO). The row's coefficient of $p_i$ is
    /// $-\sum_L \mathbf d\cdot w_L$; on a one-sided support it is positive, as in the
    /// one-sided difference $(3p_0 - 4p_1 + p_2)/2\Delta x$. A least-squares fit on a jittered
    /// one-sided support can make it vanish or change sign, which gives the system a mode
    /// that the boundary data hardly fix. So the fit on the support is kept if its ratio
    /// $\rho = -\sum_L \mathbf d\cdot w_L / \sum_L |\mathbf d\cdot w_L|$ reaches
    /// [`FLUX_DIAGONAL_RATIO`] and its Lebesgue constant the limit; else the widened fits are
    /// tried in turn and the first that passes both is kept, else the candidate of largest
    /// $\rho$ within the Lebesgue limit, else the one of smallest Lebesgue constant. Rows where
    /// no fit is well posed take the corrected gradient.
    pub fn flux_gradient_row(&self, i: usize, direction: &Vector<D>) -> GradientRow<D> {
        let ratio = |r: &GradientRow<D>| flux_diagonal_ratio(r, direction);
        let passes = |r: &GradientRow<D>| is_acceptable_flux_row(r, direction);
        let candidates: Vec<GradientRow<D>> = std::iter::once(self.support_fit(i))
            .chain(WIDENING.iter().map(|&s| self.widened_fit(i, s)))
            .flatten()
            .collect();
        let best = candidates.iter().find(|r| passes(r)).or_else(|| {
            let bounded = candidates.iter().filter(|r| r.lebesgue <= LEBESGUE_LIMIT);
            bounded
                .max_by(|a, b| ratio(a).total_cmp(&ratio(b)))
                .or_else(|| {
                    let lebesgue = |r: &&GradientRow<D>| r.lebesgue;
                    candidates
                        .iter()
                        .min_by(|a, b| lebesgue(a).total_cmp(&lebesgue(b)))
                })
        });
        best.cloned().unwrap_or_else(|| {
            let nl = self.neighbours;
            let weights = self.gradient_weight[nl.range(i)].to_vec();
            self.gradient_row_of(i, nl.row(i).to_vec(), weights)
        })
    }

    /// The fit on the kernel support as a row, or `None` where it is not well posed.
    fn support_fit(&self, i: usize) -> Option<GradientRow<D>> {
        let nl = self.neighbours;
        let v = &self.cloud.volumes;
        let f = &self.weight[nl.range(i)];
        let weights = fit(self, i, nl.row(i), |k, _| v[nl.row(i)[k] as usize] * f[k])?;
        Some(self.gradient_row_of(i, nl.row(i).to_vec(), weights))
    }

    /// A row from its columns and weights, with its Lebesgue constant.
    pub(super) fn gradient_row_of(
        &self,
        i: usize,
        columns: Vec<u32>,
        weights: Vec<Vector<D>>,
    ) -> GradientRow<D> {
        let lebesgue = self.lebesgue(i, &columns, &weights);
        GradientRow {
            columns,
            weights,
            lebesgue,
        }
    }

    /// The fit on the kernel support, widened where its Lebesgue constant is too large.
    fn fit_row(&self, i: usize) -> Option<Fitted<D>> {
        let own = self.support_fit(i);
        let own_lebesgue = own.as_ref().map_or(f64::INFINITY, |r| r.lebesgue);
        let own = own.map(|r| r.weights);
        if own_lebesgue <= LEBESGUE_LIMIT {
            return own.map(Fitted::Support);
        }
        let mut best: Option<GradientRow<D>> = None;
        for s in WIDENING {
            let Some(row) = self.widened_fit(i, s) else {
                continue;
            };
            if row.lebesgue <= LEBESGUE_LIMIT {
                return Some(Fitted::Widened(row));
            }
            if best.as_ref().is_none_or(|b| row.lebesgue < b.lebesgue) {
                best = Some(row);
            }
        }
        match (own, best) {
            (Some(w), Some(b)) if own_lebesgue <= b.lebesgue => Some(Fitted::Support(w)),
            (_, Some(b)) => Some(Fitted::Widened(b)),
            (Some(w), None) => Some(Fitted::Support(w)),
            (None, None) => None,
        }
    }

    /// The fit on the particles within `s` times the support radius among the neighbours of
    /// the neighbours of `i`, weighted by the kernel at smoothing length $s h$.
    fn widened_fit(&self, i: usize, s: f64) -> Option<GradientRow<D>> {
        let nl = self.neighbours;
        let h = self.cloud.smoothing_length_of(i);
        let radius = s * self.kernel.support() * h;
        let xi = &self.cloud.positions[i];
        let mut columns: Vec<u32> = nl
            .row(i)
            .iter()
            .flat_map(|&k| nl.row(k as usize).iter().copied())
            .chain(nl.row(i).iter().copied())
            .filter(|&j| j as usize != i)
            .filter(|&j| {
                norm(&crate::geometry::sub(&self.cloud.positions[j as usize], xi)) < radius
            })
            .collect();
        columns.sort_unstable();
        columns.dedup();
        let v = &self.cloud.volumes;
        let weight = |k: usize, r: f64| v[columns[k] as usize] * self.kernel.weight::<D>(r, s * h);
        let weights = fit(self, i, &columns, weight)?;
        Some(self.gradient_row_of(i, columns, weights))
    }

    /// $\Lambda_i = \sum_L |w_L|\,|x_{iL}|$.
    fn lebesgue(&self, i: usize, columns: &[u32], weights: &[Vector<D>]) -> f64 {
        columns
            .iter()
            .zip(weights)
            .map(|(&j, w)| norm(w) * norm(&self.offset(i, j as usize)))
            .sum()
    }
}

/// The diagonal ratio $\rho$ of a flux row's gradient in `direction` (see
/// [`SphOperators::flux_gradient_row`]).
pub(super) fn flux_diagonal_ratio<const D: usize>(
    row: &GradientRow<D>,
    direction: &Vector<D>,
) -> f64 {
    let c = row.weights.iter().map(|w| dot(direction, w));
    let (sum, abs) = c.fold((0.0, 0.0), |(s, a), v| (s + v, a + v.abs()));
    if abs > 0.0 {
        -sum / abs
    } else {
        f64::NEG_INFINITY
    }
}

/// True if a flux row's gradient reaches [`FLUX_DIAGONAL_RATIO`] and its Lebesgue constant
/// [`LEBESGUE_LIMIT`].
pub(super) fn is_acceptable_flux_row<const D: usize>(
    row: &GradientRow<D>,
    direction: &Vector<D>,
) -> bool {
    flux_diagonal_ratio(row, direction) >= FLUX_DIAGONAL_RATIO && row.lebesgue <= LEBESGUE_LIMIT
}

/// The weighted least-squares gradient weights of particle `i` over `columns`, the weight of
/// column `k` at distance `r` being `weight(k, r)`: row `k` of $(P^TWP)^{-1}P^TW$ for the basis
/// $x/h$, $x_kx_l/h^2$ ($\tfrac12 x_k^2$ on the diagonal), scaled back by $1/h$. `None` if the
/// normal equations are singular or a weight is not finite.
pub(super) fn fit<const D: usize>(
    ops: &SphOperators<'_, D>,
    i: usize,
    columns: &[u32],
    weight: impl Fn(usize, f64) -> f64,
) -> Option<Vec<Vector<D>>> {
    let basis: Vec<(usize, usize)> = (0..D).flat_map(|k| (k..D).map(move |l| (k, l))).collect();
    let m = D + basis.len();
    let h = ops.cloud.smoothing_length_of(i);
    let mut w = Vec::with_capacity(columns.len());
    let p: Vec<Vec<f64>> = columns
        .iter()
        .enumerate()
        .map(|(k, &j)| {
            let x = ops.offset(i, j as usize);
            w.push(weight(k, dot(&x, &x).sqrt()));
            let mut r: Vec<f64> = x.iter().map(|v| v / h).collect();
            r.extend(basis.iter().map(|&(k, l)| {
                let q = if k == l {
                    0.5 * x[k] * x[k]
                } else {
                    x[k] * x[l]
                };
                q / (h * h)
            }));
            r
        })
        .collect();
    let normal: Vec<Vec<f64>> = (0..m)
        .map(|a| {
            (0..m)
                .map(|b| p.iter().zip(&w).map(|(r, wj)| wj * r[a] * r[b]).sum())
                .collect()
        })
        .collect();
    let mut out = vec![[0.0; D]; columns.len()];
    for k in 0..D {
        let mut e = vec![0.0; m];
        e[k] = 1.0;
        // (P^T W P)^-1 is symmetric, so its row k is the solution for e_k
        let z = solve_small(normal.clone(), e)?;
        for (jj, (r, wj)) in p.iter().zip(&w).enumerate() {
            out[jj][k] = wj * r.iter().zip(&z).map(|(a, b)| a * b).sum::<f64>() / h;
        }
    }
    out.iter()
        .all(|g| g.iter().all(|v| v.is_finite()))
        .then_some(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cloud::{lattice, Distribution};
    use crate::geometry::Aabb;
    use crate::kernel::KernelKind;
    use crate::neighbours::cell_grid;
    use crate::operators::GradientKind;

    fn operators_on(
        cloud: &crate::cloud::ParticleCloud<2>,
        nl: &NeighbourList,
    ) -> QuadraticGradient<2> {
        SphOperators::new(cloud, nl, &KernelKind::CubicSpline)
            .unwrap()
            .with_quadratic_gradient()
            .quadratic_gradient
            .unwrap()
    }

    #[test]
    fn the_deck_clouds_need_no_widening() {
        for d in [
            Distribution::Uniform,
            Distribution::Jitter {
                amplitude: 0.3,
                seed: 7,
            },
        ] {
            let c = lattice::<2>(&Aabb::unit(), 40, 1.3, d).unwrap();
            let nl = cell_grid(&c.positions, 2.0 * c.smoothing_length);
            let q = operators_on(&c, &nl);
            assert_eq!((q.widened_rows(), q.fallbacks), (0, 0), "{d}");
        }
    }

    /// On the smooth map the one-sided fits at boundary particles are widened, and the widened
    /// rows are still exact for quadratics and well conditioned.
    #[test]
    fn widened_rows_are_exact_for_quadratics_and_well_conditioned() {
        let c = lattice::<2>(
            &Aabb::unit(),
            40,
            1.3,
            Distribution::Smooth { amplitude: 0.1 },
        )
        .unwrap();
        let nl = cell_grid(&c.positions, 2.0 * c.smoothing_length);
        let ops = SphOperators::new(&c, &nl, &KernelKind::CubicSpline)
            .unwrap()
            .with_quadratic_gradient();
        let q = ops.quadratic_gradient.as_ref().unwrap();
        assert!(q.widened_rows() > 0, "no widened row");
        assert_eq!(q.fallbacks, 0);
        for r in &q.widened {
            assert!(
                r.lebesgue <= LEBESGUE_LIMIT,
                "Lebesgue constant {}",
                r.lebesgue
            );
        }
        let f: Vec<f64> = c
            .positions
            .iter()
            .map(|p| 2.0 * p[0] - p[1] + 3.0 * p[0] * p[0] - p[0] * p[1] + 2.0 * p[1] * p[1])
            .collect();
        let g = ops.gradient_of_kind(&f, GradientKind::Quadratic);
        for (p, gi) in c.positions.iter().zip(&g) {
            let exact = [2.0 + 6.0 * p[0] - p[1], -1.0 - p[0] + 4.0 * p[1]];
            for k in 0..2 {
                assert!(
                    (gi[k] - exact[k]).abs() < 1e-8,
                    "{p:?}: {gi:?} vs {exact:?}"
                );
            }
        }
    }
}
