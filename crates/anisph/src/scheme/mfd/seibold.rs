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
//! widened by `widen_factor` up to `max_widenings` times; if still infeasible, the row falls
//! back to the weighted least-squares (minimum $\sum_S w_S T_S^2$) stencil, which satisfies the
//! moments but may have negative weights, and is **flagged**.
//!
//! # References
//! B. Seibold, "Minimal positive stencils in meshfree finite difference methods for the Poisson
//! equation", CMAME 198 (2008) 592–601; B. Seibold, PhD thesis, TU Kaiserslautern (2006).

use crate::cloud::ParticleKind;
use crate::error::{Error, Result};
use crate::geometry::{norm, sub, SymTensor, Vector};
use crate::kernel::Kernel;
use crate::linalg::solve_small;
use crate::neighbours::cell_grid;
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
}

impl Default for SeiboldParams {
    fn default() -> Self {
        Self {
            weight_power: 3.0,
            widen_factor: 1.5,
            max_widenings: 3,
            third_moment_penalty: 10.0,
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
    /// A positive stencil, after this many widenings (0 = the SPH neighbourhood).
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
        // a graded cloud's list is searched at the largest radius: each row widens its own
        let r0 = |i: usize| match cloud.smoothing_lengths {
            Some(_) => ops.kernel.support() * cloud.smoothing_length_of(i),
            None => ops.neighbours.radius(),
        };
        let first: Vec<Option<(Vec<u32>, Vec<f64>)>> = (0..cloud.len())
            .into_par_iter()
            .map(|i| {
                if cloud.kinds[i] != ParticleKind::Interior {
                    return Some((Vec::new(), Vec::new()));
                }
                let cand: Vec<u32> = ops.neighbours.row(i).to_vec();
                positive_stencil(ops, i, &cand, &mobility[i], &divergence[i], dx(i), &params)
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
        let rmax = ops.neighbours.radius() * params.widen_factor.powi(params.max_widenings as i32);
        let wide = cell_grid(&cloud.positions, rmax);
        let results: Vec<(usize, Result<(StencilStatus, SparseRow)>)> = pending
            .par_iter()
            .map(|&i| {
                let x = &cloud.positions;
                for step in 1..=params.max_widenings {
                    let r = r0(i) * params.widen_factor.powi(step as i32);
                    let cand: Vec<u32> = wide
                        .row(i)
                        .iter()
                        .copied()
                        .filter(|&j| norm(&sub(&x[j as usize], &x[i])) < r)
                        .collect();
                    if let Some(s) = positive_stencil(
                        ops,
                        i,
                        &cand,
                        &mobility[i],
                        &divergence[i],
                        dx(i),
                        &params,
                    ) {
                        return (i, Ok((StencilStatus::Positive(step as u8), s)));
                    }
                }
                let widest = r0(i) * params.widen_factor.powi(params.max_widenings as i32);
                let cand: Vec<u32> = wide
                    .row(i)
                    .iter()
                    .copied()
                    .filter(|&j| {
                        cloud.smoothing_lengths.is_none()
                            || norm(&sub(&x[j as usize], &x[i])) < widest
                    })
                    .collect();
                let ls = least_squares_stencil(
                    ops,
                    i,
                    &cand,
                    &mobility[i],
                    &divergence[i],
                    dx(i),
                    params.weight_power,
                );
                (i, ls.map(|s| (StencilStatus::LeastSquares, s)))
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
    ops: &SphOperators<'_, D>,
    i: usize,
    cand: &[u32],
    m: &SymTensor<D>,
    div: &Vector<D>,
    dx: f64,
) -> Moments<D> {
    let y: Vec<Vector<D>> = cand
        .iter()
        .map(|&j| {
            let x = ops.offset(i, j as usize);
            std::array::from_fn(|k| x[k] / dx)
        })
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

fn positive_stencil<const D: usize>(
    ops: &SphOperators<'_, D>,
    i: usize,
    cand: &[u32],
    m: &SymTensor<D>,
    div: &Vector<D>,
    dx: f64,
    params: &SeiboldParams,
) -> Option<(Vec<u32>, Vec<f64>)> {
    if cand.is_empty() {
        return None;
    }
    let Moments {
        rows,
        rhs,
        radius,
        offsets: y,
    } = moments(ops, i, cand, m, div, dx);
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
    let (mut cols, mut vals) = (Vec::new(), Vec::new());
    for (&j, &w) in cand.iter().zip(&t) {
        if w > 0.0 {
            cols.push(j);
            vals.push(w / (dx * dx));
        }
    }
    Some((cols, vals))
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
    let Moments {
        rows, rhs, radius, ..
    } = moments(ops, i, cand, m, div, dx);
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
