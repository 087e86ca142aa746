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
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum SolverKind {
    /// Sparse LU with partial pivoting (faer).
    #[default]
    Direct,
    /// BiCGStab with a Jacobi preconditioner.
    Bicgstab {
        /// Relative residual to reach.
        tolerance: f64,
        /// Iteration limit.
        max_iterations: usize,
    },
}

impl SolverKind {
    /// The name used in case files.
    pub fn name(self) -> &'static str {
        match self {
            SolverKind::Direct => "direct",
            SolverKind::Bicgstab { .. } => "bicgstab",
        }
    }

    /// A solver by name, with the iterative parameters (defaults 1e-10 and 10 000).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for an unknown name or a bad parameter.
    pub fn from_name(
        name: &str,
        tolerance: Option<f64>,
        max_iterations: Option<usize>,
    ) -> Result<Self> {
        match name {
            "direct" => Ok(SolverKind::Direct),
            "bicgstab" => {
                let tolerance = tolerance.unwrap_or(1e-10);
                if !(tolerance > 0.0 && tolerance < 1.0) {
                    return Err(Error::parameter(
                        "solver.tolerance",
                        format!("must be in (0, 1), got {tolerance}"),
                    ));
                }
                Ok(SolverKind::Bicgstab {
                    tolerance,
                    max_iterations: max_iterations.unwrap_or(10_000).max(1),
                })
            }
            _ => Err(Error::parameter(
                "solver",
                format!("unknown solver `{name}` (expected direct or bicgstab)"),
            )),
        }
    }
}

impl std::str::FromStr for SolverKind {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        Self::from_name(s, None, None)
    }
}

impl LinearSolver for SolverKind {
    fn solve(&self, a: &CsrMatrix, b: &[f64]) -> Result<(Vec<f64>, SolveInfo)> {
        match *self {
            SolverKind::Direct => DirectLu.solve(a, b),
            SolverKind::Bicgstab {
                tolerance,
                max_iterations,
            } => super::krylov::bicgstab(a, b, tolerance, max_iterations),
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
