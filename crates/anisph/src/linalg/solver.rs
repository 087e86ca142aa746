//! The solvers by name ([`SolverKind`]) and the factory at the top of `linalg`: what a
//! solver does with a system ([`SolverKind::method_for`], [`Method`]), the set-up
//! ([`Method::prepare`] → [`PreparedSolver`]) and the preconditioners ([`PrecondKind::build`]).

use super::amg::Amg;
use super::base::{
    Identity, KrylovParams, LinearOperator, LinearSolver, Preconditioner, SolveInfo,
};
use super::direct::LuFactors;
use super::hypre::{self, HypreMethod};
use super::krylov::{self, KrylovMethod};
use super::precond::{Ilu0, Jacobi, PrecondKind};
use super::CsrMatrix;
use crate::error::{Error, Result};
use std::borrow::Cow;

/// Up to this many non-zeros `auto` uses the sparse LU, above it AMG-preconditioned GMRES.
/// Measured on this project's 2-core machine (`cargo run --release -p anisph --example
/// solvers`): for the deck's full 2D scheme LU and GMRES+AMG break even near 5·10⁴ non-zeros
/// (n = 30: 0.08 s against 0.06 s; n = 50, 1.5·10⁵ non-zeros: 0.29 s against 0.02 s).
pub const AUTO_DIRECT_LIMIT: usize = 50_000;

/// The smallest relative residual an iterative solve may be asked for: rounding in the
/// products alone leaves about 1e-15 times the condition number.
pub const MIN_TOLERANCE: f64 = 1e-14;

/// The solvers anisph offers, by name.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SolverKind {
    /// Sparse LU with partial pivoting (faer).
    Direct,
    /// A Krylov method with a preconditioner.
    Krylov {
        /// GMRES, BiCGStab or CG.
        method: KrylovMethod,
        /// The preconditioner.
        preconditioner: PrecondKind,
        /// Tolerance, iteration limit, restart.
        params: KrylovParams,
    },
    /// hypre's Krylov method with BoomerAMG (feature `hypre`).
    Hypre {
        /// GMRES, BiCGStab or BoomerAMG alone.
        method: HypreMethod,
        /// Tolerance, iteration limit, restart.
        params: KrylovParams,
    },
    /// Sparse LU up to [`AUTO_DIRECT_LIMIT`] non-zeros or for a matrix with a zero diagonal
    /// (a bordered pure-Neumann system), GMRES + AMG otherwise, falling back to LU if GMRES
    /// does not converge (the report's solver name says so).
    Auto {
        /// The iterative parameters above the limit.
        params: KrylovParams,
    },
}

impl Default for SolverKind {
    /// `auto` with tolerance $10^{-10}$.
    fn default() -> Self {
        SolverKind::Auto {
            params: KrylovParams::default(),
        }
    }
}

impl SolverKind {
    /// The name used in case files.
    pub fn name(self) -> &'static str {
        match self {
            SolverKind::Direct => "direct",
            SolverKind::Krylov { method, .. } => method.name(),
            SolverKind::Hypre { method, .. } => method.name(),
            SolverKind::Auto { .. } => "auto",
        }
    }

    /// `name` plus the preconditioner, e.g. `gmres+amg`.
    pub fn label(self) -> String {
        match self {
            SolverKind::Krylov {
                method,
                preconditioner,
                ..
            } => format!("{}+{}", method.name(), preconditioner.name()),
            other => other.name().to_string(),
        }
    }

    /// A solver by name (`direct`, `gmres`, `bicgstab`, `cg`, `auto`, and with the `hypre`
    /// feature `hypre-gmres`, `hypre-bicgstab`, `hypre-amg`), with the preconditioner
    /// (default `amg`) and the iterative parameters (defaults $10^{-10}$, 10 000, restart 50).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for an unknown name or a bad parameter.
    pub fn from_spec(
        name: &str,
        preconditioner: Option<&str>,
        tolerance: Option<f64>,
        max_iterations: Option<usize>,
        restart: Option<usize>,
    ) -> Result<Self> {
        let tolerance = tolerance.unwrap_or(1e-10);
        if !(tolerance > 0.0 && tolerance < 1.0) {
            return Err(Error::parameter(
                "solver.tolerance",
                format!("must be in (0, 1), got {tolerance}"),
            ));
        }
        if tolerance < MIN_TOLERANCE {
            return Err(Error::parameter(
                "solver.tolerance",
                format!("{tolerance:e} is below {MIN_TOLERANCE:e}, which double precision cannot reach on these systems: the solver would run to its iteration limit"),
            ));
        }
        for (key, value) in [
            ("solver.max_iterations", max_iterations),
            ("solver.restart", restart),
        ] {
            if value == Some(0) {
                return Err(Error::parameter(key, "must be at least 1, got 0"));
            }
        }
        let params = KrylovParams {
            tolerance,
            max_iterations: max_iterations.unwrap_or(10_000),
            restart: restart.unwrap_or(50),
        };
        if let Some(method) = HypreMethod::from_name(name) {
            if preconditioner.is_some() {
                return Err(Error::parameter(
                    "solver.preconditioner",
                    format!("`{name}` is preconditioned by BoomerAMG and takes no other"),
                ));
            }
            return Ok(SolverKind::Hypre { method, params });
        }
        let method = match name {
            "direct" | "auto" => {
                if preconditioner.is_some() {
                    return Err(Error::parameter(
                        "solver.preconditioner",
                        format!("`{name}` takes no preconditioner"),
                    ));
                }
                return Ok(if name == "direct" {
                    SolverKind::Direct
                } else {
                    SolverKind::Auto { params }
                });
            }
            "gmres" => KrylovMethod::Gmres,
            "bicgstab" => KrylovMethod::Bicgstab,
            "cg" => KrylovMethod::Cg,
            _ => {
                return Err(Error::parameter(
                    "solver",
                    format!(
                        "unknown solver `{name}` (expected direct, auto, gmres, bicgstab, cg, hypre-gmres, hypre-bicgstab or hypre-amg)"
                    ),
                ))
            }
        };
        let preconditioner = match preconditioner {
            Some(p) => p.parse::<PrecondKind>()?,
            None => PrecondKind::Amg,
        };
        Ok(SolverKind::Krylov {
            method,
            preconditioner,
            params,
        })
    }

    /// As [`SolverKind::from_spec`] without preconditioner and restart.
    ///
    /// # Errors
    /// As [`SolverKind::from_spec`].
    pub fn from_name(
        name: &str,
        tolerance: Option<f64>,
        max_iterations: Option<usize>,
    ) -> Result<Self> {
        Self::from_spec(name, None, tolerance, max_iterations, None)
    }
}

impl std::str::FromStr for SolverKind {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s.split_once('+') {
            Some((m, p)) => Self::from_spec(m, Some(p), None, None, None),
            None => Self::from_name(s, None, None),
        }
    }
}

/// What a solver does with one system: its answer to the solve stage's one question
/// ([`SolverKind::method_for`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Method {
    /// The sparse LU of the assembled matrix.
    Direct,
    /// A Krylov method on the operator with a preconditioner built from a matrix.
    Krylov {
        /// GMRES, BiCGStab or CG.
        method: KrylovMethod,
        /// The preconditioner.
        preconditioner: PrecondKind,
        /// Tolerance, iteration limit, restart.
        params: KrylovParams,
    },
    /// hypre on the assembled matrix.
    Hypre {
        /// GMRES, BiCGStab or BoomerAMG alone.
        method: HypreMethod,
        /// Tolerance, iteration limit, restart.
        params: KrylovParams,
    },
}

impl SolverKind {
    /// What this solver does with the assembled matrix `a`: `auto` takes the LU up to
    /// [`AUTO_DIRECT_LIMIT`] non-zeros or for a zero diagonal (a bordered pure-Neumann system),
    /// GMRES + AMG above; the others are what they name.
    pub fn method_for(&self, a: &CsrMatrix) -> Method {
        match self {
            SolverKind::Auto { .. } if has_zero_diagonal(a) => Method::Direct,
            _ => self.method_for_nnz(a.nnz()),
        }
    }

    /// [`SolverKind::method_for`] a matrix of `nnz` non-zeros without a zero diagonal.
    pub fn method_for_nnz(&self, nnz: usize) -> Method {
        match *self {
            SolverKind::Direct => Method::Direct,
            SolverKind::Auto { .. } if nnz <= AUTO_DIRECT_LIMIT => Method::Direct,
            SolverKind::Auto { params } => Method::Krylov {
                method: KrylovMethod::Gmres,
                preconditioner: PrecondKind::Amg,
                params,
            },
            SolverKind::Krylov {
                method,
                preconditioner,
                params,
            } => Method::Krylov {
                method,
                preconditioner,
                params,
            },
            SolverKind::Hypre { method, params } => Method::Hypre { method, params },
        }
    }

    /// True for `auto`, whose failed GMRES falls back on the LU (the solve stage does it).
    pub fn is_auto(&self) -> bool {
        matches!(self, SolverKind::Auto { .. })
    }

    /// The iterative parameters (tolerance, iteration limit, restart), `None` for the direct
    /// solver. For `auto` they apply above [`AUTO_DIRECT_LIMIT`].
    pub fn params_mut(&mut self) -> Option<&mut KrylovParams> {
        match self {
            SolverKind::Krylov { params, .. }
            | SolverKind::Auto { params }
            | SolverKind::Hypre { params, .. } => Some(params),
            SolverKind::Direct => None,
        }
    }
}

impl PrecondKind {
    /// Builds the preconditioner of `a` (anisph's AMG borrows it as its finest level).
    ///
    /// # Errors
    /// [`Error::Solver`] for a zero diagonal (Jacobi, ILU(0)) or a zero pivot (ILU(0)), or
    /// BoomerAMG without the `hypre` feature.
    pub fn build<'a>(self, a: &'a CsrMatrix) -> Result<Box<dyn Preconditioner + 'a>> {
        self.build_on(Cow::Borrowed(a))
    }

    /// [`PrecondKind::build`] from a matrix handed over (anisph's AMG takes it as its finest
    /// level).
    ///
    /// # Errors
    /// As [`PrecondKind::build`].
    pub fn build_from(self, a: CsrMatrix) -> Result<Box<dyn Preconditioner>> {
        self.build_on(Cow::Owned(a))
    }

    fn build_on<'a>(self, a: Cow<'a, CsrMatrix>) -> Result<Box<dyn Preconditioner + 'a>> {
        Ok(match self {
            PrecondKind::None => Box::new(Identity),
            PrecondKind::Jacobi => Box::new(Jacobi::new(&a)?),
            PrecondKind::Ilu0 => Box::new(Ilu0::new(&a)?),
            PrecondKind::Amg => Box::new(Amg::with_finest(a, &Default::default())?),
            PrecondKind::BoomerAmg => hypre::boomeramg(&a)?,
        })
    }
}

impl Method {
    /// Sets the method up: the LU of `matrix`, or the preconditioner of a Krylov method on
    /// `a`, built from `preconditioner_from` (or `matrix`), or hypre on `matrix`. The set-up is
    /// done once, here, and serves every right-hand side given to [`PreparedSolver::solve`].
    ///
    /// # Errors
    /// [`Error::Solver`] where the method needs a matrix and none is given, or the matrix does
    /// not fit `a`; a failed factorisation or preconditioner set-up.
    pub fn prepare<'a>(
        self,
        a: &'a dyn LinearOperator,
        matrix: Option<&'a CsrMatrix>,
        preconditioner_from: Option<CsrMatrix>,
    ) -> Result<PreparedSolver<'a>> {
        let need = |what: &str| Error::Solver {
            solver: self.label(),
            message: format!("needs {what}"),
        };
        let t0 = std::time::Instant::now();
        let stage = match self {
            Method::Direct => Stage::Direct {
                lu: Box::new(LuFactors::new(
                    matrix.ok_or_else(|| need("the assembled matrix"))?,
                )?),
            },
            Method::Hypre { method, params } => Stage::Hypre { method, params },
            Method::Krylov {
                method,
                preconditioner,
                params,
            } => {
                let m = match (preconditioner_from, matrix) {
                    (Some(p), _) if p.nrows() != a.nrows() => {
                        return Err(need("a preconditioner matrix with the operator's rows"))
                    }
                    (Some(p), _) => preconditioner.build_from(p)?,
                    (None, Some(m)) => preconditioner.build(m)?,
                    (None, None) => return Err(need("a matrix to build its preconditioner from")),
                };
                Stage::Krylov { method, params, m }
            }
        };
        if matches!(self, Method::Hypre { .. }) && matrix.is_none() {
            return Err(need("the assembled matrix"));
        }
        Ok(PreparedSolver {
            a,
            matrix,
            stage,
            label: self.label(),
            setup_seconds: t0.elapsed().as_secs_f64(),
            solved: std::sync::atomic::AtomicBool::new(false),
        })
    }

    /// `direct`, `gmres+amg`, `hypre-gmres`, ...
    pub fn label(&self) -> String {
        match self {
            Method::Direct => "direct".into(),
            Method::Krylov {
                method,
                preconditioner,
                ..
            } => format!("{}+{}", method.name(), preconditioner.name()),
            Method::Hypre { method, .. } => method.name().into(),
        }
    }
}

/// A method set up for one system by [`Method::prepare`].
pub struct PreparedSolver<'a> {
    a: &'a dyn LinearOperator,
    matrix: Option<&'a CsrMatrix>,
    stage: Stage<'a>,
    label: String,
    setup_seconds: f64,
    /// A solve has reported the set-up time already.
    solved: std::sync::atomic::AtomicBool,
}

enum Stage<'a> {
    Direct {
        lu: Box<LuFactors>,
    },
    Krylov {
        method: KrylovMethod,
        params: KrylovParams,
        m: Box<dyn Preconditioner + 'a>,
    },
    /// hypre sets itself up per solve.
    Hypre {
        method: HypreMethod,
        params: KrylovParams,
    },
}

impl<'a> PreparedSolver<'a> {
    /// The solver's name as its reports give it.
    pub fn label(&self) -> &str {
        &self.label
    }

    /// The same set-up under another name.
    pub fn labelled(mut self, label: String) -> Self {
        self.label = label;
        self
    }

    /// True for a Krylov method (which can fail to converge).
    pub fn is_iterative(&self) -> bool {
        matches!(self.stage, Stage::Krylov { .. })
    }

    /// Solves $Ax = b$ and reports; the set-up time is reported by the first solve only.
    ///
    /// # Errors
    /// [`Error::Solver`] for a right-hand side of the wrong length or a failed solve;
    /// [`Error::NoConvergence`] for a Krylov method.
    pub fn solve(&self, b: &[f64]) -> Result<(Vec<f64>, SolveInfo)> {
        let n = self.a.nrows();
        if b.len() != n {
            return Err(Error::Solver {
                solver: self.label.clone(),
                message: format!(
                    "the operator has {n} rows and the right-hand side {} entries",
                    b.len()
                ),
            });
        }
        let first = !self.solved.swap(true, std::sync::atomic::Ordering::Relaxed);
        let setup = if first { self.setup_seconds } else { 0.0 };
        let (x, mut info) = match &self.stage {
            Stage::Direct { lu } => {
                let a = self.matrix.expect("the LU's matrix");
                let (x, mut info) = lu.solve(a, b, first)?;
                info.setup_seconds = if first { info.setup_seconds } else { 0.0 };
                (x, info)
            }
            Stage::Hypre { method, params } => {
                return hypre::solve(*method, self.matrix.expect("hypre's matrix"), b, params)
            }
            Stage::Krylov { method, params, m } => {
                krylov::solve(*method, self.a, b, params, m.as_ref(), setup)?
            }
        };
        info.solver.clone_from(&self.label);
        Ok((x, info))
    }
}

/// The report's solver name where `auto` fell back on the LU because GMRES + AMG failed with `e`.
pub(crate) fn auto_fallback_label(e: &Error) -> String {
    format!("auto: direct (gmres+amg failed: {e})")
}

fn has_zero_diagonal(a: &CsrMatrix) -> bool {
    (0..a.nrows()).any(|i| a.get(i, i) == 0.0)
}

impl LinearSolver for SolverKind {
    /// The method [`SolverKind::method_for`] `a`, set up and solved once (no fallback: that is
    /// the solve stage's, `crate::solve`).
    fn solve(&self, a: &CsrMatrix, b: &[f64]) -> Result<(Vec<f64>, SolveInfo)> {
        let method = self.method_for(a);
        let prepared = method.prepare(a, Some(a), None)?;
        let prepared = match self {
            SolverKind::Auto { .. } => prepared.labelled(format!("auto: {}", method.label())),
            _ => prepared,
        };
        prepared.solve(b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_iterative_parameters_are_named() {
        let spec = |t, m, r| SolverKind::from_spec("gmres", None, t, m, r).map(|_| ());
        for (t, m, r, key) in [
            (Some(0.0), None, None, "solver.tolerance"),
            (Some(1.0), None, None, "solver.tolerance"),
            (Some(f64::NAN), None, None, "solver.tolerance"),
            (None, Some(0), None, "solver.max_iterations"),
            (None, None, Some(0), "solver.restart"),
        ] {
            let e = spec(t, m, r).unwrap_err().to_string();
            assert!(e.contains(key), "{key}: {e}");
        }
        assert!(spec(Some(1e-8), Some(1), Some(1)).is_ok());
        assert!(spec(None, None, None).is_ok());
    }

    #[test]
    fn params_mut_reaches_every_iterative_solver_and_not_lu() {
        for name in ["auto", "gmres+amg", "cg+jacobi", "hypre-gmres", "direct"] {
            let mut s: SolverKind = name.parse().unwrap();
            let parsed = s;
            match s.params_mut() {
                Some(p) => {
                    p.tolerance = 1e-3;
                    assert_ne!(s, parsed, "{name}: the change did not reach the solver");
                }
                None => assert_eq!(s, SolverKind::Direct, "{name}"),
            }
        }
    }
}
