//! The monotone fall-back for any scheme: algebraic flux correction of the negative couplings,
//! solved by a Picard iteration whose every step is an M-matrix (docs/method.md §11.1).
//!
//! A row of $A = -\mathcal L$ is written as
//! $(Ap)_I = s_I p_I + \sum_J w_{IJ}(p_I - p_J)$ with $s_I = \sum_J A_{IJ}$ (zero for a
//! Laplacian row, $\alpha/h$ for a Robin row). The negative couplings $d_{IJ} = \max(-w_{IJ}, 0)$
//! are what breaks the discrete maximum principle. They are taken out into the low-order row
//! $(Lp)_I = s_I p_I + \sum_J w^+_{IJ}(p_I - p_J)$, an M-matrix row, and come back as the fluxes
//! $f_{IJ} = d_{IJ}(p_I - p_J)$, limited row by row so that their sum stays within
//! $-q_I \bar R^-_I \le F_I \le q_I \bar R^+_I$: $q_I = \sum_J |w_{IJ}|$ times the mean rise
//! $\bar R^+_I$ of the row's higher columns ($|w|$-weighted: $\sum_{p_J > p_I} |w_{IJ}|(p_J -
//! p_I) / \sum_{p_J > p_I} |w_{IJ}|$) and the mean fall $\bar R^-_I$ of its lower ones:
//! $L p = b + F(p)$. Where no bound is reached, $F_I$ is the sum of all the fluxes and the row
//! is the scheme's own. At a local maximum there is no higher column, no positive flux is left,
//! and a maximum cannot be interior (with $g \le 0$): the discrete maximum principle.
//!
//! The kept positive part is carried by the higher columns in proportion to
//! $|w_{IJ}|(p_J - p_I)$, the negative part by the lower ones; moved to the left they are
//! non-negative couplings. So each Picard step $B(p^k)\,p^{k+1} = b$ solves an M-matrix system:
//! every iterate satisfies the maximum principle (to the linear solver's tolerance), not only
//! the limit.

use crate::assembly::{unknown_index, LinearSystem};
use crate::cloud::ParticleCloud;
use crate::error::{Error, Result};
use crate::linalg::{
    krylov_solve, CsrMatrix, KrylovMethod, KrylovParams, LuFactors, Method, Preconditioner,
    SolveInfo, SolverKind,
};
use std::time::Instant;

/// Whether the solve limits a scheme's negative couplings (`[scheme] limiter`, `--limiter`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Limiter {
    /// The scheme as it is: linear, monotone only where its matrix is an M-matrix.
    #[default]
    None,
    /// Algebraic flux correction (see the module): nonlinear, monotone for every scheme.
    Afc,
}

impl Limiter {
    /// The name used in case files.
    pub fn name(self) -> &'static str {
        match self {
            Limiter::None => "none",
            Limiter::Afc => "afc",
        }
    }
}

impl std::fmt::Display for Limiter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Limiter {
    type Err = Error;
    /// By name; [`Error::InvalidParameter`] naming the case key for an unknown one.
    fn from_str(name: &str) -> Result<Self> {
        match name {
            "none" => Ok(Limiter::None),
            "afc" => Ok(Limiter::Afc),
            _ => Err(Error::parameter(
                "scheme.limiter",
                format!("unknown value `{name}` (expected none or afc)"),
            )),
        }
    }
}

/// The Picard iteration's stopping rule.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct LimiterParams {
    /// Relative residual $\|B(p)p - b\|_2 / \|b\|_2$ of the limited equations to reach
    /// (default 1e-10).
    pub tolerance: f64,
    /// Picard steps at most (default 1000).
    pub max_iterations: usize,
    /// Anderson acceleration: how many earlier steps each step mixes in (default 5; 0 for plain
    /// Picard steps). The answer is always a plain step's, an M-matrix solution.
    pub anderson_depth: usize,
}

impl Default for LimiterParams {
    fn default() -> Self {
        Self {
            tolerance: 1e-10,
            max_iterations: 1000,
            anderson_depth: 5,
        }
    }
}

/// What a limited solve reports.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct LimiterReport {
    /// Rows with a negative coupling (of more than 1e-12 of the diagonal): those the limiter
    /// treats.
    pub rows_with_negative_couplings: usize,
    /// Rows where the limit is active at the solution (fluxes cut).
    pub limited_rows: usize,
    /// Picard steps (linear solves).
    pub picard_iterations: usize,
    /// Iterations of the linear solver, summed over the steps.
    pub linear_iterations: usize,
    /// The final relative residual of the limited equations.
    pub residual: f64,
    /// The relative residual before each step.
    pub history: Vec<f64>,
}

/// The rows of a system before restriction ($\mathcal L$ at the unknowns, particle columns, as
/// [`system_rows`](crate::assembly::system_rows) builds them), the right-hand side before the
/// Dirichlet columns move over and the Dirichlet values.
pub struct UnrestrictedSystem<'a, const D: usize> {
    /// The rows, one per unknown of `cloud`, ascending.
    pub rows: &'a CsrMatrix,
    /// The cloud (which particles are unknown).
    pub cloud: &'a ParticleCloud<D>,
    /// $g$ at interior particles, $\gamma/h$ at flux particles (particle-indexed).
    pub base: &'a [f64],
    /// The Dirichlet values (particle-indexed; read at Dirichlet particles).
    pub dirichlet: &'a [f64],
}

thread_local! {
    /// A row of $B(x)$ being built (one buffer per thread, no allocation per row).
    static ROW: std::cell::RefCell<Vec<f64>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// One Picard step's system and what it says about the current iterate.
struct Linearised {
    system: LinearSystem,
    /// $\|B(p)p - b\|_2$ at the iterate it was built at.
    residual: f64,
    negative_rows: usize,
    limited_rows: usize,
}

/// The limited row of `A = -l` at particle `i` (columns `c`, values `v` of `l`) at the iterate
/// `x`: the values of $B(x)$'s row in column order, and whether the row has negative couplings
/// and whether its limit is active.
fn limited_row(i: usize, c: &[u32], v: &[f64], x: &[f64], out: &mut Vec<f64>) -> (bool, bool) {
    let xi = x[i];
    let s = RowSums::of(i, c, v, x);
    // what is kept of the fluxes: at most q times the mean rise (fall) of the higher (lower)
    // columns, weighted by |w|
    let mean = |total: f64, weight: f64| if weight > 0.0 { total / weight } else { 0.0 };
    let kept_plus = s.p_plus.min(s.q * mean(s.rise, s.w_up));
    let kept_minus = s.p_minus.max(-s.q * mean(s.fall, s.w_down));
    let limited = kept_plus < s.p_plus * (1.0 - 1e-12) || kept_minus > s.p_minus * (1.0 - 1e-12);
    // carried by the couplings to the higher (lower) columns, in proportion to |w| times the
    // difference (where those weigh nothing, the bound kept nothing)
    let (up, down) = (mean(kept_plus, s.rise), mean(-kept_minus, s.fall));
    out.clear();
    for (&j, &w) in c.iter().zip(v) {
        let j = j as usize;
        let b = if j == i {
            s.row_sum + s.positive + up * s.w_up + down * s.w_down
        } else if x[j] > xi {
            -w.max(0.0) - up * w.abs()
        } else if x[j] < xi {
            -w.max(0.0) - down * w.abs()
        } else {
            -w.max(0.0)
        };
        out.push(b);
    }
    (s.negative, limited)
}

/// What [`limited_row`] needs of a row of $A = -l$ at the iterate `x`.
struct RowSums {
    /// $\sum_J A_{IJ}$.
    row_sum: f64,
    /// $\sum_J w^+_{IJ}$.
    positive: f64,
    /// $q_I = \sum_J |w_{IJ}|$.
    q: f64,
    /// The antidiffusive fluxes $f = d\,(x_I - x_J)$ summed by sign.
    p_plus: f64,
    p_minus: f64,
    /// $\sum |w|(x_J - x_I)$ over the higher columns, $\sum |w|(x_I - x_J)$ over the lower.
    rise: f64,
    fall: f64,
    /// $\sum |w|$ over the higher and over the lower columns.
    w_up: f64,
    w_down: f64,
    /// A negative coupling of more than 1e-12 of the diagonal.
    negative: bool,
}

impl RowSums {
    fn of(i: usize, c: &[u32], v: &[f64], x: &[f64]) -> Self {
        let xi = x[i];
        let mut s = RowSums {
            row_sum: -v.iter().sum::<f64>(),
            positive: 0.0,
            q: 0.0,
            p_plus: 0.0,
            p_minus: 0.0,
            rise: 0.0,
            fall: 0.0,
            w_up: 0.0,
            w_down: 0.0,
            negative: false,
        };
        let diag = c
            .iter()
            .zip(v)
            .find(|(&j, _)| j as usize == i)
            .map_or(0.0, |(_, &w)| -w);
        for (&j, &w) in c.iter().zip(v) {
            let (j, a) = (j as usize, w.abs());
            if j == i {
                continue;
            }
            // w = -A_IJ: positive is an M-matrix coupling, negative an antidiffusive one
            s.negative |= -w > 1e-12 * diag.abs();
            s.positive += w.max(0.0);
            s.q += a;
            let f = (-w).max(0.0) * (xi - x[j]);
            if f > 0.0 {
                s.p_plus += f;
            } else {
                s.p_minus += f;
            }
            if x[j] > xi {
                (s.rise, s.w_up) = (s.rise + a * (x[j] - xi), s.w_up + a);
            } else if x[j] < xi {
                (s.fall, s.w_down) = (s.fall + a * (xi - x[j]), s.w_down + a);
            }
        }
        s
    }
}

impl<const D: usize> UnrestrictedSystem<'_, D> {
    /// $B(x)$ restricted to the unknowns, its right-hand side, and the residual of the limited
    /// equations at `x` (particle-indexed, Dirichlet values in place).
    fn linearised(&self, x: &[f64], unknowns: &[usize], index: &[u32]) -> Linearised {
        let n = unknowns.len();
        let (matrix, per_row) = CsrMatrix::par_build_with(n, n, |r, cols, vals| {
            let i = unknowns[r];
            let (c, v) = self.rows.row(r);
            ROW.with_borrow_mut(|b_row| {
                let (negative, limited) = limited_row(i, c, v, x, b_row);
                let (mut rhs, mut bx) = (self.base[i], 0.0);
                for (&j, &b) in c.iter().zip(b_row.iter()) {
                    bx += b * x[j as usize];
                    match index[j as usize] {
                        u32::MAX => rhs -= b * self.dirichlet[j as usize],
                        k => {
                            cols.push(k);
                            vals.push(b);
                        }
                    }
                }
                (rhs, bx - self.base[i], negative, limited)
            })
        });
        let rhs = per_row.iter().map(|t| t.0).collect();
        Linearised {
            system: LinearSystem {
                matrix,
                rhs,
                unknowns: unknowns.to_vec(),
                neumann: None,
            },
            residual: per_row.iter().map(|t| t.1 * t.1).sum::<f64>().sqrt(),
            negative_rows: per_row.iter().filter(|t| t.2).count(),
            limited_rows: per_row.iter().filter(|t| t.3).count(),
        }
    }

    /// Solves the limited equations $Lp = b + F(p)$ by Picard steps with `solver` (see the
    /// module), from the low-order solution. Returns the last step's system (its matrix
    /// $B(p)$ is an M-matrix and $B(p)p = b$), the solution at the unknowns, the linear solver's
    /// report (its iterations summed over the steps) and the limiter's.
    ///
    /// # Errors
    /// [`Error::NoConvergence`] where the steps do not reach the tolerance, or the linear
    /// solver's errors.
    pub fn solve(
        &self,
        solver: SolverKind,
        params: &LimiterParams,
    ) -> Result<(LinearSystem, Vec<f64>, SolveInfo, LimiterReport)> {
        let t0 = Instant::now();
        let (unknowns, index) = unknown_index(self.cloud);
        let mut x = self.dirichlet.to_vec();
        for &i in &unknowns {
            x[i] = 0.0;
        }
        let mut report = LimiterReport::default();
        let mut linear: Option<LinearStep> = None;
        let mut info = SolveInfo::default();
        let mut anderson = Anderson::new(params.anderson_depth);
        // the iterate is a plain step's solution (not a mixture): only such is returned
        let mut plain = true;
        loop {
            // each step may be an LU solve, which does not poll for an interrupt itself
            crate::error::check_interrupt()?;
            let step = self.linearised(&x, &unknowns, &index);
            let scale = step.system.rhs.iter().map(|b| b * b).sum::<f64>().sqrt();
            let scale = scale.max(f64::MIN_POSITIVE);
            let residual = step.residual / scale;
            report.history.push(residual);
            report.rows_with_negative_couplings = step.negative_rows;
            report.limited_rows = step.limited_rows;
            report.residual = residual;
            let mut converged = report.picard_iterations > 0 && residual <= params.tolerance;
            if converged && !plain {
                // one plain step from the converged mixture: the answer solves B(p) p = b
                converged = false;
                anderson = Anderson::new(0);
            }
            if converged || report.picard_iterations >= params.max_iterations {
                if !converged {
                    return Err(Error::NoConvergence {
                        iterations: report.picard_iterations,
                        residual,
                    });
                }
                let solution = unknowns.iter().map(|&i| x[i]).collect();
                info.solver = format!("afc limiter, Picard steps by {}", info.solver);
                info.iterations = report.linear_iterations;
                info.residual = residual;
                info.solve_seconds = t0.elapsed().as_secs_f64() - info.setup_seconds;
                return Ok((step.system, solution, info, report));
            }
            let current: Vec<f64> = unknowns.iter().map(|&i| x[i]).collect();
            let a = &step.system.matrix;
            let ls = match &linear {
                Some(ls) => ls,
                None => linear.insert(LinearStep::new(solver, a, &mut info)?),
            };
            let (y, its) = ls.solve(a, &step.system.rhs, &current)?;
            report.picard_iterations += 1;
            report.linear_iterations += its;
            let next = anderson.next(&current, y);
            plain = next.1;
            for (k, &i) in unknowns.iter().enumerate() {
                x[i] = next.0[k];
            }
        }
    }
}

/// Anderson acceleration of the fixed-point map $G(p) = B(p)^{-1} b$: the next iterate is
/// $G(p_k) - \sum_j \gamma_j \Delta G_j$ with $\gamma$ minimising
/// $\|f_k - \sum_j \gamma_j \Delta f_j\|_2$, $f = G(p) - p$, over the last `depth` differences.
struct Anderson {
    depth: usize,
    last: Option<(Vec<f64>, Vec<f64>)>,
    /// $(\Delta G_j, \Delta f_j)$, newest last.
    differences: std::collections::VecDeque<(Vec<f64>, Vec<f64>)>,
}

impl Anderson {
    fn new(depth: usize) -> Self {
        Self {
            depth,
            last: None,
            differences: Default::default(),
        }
    }

    /// The next iterate from the current one `p` and its image `g = G(p)`, and whether it is
    /// `g` itself (a plain step).
    fn next(&mut self, p: &[f64], g: Vec<f64>) -> (Vec<f64>, bool) {
        if self.depth == 0 {
            return (g, true);
        }
        let f: Vec<f64> = g.iter().zip(p).map(|(g, p)| g - p).collect();
        if let Some((g0, f0)) = self.last.take() {
            let dg = g.iter().zip(&g0).map(|(a, b)| a - b).collect();
            let df = f.iter().zip(&f0).map(|(a, b)| a - b).collect();
            self.differences.push_back((dg, df));
            if self.differences.len() > self.depth {
                self.differences.pop_front();
            }
        }
        self.last = Some((g.clone(), f.clone()));
        let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(a, b)| a * b).sum::<f64>();
        let m = self.differences.len();
        if m == 0 {
            return (g, true);
        }
        let mut normal: Vec<Vec<f64>> = (0..m)
            .map(|i| {
                (0..m)
                    .map(|j| dot(&self.differences[i].1, &self.differences[j].1))
                    .collect()
            })
            .collect();
        let trace: f64 = (0..m).map(|i| normal[i][i]).sum();
        for (i, row) in normal.iter_mut().enumerate() {
            row[i] += 1e-12 * trace;
        }
        let rhs = (0..m).map(|i| dot(&self.differences[i].1, &f)).collect();
        let Some(gamma) = crate::linalg::solve_small(normal, rhs) else {
            self.differences.clear();
            return (g, true);
        };
        let mut x = g;
        for (c, (dg, _)) in gamma.iter().zip(&self.differences) {
            for (x, d) in x.iter_mut().zip(dg) {
                *x -= c * d;
            }
        }
        (x, false)
    }
}

/// The relative tolerance of a Picard step's Krylov solve for its correction (the solver's own
/// where that is looser).
const CORRECTION_TOLERANCE: f64 = 1e-3;

/// The linear solver of the Picard steps: the LU of each step's matrix, or a Krylov method
/// on the correction preconditioned from the first step's matrix (the low-order one, up to
/// the couplings the Dirichlet data add), or any other method set up anew each step.
enum LinearStep {
    Direct,
    Krylov {
        method: KrylovMethod,
        params: KrylovParams,
        pc: Box<dyn Preconditioner>,
    },
    Other(Method),
}

impl LinearStep {
    fn new(solver: SolverKind, a: &CsrMatrix, info: &mut SolveInfo) -> Result<Self> {
        let t = Instant::now();
        let method = solver.method_for(a);
        info.solver = method.label();
        let step = match method {
            Method::Direct => LinearStep::Direct,
            Method::Krylov {
                method,
                preconditioner,
                params,
            } => LinearStep::Krylov {
                method,
                params,
                pc: preconditioner.build_from(a.clone())?,
            },
            other => LinearStep::Other(other),
        };
        info.setup_seconds = t.elapsed().as_secs_f64();
        Ok(step)
    }

    /// Solves $Ay = b$ (`x` the current iterate); the solution and the iterations.
    fn solve(&self, a: &CsrMatrix, b: &[f64], x: &[f64]) -> Result<(Vec<f64>, usize)> {
        match self {
            LinearStep::Direct => {
                let (y, _) = LuFactors::new(a)?.solve(a, b, true)?;
                Ok((y, 1))
            }
            LinearStep::Krylov { method, params, pc } => {
                let ax = a.mul_vec(x);
                let r: Vec<f64> = b.iter().zip(&ax).map(|(b, ax)| b - ax).collect();
                // the correction to CORRECTION_TOLERANCE of its own residual: as the steps
                // converge, that residual is the limited equations', so the answer solves its
                // M-matrix system to CORRECTION_TOLERANCE times the limiter's tolerance
                let loose = KrylovParams {
                    tolerance: params.tolerance.max(CORRECTION_TOLERANCE),
                    ..*params
                };
                let (dy, info) = krylov_solve(*method, a, &r, &loose, pc.as_ref(), 0.0)?;
                Ok((
                    x.iter().zip(&dy).map(|(x, d)| x + d).collect(),
                    info.iterations,
                ))
            }
            LinearStep::Other(method) => {
                let (y, info) = method.prepare(a, Some(a), None)?.solve(b)?;
                Ok((y, info.iterations))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A row with one negative coupling (A = -l = [-1, 1.5, -1, 0.5], so w = 1, 1, -0.5 at
    /// columns 0, 2, 3): on linear data the flux stays inside its bound and the row gives
    /// A x; at a local maximum the positive flux is cut and the row is the low-order one.
    #[test]
    fn a_row_keeps_its_flux_inside_the_bounds_and_cuts_it_at_a_maximum() {
        let c = [0u32, 1, 2, 3];
        let v = [1.0, -1.5, 1.0, -0.5];
        let mut out = Vec::new();
        let x = [0.0, 1.0, 2.0, 3.0];
        let (negative, limited) = limited_row(1, &c, &v, &x, &mut out);
        assert!(negative && !limited);
        let bx: f64 = out.iter().zip(&x).map(|(b, x)| b * x).sum();
        let ax: f64 = v.iter().zip(&x).map(|(l, x)| -l * x).sum();
        assert!((bx - ax).abs() < 1e-14, "{bx} vs {ax}");
        // the flux -1 rides on the couplings to the lower columns (column 0): an M-matrix row
        assert_eq!(out, vec![-2.0, 3.0, -1.0, 0.0]);
        let x = [0.0, 5.0, 2.0, 3.0];
        let (_, limited) = limited_row(1, &c, &v, &x, &mut out);
        assert!(limited);
        assert_eq!(out, vec![-1.0, 2.0, -1.0, 0.0]);
        // an M-matrix row has nothing to limit
        let v = [1.0, -2.0, 1.0, 0.0];
        let (negative, limited) = limited_row(1, &c, &v, &x, &mut out);
        assert!(!negative && !limited);
        assert_eq!(out, vec![-1.0, 2.0, -1.0, 0.0]);
    }
}
