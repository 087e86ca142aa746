//! The solver interface.

use super::{CsrMatrix, DirectLu};
use crate::error::{Error, Result};

/// What a solve reports.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct SolveInfo {
    /// Solver name.
    pub solver: String,
    /// Iterations (1 for a direct solve).
    pub iterations: usize,
    /// True relative residual $\|b - Ax\|_2 / \|b\|_2$.
    pub residual: f64,
    /// Set-up (factorisation) time in seconds.
    pub setup_seconds: f64,
    /// Solve time in seconds.
    pub solve_seconds: f64,
}

/// A solver for $Ax = b$ with square sparse $A$.
pub trait LinearSolver {
    /// Solves and reports.
    ///
    /// # Errors
    /// [`Error::Solver`] if the matrix is singular or the solve fails;
    /// [`Error::NoConvergence`] for iterative solvers.
    fn solve(&self, a: &CsrMatrix, b: &[f64]) -> Result<(Vec<f64>, SolveInfo)>;
}

/// The solvers anisph offers, by name.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SolverKind {
    /// Sparse LU with partial pivoting (faer).
    #[default]
    Direct,
}

impl SolverKind {
    /// The name used in case files.
    pub fn name(self) -> &'static str {
        match self {
            SolverKind::Direct => "direct",
        }
    }
}

impl std::str::FromStr for SolverKind {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "direct" => Ok(SolverKind::Direct),
            _ => Err(Error::parameter(
                "solver",
                format!("unknown solver `{s}` (expected direct)"),
            )),
        }
    }
}

impl LinearSolver for SolverKind {
    fn solve(&self, a: &CsrMatrix, b: &[f64]) -> Result<(Vec<f64>, SolveInfo)> {
        match self {
            SolverKind::Direct => DirectLu.solve(a, b),
        }
    }
}

/// $\|b - Ax\|_2 / \|b\|_2$ (or $\|b - Ax\|_2$ if $b = 0$).
pub(crate) fn relative_residual(a: &CsrMatrix, x: &[f64], b: &[f64]) -> f64 {
    let ax = a.mul_vec(x);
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
