//! The vocabulary the rest of `linalg` shares, at the bottom of its imports: operators given
//! by their products, preconditioners, iteration parameters, what a solve reports, and the
//! residual. Nothing here builds a solver; [`super::SolverKind`] does.

use super::CsrMatrix;
use crate::error::Result;

/// A square linear operator, applied in parallel. [`CsrMatrix`] is one; the full scheme's
/// factored operator ([`crate::assembly::FactoredSystem`]) is another.
pub trait LinearOperator: Sync {
    /// The number of rows (and columns).
    fn nrows(&self) -> usize;

    /// $y = Ax$ into `y`.
    ///
    /// # Panics
    /// If `x` or `y` is not `nrows()` long.
    fn apply_into(&self, x: &[f64], y: &mut [f64]);

    /// $y = Ax$.
    fn apply(&self, x: &[f64]) -> Vec<f64> {
        let mut y = vec![0.0; self.nrows()];
        self.apply_into(x, &mut y);
        y
    }
}

impl LinearOperator for CsrMatrix {
    fn nrows(&self) -> usize {
        CsrMatrix::nrows(self)
    }

    fn apply_into(&self, x: &[f64], y: &mut [f64]) {
        self.mul_vec_into(x, y);
    }
}

/// $A + u v^T$: an operator and a rank-one update, applied without forming the update (a
/// bordered singular system's regularisation, for instance).
pub struct RankOneUpdate<'a> {
    /// $A$.
    pub a: &'a dyn LinearOperator,
    /// $u$.
    pub u: Vec<f64>,
    /// $v$.
    pub v: Vec<f64>,
}

impl LinearOperator for RankOneUpdate<'_> {
    fn nrows(&self) -> usize {
        self.a.nrows()
    }

    fn apply_into(&self, x: &[f64], y: &mut [f64]) {
        self.a.apply_into(x, y);
        let s: f64 = self.v.iter().zip(x).map(|(v, x)| v * x).sum();
        for (yk, uk) in y.iter_mut().zip(&self.u) {
            *yk += s * uk;
        }
    }
}

/// $z = M^{-1} r$ for a fixed preconditioner $M$.
pub trait Preconditioner: Sync {
    /// Applies the preconditioner; `z` is overwritten.
    fn apply(&self, r: &[f64], z: &mut [f64]);
}

/// No preconditioning.
#[derive(Clone, Copy, Debug)]
pub struct Identity;

impl Preconditioner for Identity {
    fn apply(&self, r: &[f64], z: &mut [f64]) {
        z.copy_from_slice(r);
    }
}

/// Stopping and restart parameters.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct KrylovParams {
    /// Relative residual $\|b - Ax\|/\|b\|$ to reach (default $10^{-10}$).
    pub tolerance: f64,
    /// Iteration limit (default 10 000).
    pub max_iterations: usize,
    /// GMRES restart length $m$ (default 50).
    pub restart: usize,
}

impl Default for KrylovParams {
    fn default() -> Self {
        Self {
            tolerance: 1e-10,
            max_iterations: 10_000,
            restart: 50,
        }
    }
}

/// What a solve reports.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct SolveInfo {
    /// Solver name (`direct`, or `gmres+amg`, ...).
    pub solver: String,
    /// Iterations (1 for a direct solve).
    pub iterations: usize,
    /// True relative residual $\|b - Ax\|_2 / \|b\|_2$.
    pub residual: f64,
    /// Set-up (factorisation or preconditioner) time in seconds.
    pub setup_seconds: f64,
    /// Solve time in seconds.
    pub solve_seconds: f64,
    /// Relative residual after each iteration (iterative solvers; the recurrence's estimate).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub history: Vec<f64>,
}

/// A solver for $Ax = b$ with square sparse $A$.
pub trait LinearSolver {
    /// Solves and reports.
    ///
    /// # Errors
    /// [`Error::Solver`](crate::Error::Solver) if the matrix is singular or the solve fails;
    /// [`Error::NoConvergence`](crate::Error::NoConvergence) for iterative solvers.
    fn solve(&self, a: &CsrMatrix, b: &[f64]) -> Result<(Vec<f64>, SolveInfo)>;
}

/// $\|b - Ax\|_2 / \|b\|_2$ (or $\|b - Ax\|_2$ if $b = 0$).
pub(crate) fn relative_residual(a: &dyn LinearOperator, x: &[f64], b: &[f64]) -> f64 {
    let ax = a.apply(x);
    let r: f64 = ax
        .iter()
        .zip(b)
        .map(|(p, q)| (q - p) * (q - p))
        .sum::<f64>()
        .sqrt();
    let nb: f64 = b.iter().map(|v| v * v).sum::<f64>().sqrt();
    if nb > 0.0 {
        r / nb
    } else {
        r
    }
}
