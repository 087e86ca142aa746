//! Seibold's monotone meshless finite differences: positive stencils by linear programming
//! (docs/method.md §8.5).
//!
//! For each interior particle $I$ with candidate neighbours $S$, find $T_S \ge 0$ minimising
//! $\sum_S T_S (|x_S|/\Delta x)^q$ subject to the moment constraints
//!
//! $$\sum_S T_S x_S = (\nabla\cdot M)(r_I), \qquad \sum_S T_S\, x_S \otimes x_S = 2 M(r_I),$$
//!
//! with $x_S = r_S - r_I$. Then $(\mathcal{L}p)_I = \sum_S T_S (p_S - p_I)$ is consistent with
//! $M : \nabla\nabla p + (\nabla\cdot M)\cdot\nabla p = \nabla\cdot(M\nabla p)$ (non-conservative
//! form), exact for quadratics with constant $M$, and the matrix is a Z-matrix with zero row
//! sums: an M-matrix once every particle connects to the Dirichlet boundary.
//!
//! **Third moments** (an anisph addition): the LP optimum is a vertex, and on a lattice
//! with a rotated tensor the vertex is a one-sided 5-point stencil whose third moments
//! $\sum_S T_S x_S^{\otimes 3}$ do not vanish, an $O(h)$ truncation error of one sign everywhere
//! (measured: α_p = 0.55 on the deck's N tensor, uniform particles). By default the objective
//! therefore adds `third_moment_penalty` $\cdot \sum |\text{third moments}|$ (in units of
//! $\Delta x$, via slack variables), which selects symmetric stencils on symmetric
//! neighbourhoods and keeps the stencils positive. `third_moment_penalty = 0` is Seibold's
//! original minimal-stencil LP.
//!
//! Where the LP is infeasible (strong anisotropy, near boundaries) the candidate radius is
//! widened by `widen_factor` up to `max_widenings` times, then the search continues in the
//! tensor's metric (ellipses long along the strong direction, with the points where their
//! rays leave a box through a Dirichlet face: `Crossing`, docs/method.md §11); if still
//! infeasible, the row falls back to the weighted least-squares (minimum
//! $\sum_S w_S T_S^2$) stencil, which satisfies the moments but may have negative weights, and
//! is **flagged**.
//!
//! # References
//! B. Seibold, "Minimal positive stencils in meshfree finite difference methods for the Poisson
//! equation", CMAME 198 (2008) 592–601; B. Seibold, PhD thesis, TU Kaiserslautern (2006).

use crate::cloud::ParticleKind;
use crate::error::{Error, Result};
use crate::geometry::{norm, sub, SymTensor, Vector};
use crate::kernel::Kernel;
use crate::linalg::solve_small;
use crate::neighbours::{cell_grid, Buckets};
use crate::operators::SphOperators;
use crate::scheme::{Scheme, SchemeContext, StencilRow};
use microlp::{ComparisonOp, OptimizationDirection, Problem, SolveOutcome};
use rayon::prelude::*;

/// Parameters of the positive-stencil search (choices no source fixes; the defaults are anisph's).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct SeiboldParams {
    /// Exponent $q$ of the objective weight $(|x_S|/\Delta x)^q$ (default 3; must exceed 2).
    pub weight_power: f64,
    /// Factor by which the candidate radius grows per widening (default 1.5).
    pub widen_factor: f64,
    /// Widenings before falling back to least squares (default 3: radius up to 3.4 × support).
    pub max_widenings: usize,
    /// Weight of $\sum|$third moments$|$ in the objective (default 10; 0 = Seibold's LP).
    pub third_moment_penalty: f64,
    /// Widenings of the search in the tensor's metric after the balls (default 12: long
    /// semi-axis from 1.5 up to 130 × the SPH radius while the LP has at most 800
    /// candidates; 0 = the balls only).
    pub metric_widenings: usize,
}

impl Default for SeiboldParams {
    fn default() -> Self {
        Self {
            weight_power: 3.0,
            widen_factor: 1.5,
            max_widenings: 3,
            third_moment_penalty: 10.0,
            metric_widenings: 12,
        }
    }
}

/// A stencil row: columns and weights.
type SparseRow = (Vec<u32>, Vec<f64>);

/// How a row's stencil was obtained.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum StencilStatus {
    /// Not an unknown: no row.
    None,
    /// A positive stencil, after this many widenings (0 = the SPH neighbourhood; above
    /// `max_widenings`, in the tensor's metric).
    Positive(u8),
    /// No positive stencil within the widest radius: least-squares fallback (flagged).
    LeastSquares,
}

/// The positive stencils of every unknown row.
#[derive(Clone, Debug)]
pub struct Seibold {
    rows: Vec<(Vec<u32>, Vec<f64>)>,
    /// Status per particle.
    pub status: Vec<StencilStatus>,
    /// The parameters used.
    pub params: SeiboldParams,
}

impl Seibold {
    /// Builds the stencils of the unknown particles of `ops.cloud`; `mobility` and
    /// `divergence` ($\nabla\cdot M$, by columns) per particle.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for bad parameters; [`Error::SingularRenormalisation`] if a
    /// particle has too few candidates even for the least-squares stencil.
    pub fn new<const D: usize>(
        ops: &SphOperators<'_, D>,
        mobility: &[SymTensor<D>],
        divergence: &[Vector<D>],
        params: SeiboldParams,
    ) -> Result<Self> {
        if !(params.weight_power > 2.0
            && params.widen_factor > 1.0
            && params.third_moment_penalty >= 0.0)
        {
            return Err(Error::parameter(
                "seibold",
                "weight_power must exceed 2, widen_factor 1, and third_moment_penalty must be >= 0",
            ));
        }
        let cloud = ops.cloud;
        let dx = |i: usize| cloud.spacing_of(i);
        let first: Vec<Option<(Vec<u32>, Vec<f64>)>> = (0..cloud.len())
            .into_par_iter()
            .map(|i| {
                if cloud.kinds[i] != ParticleKind::Interior {
                    return Some((Vec::new(), Vec::new()));
                }
                let cand: Vec<u32> = ops.neighbours.row(i).to_vec();
                positive_stencil(
                    ops,
                    i,
                    &cand,
                    &[],
                    &mobility[i],
                    &divergence[i],
                    dx(i),
                    &params,
                )
            })
            .collect();
        let mut status: Vec<StencilStatus> = (0..cloud.len())
            .map(
                |i| match (&first[i], cloud.kinds[i] == ParticleKind::Interior) {
                    (_, false) => StencilStatus::None,
                    (Some(_), true) => StencilStatus::Positive(0),
                    (None, true) => StencilStatus::LeastSquares,
                },
            )
            .collect();
        let mut rows: Vec<(Vec<u32>, Vec<f64>)> =
            first.into_iter().map(|r| r.unwrap_or_default()).collect();
        let pending: Vec<usize> = (0..cloud.len())
            .filter(|&i| status[i] == StencilStatus::LeastSquares)
            .collect();
        if pending.is_empty() {
            return Ok(Self {
                rows,
                status,
                params,
            });
        }
        let search = WideSearch::new(ops, mobility, divergence, &params);
        let results: Vec<(usize, Result<(StencilStatus, SparseRow)>)> = pending
            .par_iter()
            .map(|&i| {
                let found = search.in_balls(i).or_else(|| search.in_metric(i));
                (i, found.map_or_else(|| search.least_squares(i), Ok))
            })
            .collect();
        for (i, r) in results {
            let (st, row) = r?;
            status[i] = st;
            rows[i] = row;
        }
        Ok(Self {
            rows,
            status,
            params,
        })
    }

    /// Number of rows that needed a wider neighbourhood for a positive stencil.
    pub fn widened_rows(&self) -> usize {
        self.status
            .iter()
            .filter(|s| matches!(s, StencilStatus::Positive(k) if *k > 0))
            .count()
    }

    /// Number of rows with no positive stencil (least-squares fallback).
    pub fn infeasible_rows(&self) -> usize {
        self.status
            .iter()
            .filter(|s| **s == StencilStatus::LeastSquares)
            .count()
    }
}

/// Most candidates of a metric stage's linear programme; a row that would need more keeps its
/// least-squares stencil (flagged).
const MAX_METRIC_CANDIDATES: usize = 800;

/// A point where a ray from a row leaves a box through a Dirichlet face, standing for the
/// face's Dirichlet particles around it (a segment's two in 2D, a triangle's three in 3D): its
/// datum is their linear (barycentric) interpolation, with non-negative shares, so a positive weight there keeps the row positive (and the LP's
/// moments use the point's exact offset). Rows next to the boundary need such points at
/// strong anisotropy: the arms of their stencils, long along the strong direction, end
/// outside the box.
struct Crossing<const D: usize> {
    offset: Vector<D>,
    /// The particles (two in 2D, a triangle in 3D) and their shares (summing to 1).
    ends: [(u32, f64); D],
}

/// The searches for the rows whose SPH neighbourhood has no positive stencil.
struct WideSearch<'a, const D: usize> {
    ops: &'a SphOperators<'a, D>,
    mobility: &'a [SymTensor<D>],
    divergence: &'a [Vector<D>],
    params: &'a SeiboldParams,
    /// Every pair within the widest ball.
    wide: crate::neighbours::NeighbourList,
    /// The particles in cubes of the support, for the ellipsoids.
    buckets: Buckets<D>,
}

impl<'a, const D: usize> WideSearch<'a, D> {
    fn new(
        ops: &'a SphOperators<'a, D>,
        mobility: &'a [SymTensor<D>],
        divergence: &'a [Vector<D>],
        params: &'a SeiboldParams,
    ) -> Self {
        let x = &ops.cloud.positions;
        let rmax = ops.neighbours.radius() * params.widen_factor.powi(params.max_widenings as i32);
        Self {
            ops,
            mobility,
            divergence,
            params,
            wide: cell_grid(x, rmax),
            buckets: Buckets::new(x, ops.neighbours.radius()),
        }
    }

    /// The SPH search radius at particle `i` (a graded cloud's list is searched at the
    /// largest radius: each row widens its own).
    fn r0(&self, i: usize) -> f64 {
        let cloud = self.ops.cloud;
        match cloud.smoothing_lengths {
            Some(_) => self.ops.kernel.support() * cloud.smoothing_length_of(i),
            None => self.ops.neighbours.radius(),
        }
    }

    fn stencil(&self, i: usize, cand: &[u32], crossings: &[Crossing<D>]) -> Option<SparseRow> {
        let dx = self.ops.cloud.spacing_of(i);
        let (m, div) = (&self.mobility[i], &self.divergence[i]);
        positive_stencil(self.ops, i, cand, crossings, m, div, dx, self.params)
    }

    /// The candidates of row `i` within `radius` (all of the widest ball for `None`).
    fn ball(&self, i: usize, radius: Option<f64>) -> Vec<u32> {
        let x = &self.ops.cloud.positions;
        let row = self.wide.row(i).iter().copied();
        row.filter(|&j| radius.is_none_or(|r| norm(&sub(&x[j as usize], &x[i])) < r))
            .collect()
    }

    /// Balls of growing radius: `widen_factor` times the last, `max_widenings` times.
    fn in_balls(&self, i: usize) -> Option<(StencilStatus, SparseRow)> {
        let p = self.params;
        (1..=p.max_widenings).find_map(|step| {
            let cand = self.ball(i, Some(self.r0(i) * p.widen_factor.powi(step as i32)));
            let s = self.stencil(i, &cand, &[])?;
            Some((StencilStatus::Positive(step as u8), s))
        })
    }

    /// Ellipsoids $\{y : y^T (M/\lambda_{\max})^{-1} y < R^2\}$ around particle `i`, with
    /// the SPH neighbourhood: long along the strong direction of $M(r_i)$ and thin across it,
    /// where a strongly anisotropic tensor's positive stencil has its points, and the
    /// boundary crossings of the ellipse's directions. $R$ starts at `widen_factor` times the
    /// SPH radius and grows by `widen_factor`, `metric_widenings` times, until the programme
    /// would have more than [`MAX_METRIC_CANDIDATES`] candidates.
    fn in_metric(&self, i: usize) -> Option<(StencilStatus, SparseRow)> {
        let p = self.params;
        let m = self.mobility[i].matrix();
        let top = self.mobility[i]
            .eigenvalues()
            .into_iter()
            .fold(0.0, f64::max);
        let inv = crate::geometry::inverse(m)?;
        let x = &self.ops.cloud.positions;
        // y^T (M / lambda_max)^-1 y
        let metric = |y: &Vector<D>| {
            let pairs = (0..D).flat_map(|a| (0..D).map(move |b| (a, b)));
            top * pairs.map(|(a, b)| y[a] * inv[a][b] * y[b]).sum::<f64>()
        };
        let mut near = Vec::new();
        for step in 1..=p.metric_widenings {
            let r = self.r0(i) * p.widen_factor.powi(step as i32);
            let half: Vector<D> = std::array::from_fn(|k| r * (m[k][k] / top).sqrt());
            near.clear();
            let lo = std::array::from_fn(|k| x[i][k] - half[k]);
            let hi = std::array::from_fn(|k| x[i][k] + half[k]);
            self.buckets.near_box(&lo, &hi, &mut near);
            let in_ellipse = |y: &Vector<D>| metric(y) < r * r;
            let inside = |j: u32| j as usize != i && in_ellipse(&sub(&x[j as usize], &x[i]));
            let mut cand: Vec<u32> = near.iter().copied().filter(|&j| inside(j)).collect();
            cand.extend_from_slice(self.ops.neighbours.row(i));
            cand.sort_unstable();
            cand.dedup();
            if cand.len() > MAX_METRIC_CANDIDATES {
                return None;
            }
            let crossings = self.crossings(i, &cand, &half, &in_ellipse);
            if cand.len() + crossings.len() > MAX_METRIC_CANDIDATES {
                return None;
            }
            if let Some(s) = self.stencil(i, &cand, &crossings) {
                let step = (p.max_widenings + step).min(u8::MAX as usize) as u8;
                return Some((StencilStatus::Positive(step), s));
            }
        }
        None
    }

    /// Where the rays from particle `i` leave a box through a Dirichlet face
    /// ([`Crossing`]): the rays through the candidates, both ways, and along the lattice
    /// vectors of spacing Δx within the ellipse (`in_ellipse`, inside the box of half-widths
    /// `half`), so that a row near a corner, whose ellipse the walls cut on both sides, still
    /// has the directions it needs. None on a shaped cloud.
    fn crossings(
        &self,
        i: usize,
        cand: &[u32],
        half: &Vector<D>,
        in_ellipse: &dyn Fn(&Vector<D>) -> bool,
    ) -> Vec<Crossing<D>> {
        let cloud = self.ops.cloud;
        if cloud.surface.is_some() {
            return Vec::new();
        }
        let dx = cloud.spacing_of(i);
        let reach: [i64; D] = std::array::from_fn(|k| (half[k] / dx).ceil() as i64);
        let side: [i64; D] = reach.map(|r| 2 * r + 1);
        let count: i64 = side.iter().product();
        let lattice = (0..count)
            .map(move |n| {
                let stride = |k: usize| side[..k].iter().product::<i64>();
                std::array::from_fn(|k| dx * ((n / stride(k)) % side[k] - reach[k]) as f64)
            })
            .filter(|y: &Vector<D>| in_ellipse(y));
        let through = cand.iter().flat_map(|&j| {
            let y = self.ops.offset(i, j as usize);
            [y, y.map(|v| -v)]
        });
        // collinear directions (y, 2y, the lattice vector equal to a particle's offset) reach
        // the same point: each point's face particles are looked up once
        let mut points: Vec<(Vector<D>, usize)> = through
            .chain(lattice)
            .filter_map(|y| self.wall_point(i, &y))
            .collect();
        let lexicographic = |a: &Vector<D>, b: &Vector<D>| {
            (0..D)
                .map(|k| a[k].total_cmp(&b[k]))
                .find(|o| o.is_ne())
                .unwrap_or(std::cmp::Ordering::Equal)
        };
        points.sort_by(|a, b| lexicographic(&a.0, &b.0));
        points.dedup_by(|a, b| (0..D).all(|k| (a.0[k] - b.0[k]).abs() < 1e-12));
        let at = |offset: &Vector<D>| std::array::from_fn(|k| cloud.positions[i][k] + offset[k]);
        let mut found: Vec<Crossing<D>> = points
            .into_iter()
            .filter_map(|(offset, face)| {
                let ends = self.face_ends(&at(&offset), face, dx)?;
                Some(Crossing { offset, ends })
            })
            .collect();
        found.sort_by(|a, b| {
            a.ends[0]
                .0
                .cmp(&b.ends[0].0)
                .then(a.ends[0].1.total_cmp(&b.ends[0].1))
        });
        found
    }

    /// Where the ray from particle `i` along `y` leaves the box, if it does so within `y`:
    /// the offset of that point from the particle and the face it is on.
    fn wall_point(&self, i: usize, y: &Vector<D>) -> Option<(Vector<D>, usize)> {
        let cloud = self.ops.cloud;
        let (x, b) = (&cloud.positions[i], &cloud.domain);
        // the fraction of y at which each axis reaches its wall; the first wall is crossed
        let (t, face) = (0..D)
            .filter(|&k| y[k] != 0.0)
            .map(|k| {
                let (wall, face) = if y[k] > 0.0 {
                    (b.max[k], 2 * k + 1)
                } else {
                    (b.min[k], 2 * k)
                };
                ((wall - x[k]) / y[k], face)
            })
            .min_by(|a, b| a.0.total_cmp(&b.0))?;
        if !(t > 1e-9 && t < 1.0) {
            return None;
        }
        Some((std::array::from_fn(|k| t * y[k]), face))
    }

    /// The Dirichlet particles of box face `face` whose segment (2D) or triangle (3D) holds
    /// the point `at` of the face, with `at`'s barycentric shares (non-negative, summing to
    /// 1); of the simplices of the nearest face particles that hold it, the one whose
    /// farthest corner is nearest. `dx`: the spacing there.
    fn face_ends(&self, at: &Vector<D>, face: usize, dx: f64) -> Option<[(u32, f64); D]> {
        let cloud = self.ops.cloud;
        let mut near = Vec::new();
        let lo = std::array::from_fn(|k| at[k] - 2.0 * dx);
        let hi = std::array::from_fn(|k| at[k] + 2.0 * dx);
        self.buckets.near_box(&lo, &hi, &mut near);
        near.retain(|&j| {
            let j = j as usize;
            cloud.faces[j] & (1 << face) != 0 && cloud.kinds[j] == ParticleKind::Dirichlet
        });
        let dist = |j: u32| norm(&sub(&cloud.positions[j as usize], at));
        near.sort_by(|&a, &b| dist(a).total_cmp(&dist(b)).then(a.cmp(&b)));
        near.truncate(8);
        // the face's tangent axes; a simplex is D of the particles
        let along: Vec<usize> = (0..D).filter(|&k| k != face / 2).collect();
        let mut best: Option<(f64, [(u32, f64); D])> = None;
        for corners in simplices::<D>(near.len()) {
            let ids: [u32; D] = std::array::from_fn(|c| near[corners[c]]);
            let Some(shares) = barycentric(&ids.map(|j| cloud.positions[j as usize]), at, &along)
            else {
                continue;
            };
            let size = ids.iter().map(|&j| dist(j)).fold(0.0, f64::max);
            if best.as_ref().is_none_or(|(s, _)| size < *s) {
                best = Some((size, std::array::from_fn(|c| (ids[c], shares[c]))));
            }
        }
        best.map(|(_, ends)| ends)
    }

    /// The least-squares stencil on the widest ball (flagged).
    fn least_squares(&self, i: usize) -> Result<(StencilStatus, SparseRow)> {
        let p = self.params;
        let graded = self.ops.cloud.smoothing_lengths.is_some();
        let widest = self.r0(i) * p.widen_factor.powi(p.max_widenings as i32);
        let cand = self.ball(i, graded.then_some(widest));
        let dx = self.ops.cloud.spacing_of(i);
        let (m, div) = (&self.mobility[i], &self.divergence[i]);
        let ls = least_squares_stencil(self.ops, i, &cand, m, div, dx, p.weight_power);
        ls.map(|s| (StencilStatus::LeastSquares, s))
    }
}

/// Every choice of `D` indices out of `0..n`, increasing.
fn simplices<const D: usize>(n: usize) -> Vec<[usize; D]> {
    let mut all = Vec::new();
    let mut c: [usize; D] = std::array::from_fn(|k| k);
    if n < D {
        return all;
    }
    loop {
        all.push(c);
        // the last index that can still grow, then the ones after it reset
        let Some(k) = (0..D).rev().find(|&k| c[k] < n - D + k) else {
            return all;
        };
        c[k] += 1;
        for l in k + 1..D {
            c[l] = c[l - 1] + 1;
        }
    }
}

/// The barycentric coordinates of `at` in the simplex `corners` of a face, in the face's
/// coordinates `along` (D − 1 of them), if `at` lies in it (shares ≥ −1e-12, clamped and
/// renormalised) and the simplex is not degenerate.
fn barycentric<const D: usize>(
    corners: &[Vector<D>; D],
    at: &Vector<D>,
    along: &[usize],
) -> Option<[f64; D]> {
    // sum_c l_c (corner_c - corner_0) = at - corner_0 over the face's coordinates, c >= 1
    let edges: Vec<Vec<f64>> = along
        .iter()
        .map(|&k| (1..D).map(|c| corners[c][k] - corners[0][k]).collect())
        .collect();
    let rhs: Vec<f64> = along.iter().map(|&k| at[k] - corners[0][k]).collect();
    let l = solve_small(edges, rhs)?;
    let first = 1.0 - l.iter().sum::<f64>();
    let shares: [f64; D] = std::array::from_fn(|c| if c == 0 { first } else { l[c - 1] });
    if shares.iter().any(|&w| w.is_nan() || w < -1e-12) {
        return None;
    }
    let clamped = shares.map(|w| w.max(0.0));
    let total: f64 = clamped.iter().sum();
    Some(clamped.map(|w| w / total))
}

impl<const D: usize> Scheme<D> for Seibold {
    fn add_row(&self, _ctx: &SchemeContext<'_, D>, i: usize, row: &mut StencilRow) {
        let (cols, vals) = &self.rows[i];
        let mut diag = 0.0;
        for (&j, &t) in cols.iter().zip(vals) {
            row.add(j as usize, t);
            diag += t;
        }
        row.add(i, -diag);
    }
}

/// The moment matrix (rows: constraints, columns: candidates) in units of $\Delta x$, and the
/// right-hand side, for stencil weights $T' = T \Delta x^2$.
fn moments<const D: usize>(
    offsets: &[Vector<D>],
    m: &SymTensor<D>,
    div: &Vector<D>,
    dx: f64,
) -> Moments<D> {
    let y: Vec<Vector<D>> = offsets
        .iter()
        .map(|x| std::array::from_fn(|k| x[k] / dx))
        .collect();
    let mut rows = Vec::new();
    let mut rhs = Vec::new();
    for k in 0..D {
        rows.push(y.iter().map(|v| v[k]).collect());
        rhs.push(dx * div[k]);
    }
    for k in 0..D {
        for l in k..D {
            rows.push(y.iter().map(|v| v[k] * v[l]).collect());
            rhs.push(2.0 * m.matrix()[k][l]);
        }
    }
    let radius: Vec<f64> = y.iter().map(norm).collect();
    Moments {
        rows,
        rhs,
        radius,
        offsets: y,
    }
}

/// The moment constraints of one particle's candidates (in units of $\Delta x$).
struct Moments<const D: usize> {
    rows: Vec<Vec<f64>>,
    rhs: Vec<f64>,
    radius: Vec<f64>,
    offsets: Vec<Vector<D>>,
}

/// Checks the moments of `t` (in $T'$ units) to a relative `1e-7`.
fn moments_hold(rows: &[Vec<f64>], rhs: &[f64], t: &[f64], scale: f64) -> bool {
    rows.iter().zip(rhs).all(|(r, &b)| {
        let s: f64 = r.iter().zip(t).map(|(a, w)| a * w).sum();
        (s - b).abs() <= 1e-7 * scale
    })
}

/// The positive stencil of particle `i` on the candidate particles `cand` and the points
/// `crossings`, if the LP has one; a crossing's weight goes to its particles by their shares.
#[allow(clippy::too_many_arguments)]
fn positive_stencil<const D: usize>(
    ops: &SphOperators<'_, D>,
    i: usize,
    cand: &[u32],
    crossings: &[Crossing<D>],
    m: &SymTensor<D>,
    div: &Vector<D>,
    dx: f64,
    params: &SeiboldParams,
) -> Option<(Vec<u32>, Vec<f64>)> {
    let mut offsets: Vec<Vector<D>> = cand.iter().map(|&j| ops.offset(i, j as usize)).collect();
    offsets.extend(crossings.iter().map(|c| c.offset));
    let t = positive_weights(&offsets, m, div, dx, params)?;
    let (on_particles, on_crossings) = t.split_at(cand.len());
    let mut entries: Vec<(u32, f64)> = cand
        .iter()
        .copied()
        .zip(on_particles.iter().copied())
        .collect();
    for (c, &w) in crossings.iter().zip(on_crossings) {
        entries.extend(c.ends.iter().map(|&(j, share)| (j, w * share)));
    }
    entries.retain(|&(_, w)| w > 0.0);
    entries.sort_by_key(|&(j, _)| j);
    let mut row: SparseRow = (Vec::new(), Vec::new());
    for (j, w) in entries {
        match row.0.last() {
            Some(&last) if last == j => *row.1.last_mut().expect("a weight per column") += w,
            _ => {
                row.0.push(j);
                row.1.push(w);
            }
        }
    }
    Some(row)
}

/// The weights $T_S \ge 0$ of the LP on the candidate offsets $x_S$, if it is feasible.
fn positive_weights<const D: usize>(
    offsets: &[Vector<D>],
    m: &SymTensor<D>,
    div: &Vector<D>,
    dx: f64,
    params: &SeiboldParams,
) -> Option<Vec<f64>> {
    if offsets.is_empty() {
        return None;
    }
    let Moments {
        rows,
        rhs,
        radius,
        offsets: y,
    } = moments(offsets, m, div, dx);
    let mut lp = Problem::new(OptimizationDirection::Minimize);
    let vars: Vec<_> = radius
        .iter()
        .map(|r| lp.add_var(r.powf(params.weight_power), (0.0, f64::INFINITY)))
        .collect();
    for (r, &b) in rows.iter().zip(&rhs) {
        let expr: Vec<(microlp::Variable, f64)> =
            vars.iter().zip(r).map(|(&v, &a)| (v, a)).collect();
        lp.add_constraint(expr, ComparisonOp::Eq, b);
    }
    if params.third_moment_penalty > 0.0 {
        // sum_S T_S y_a y_b y_c - s+ + s- = 0 for a <= b <= c, penalising s+ + s-
        for a in 0..D {
            for b in a..D {
                for c in b..D {
                    let plus = lp.add_var(params.third_moment_penalty, (0.0, f64::INFINITY));
                    let minus = lp.add_var(params.third_moment_penalty, (0.0, f64::INFINITY));
                    let mut expr: Vec<(microlp::Variable, f64)> = vars
                        .iter()
                        .zip(&y)
                        .map(|(&v, yy)| (v, yy[a] * yy[b] * yy[c]))
                        .collect();
                    expr.push((plus, -1.0));
                    expr.push((minus, 1.0));
                    lp.add_constraint(expr, ComparisonOp::Eq, 0.0);
                }
            }
        }
    }
    let SolveOutcome::Solution(sol) = lp.solve().ok()? else {
        return None;
    };
    let mut t: Vec<f64> = vars.iter().map(|&v| sol[v]).collect();
    let tmax = t.iter().fold(0.0_f64, |a, &b| a.max(b));
    if t.iter().any(|&w| w < -1e-10 * tmax) {
        return None;
    }
    for w in &mut t {
        *w = w.max(0.0);
    }
    let scale = m
        .matrix()
        .iter()
        .flatten()
        .fold(0.0_f64, |a, b| a.max(b.abs()))
        .max(rhs.iter().fold(0.0, |a: f64, b| a.max(b.abs())));
    if !moments_hold(&rows, &rhs, &t, scale) {
        return None;
    }
    Some(t.iter().map(|w| w / (dx * dx)).collect())
}

fn least_squares_stencil<const D: usize>(
    ops: &SphOperators<'_, D>,
    i: usize,
    cand: &[u32],
    m: &SymTensor<D>,
    div: &Vector<D>,
    dx: f64,
    q: f64,
) -> Result<(Vec<u32>, Vec<f64>)> {
    let offsets: Vec<Vector<D>> = cand.iter().map(|&j| ops.offset(i, j as usize)).collect();
    let Moments {
        rows, rhs, radius, ..
    } = moments(&offsets, m, div, dx);
    // minimise sum w T^2 s.t. C T = r:  T = W^-1 C^T (C W^-1 C^T)^-1 r
    let winv: Vec<f64> = radius.iter().map(|r| 1.0 / r.powf(q).max(1e-300)).collect();
    let k = rows.len();
    let gram: Vec<Vec<f64>> = (0..k)
        .map(|a| {
            (0..k)
                .map(|b| {
                    rows[a]
                        .iter()
                        .zip(&rows[b])
                        .zip(&winv)
                        .map(|((x, y), w)| x * y * w)
                        .sum()
                })
                .collect()
        })
        .collect();
    let lambda = solve_small(gram, rhs).ok_or_else(|| Error::SingularRenormalisation {
        particle: i,
        position: ops.cloud.positions[i].to_vec(),
        neighbours: cand.len(),
    })?;
    let vals: Vec<f64> = (0..cand.len())
        .map(|s| winv[s] * (0..k).map(|a| rows[a][s] * lambda[a]).sum::<f64>() / (dx * dx))
        .collect();
    Ok((cand.to_vec(), vals))
}
