//! The solver interface.

use super::direct::LuFactors;
use super::hypre::{self, HypreMethod};
use super::krylov::{self, AmgMatrix, DeviatoricForm, KrylovMethod, KrylovParams};
use super::precond::PrecondKind;
use super::{CsrMatrix, LinearOperator};
use crate::error::{Error, Result};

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
    /// [`Error::Solver`] if the matrix is singular or the solve fails;
    /// [`Error::NoConvergence`] for iterative solvers.
    fn solve(&self, a: &CsrMatrix, b: &[f64]) -> Result<(Vec<f64>, SolveInfo)>;
}

/// Up to this many non-zeros `auto` uses the sparse LU, above it AMG-preconditioned GMRES.
/// Measured on this project's 2-core machine (`cargo run --release -p anisph --example
/// solvers`): for the deck's full 2D scheme LU and GMRES+AMG break even near 5·10⁴ non-zeros
/// (n = 30: 0.08 s against 0.06 s; n = 50, 1.5·10⁵ non-zeros: 0.29 s against 0.02 s).
pub const AUTO_DIRECT_LIMIT: usize = 50_000;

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
            amg_matrix: AmgMatrix::default(),
            deviatoric: Default::default(),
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
            Some(p) => PrecondKind::from_name(p)?,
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

impl SolverKind {
    /// The same solver with `[solver] amg_matrix` set (no effect on solvers without anisph's
    /// AMG).
    pub fn with_amg_matrix(mut self, m: AmgMatrix) -> Self {
        if let Some(params) = self.params_mut() {
            params.amg_matrix = m;
        }
        self
    }

    /// The same solver with `[solver] deviatoric` set (no effect on solvers without anisph's
    /// AMG of the spherical part).
    pub fn with_deviatoric(mut self, f: DeviatoricForm) -> Self {
        if let Some(params) = self.params_mut() {
            params.deviatoric = f;
        }
        self
    }

    /// The Krylov method this solver runs on a full scheme kept factored
    /// ([`crate::assembly::FactoredSystem`], [`SolverKind::solve_operator`]): where it would
    /// build anisph's AMG from the spherical part (`amg_matrix = "spherical"`) and
    /// `deviatoric = "factored"`, for an AMG-preconditioned Krylov method or `auto` (GMRES);
    /// `None` for every other solver, which needs the matrix multiplied out. `auto` keeps its
    /// direct solver for small systems: the caller checks [`AUTO_DIRECT_LIMIT`].
    pub fn factored_method(&self) -> Option<KrylovMethod> {
        self.factored().map(|(method, _)| method)
    }

    /// [`SolverKind::factored_method`] and its parameters.
    fn factored(&self) -> Option<(KrylovMethod, KrylovParams)> {
        self.spherical_amg()
            .filter(|(_, params)| params.deviatoric == DeviatoricForm::Factored)
    }

    /// The Krylov method and parameters where this solver would build anisph's AMG from a
    /// spherical part (`amg_matrix = "spherical"`): an AMG-preconditioned Krylov method, or
    /// `auto`'s GMRES (above its LU limit, which the callers check).
    fn spherical_amg(&self) -> Option<(KrylovMethod, KrylovParams)> {
        let (method, params) = match *self {
            SolverKind::Auto { params } => (KrylovMethod::Gmres, params),
            SolverKind::Krylov {
                method,
                preconditioner: PrecondKind::Amg,
                params,
            } => (method, params),
            _ => return None,
        };
        (params.amg_matrix == AmgMatrix::Spherical).then_some((method, params))
    }

    /// Solves $Ax = b$ for an operator `a` given by its products (a factored full scheme)
    /// with [`SolverKind::factored_method`] preconditioned by the AMG of `spherical` (its
    /// spherical part, same unknowns). The report's solver name says so.
    ///
    /// # Errors
    /// [`Error::Solver`] if this solver has no factored method or the sizes differ; as
    /// [`LinearSolver::solve`] otherwise.
    pub fn solve_operator(
        &self,
        a: &dyn LinearOperator,
        spherical: CsrMatrix,
        b: &[f64],
    ) -> Result<(Vec<f64>, SolveInfo)> {
        let Some((method, params)) = self.factored() else {
            return Err(Error::Solver {
                solver: self.label(),
                message: "needs the assembled matrix, not a factored operator".into(),
            });
        };
        if spherical.nrows() != a.nrows() || b.len() != a.nrows() {
            return Err(Error::Solver {
                solver: self.label(),
                message: format!(
                    "operator has {} rows, its spherical part {} and the right-hand side {}",
                    a.nrows(),
                    spherical.nrows(),
                    b.len()
                ),
            });
        }
        let t0 = std::time::Instant::now();
        let amg = super::amg::Amg::from_matrix(spherical, &Default::default())?;
        let setup = t0.elapsed().as_secs_f64();
        let (x, mut info) = krylov::solve(method, a, b, &params, &amg, setup)?;
        let auto = if matches!(self, SolverKind::Auto { .. }) {
            "auto: "
        } else {
            ""
        };
        info.solver = format!(
            "{auto}{}+{} (AMG of the spherical part, deviatoric part factored)",
            method.name(),
            PrecondKind::Amg.name()
        );
        Ok((x, info))
    }

    /// The iterative parameters (tolerance, iteration limit, restart, AMG matrix), `None` for
    /// the direct solver. For `auto` they apply above [`AUTO_DIRECT_LIMIT`].
    pub fn params_mut(&mut self) -> Option<&mut KrylovParams> {
        match self {
            SolverKind::Krylov { params, .. }
            | SolverKind::Auto { params }
            | SolverKind::Hypre { params, .. } => Some(params),
            SolverKind::Direct => None,
        }
    }

    /// Whether solving `a` would build anisph's AMG from a spherical-part matrix if the caller
    /// offered one ([`SolverKind::solve_with`]): `amg_matrix = "spherical"` and AMG in use
    /// (an AMG-preconditioned Krylov method, or `auto` above [`AUTO_DIRECT_LIMIT`]).
    pub fn wants_spherical_part(&self, a: &CsrMatrix) -> bool {
        self.spherical_amg().is_some()
            && (!matches!(self, SolverKind::Auto { .. })
                || (a.nnz() > AUTO_DIRECT_LIMIT && !has_zero_diagonal(a)))
    }

    /// Solves $Ax = b$; where anisph's AMG is the preconditioner and `spherical` is given (the
    /// spherical part of a full scheme, same unknowns), the AMG is built from it (taking it
    /// over as its finest level) and Krylov runs on `a` (strategy (b) of `anisph bench`). The
    /// report's solver name says so. ([`SolverKind::prepare`] then
    /// [`PreparedSolver::solve`].)
    ///
    /// # Errors
    /// As [`LinearSolver::solve`].
    pub fn solve_with(
        &self,
        a: &CsrMatrix,
        b: &[f64],
        spherical: Option<CsrMatrix>,
    ) -> Result<(Vec<f64>, SolveInfo)> {
        self.prepare(a, spherical)?.solve(b)
    }

    /// Sets the solver up for `a` (and `spherical`, as in [`SolverKind::solve_with`]): the LU
    /// factors or the preconditioner are built once, here, and serve every right-hand side
    /// given to [`PreparedSolver::solve`], with the same results, bit for bit, as a
    /// [`SolverKind::solve_with`] per right-hand side.
    ///
    /// # Errors
    /// As [`LinearSolver::solve`] (a failed factorisation or preconditioner set-up); `auto`
    /// falls back to LU instead where GMRES + AMG cannot be set up.
    pub fn prepare<'a>(
        &self,
        a: &'a CsrMatrix,
        spherical: Option<CsrMatrix>,
    ) -> Result<PreparedSolver<'a>> {
        let stage = match *self {
            SolverKind::Direct => Stage::Direct {
                lu: LuFactors::new(a)?,
                label: "direct".into(),
            },
            SolverKind::Hypre { method, params } => Stage::Hypre { method, params },
            SolverKind::Auto { params } => {
                if a.nnz() <= AUTO_DIRECT_LIMIT || has_zero_diagonal(a) {
                    Stage::Direct {
                        lu: LuFactors::new(a)?,
                        label: "auto: direct".into(),
                    }
                } else {
                    let gmres = krylov_stage(
                        KrylovMethod::Gmres,
                        PrecondKind::Amg,
                        params,
                        format!("{}+{}", KrylovMethod::Gmres.name(), PrecondKind::Amg.name()),
                        a,
                        spherical,
                    );
                    match gmres {
                        Ok(mut k) => {
                            k.label = format!("auto: {}", k.label);
                            k.fallback = Some(std::sync::OnceLock::new());
                            Stage::Krylov(k)
                        }
                        Err(e) => Stage::Direct {
                            lu: LuFactors::new(a)?,
                            label: auto_fallback_label(&e),
                        },
                    }
                }
            }
            SolverKind::Krylov {
                method,
                preconditioner,
                params,
            } => Stage::Krylov(krylov_stage(
                method,
                preconditioner,
                params,
                self.label(),
                a,
                spherical,
            )?),
        };
        Ok(PreparedSolver {
            a,
            stage,
            solved: std::sync::atomic::AtomicBool::new(false),
        })
    }
}

/// The Krylov stage of a [`PreparedSolver`]: the preconditioner built for `a` (or, for AMG
/// with `amg_matrix = "spherical"`, from `spherical`); `label` is the solver's name.
fn krylov_stage(
    method: KrylovMethod,
    preconditioner: PrecondKind,
    params: KrylovParams,
    label: String,
    a: &CsrMatrix,
    spherical: Option<CsrMatrix>,
) -> Result<KrylovStage> {
    let t0 = std::time::Instant::now();
    let (m, label): (Box<dyn super::Preconditioner>, _) =
        match (preconditioner, params.amg_matrix, spherical) {
            (PrecondKind::Amg, AmgMatrix::Spherical, Some(s)) => {
                assert_eq!(s.nrows(), a.nrows(), "spherical part: wrong size");
                (
                    Box::new(super::amg::Amg::from_matrix(s, &Default::default())?),
                    format!("{label} (AMG of the spherical part)"),
                )
            }
            _ => (preconditioner.build(a)?, label),
        };
    Ok(KrylovStage {
        method,
        params,
        m,
        setup_seconds: t0.elapsed().as_secs_f64(),
        label,
        fallback: None,
    })
}

/// A solver set up for one matrix by [`SolverKind::prepare`].
pub struct PreparedSolver<'a> {
    a: &'a CsrMatrix,
    stage: Stage,
    /// A solve has reported the set-up time already.
    solved: std::sync::atomic::AtomicBool,
}

enum Stage {
    Direct {
        lu: LuFactors,
        label: String,
    },
    Krylov(KrylovStage),
    /// hypre sets itself up per solve.
    Hypre {
        method: HypreMethod,
        params: KrylovParams,
    },
}

struct KrylovStage {
    method: KrylovMethod,
    params: KrylovParams,
    m: Box<dyn super::Preconditioner>,
    setup_seconds: f64,
    label: String,
    /// `auto`: the LU to fall back on where GMRES fails, factorised at the first failure.
    fallback: Option<std::sync::OnceLock<LuFactors>>,
}

impl PreparedSolver<'_> {
    /// The solver's name as its reports give it.
    pub fn label(&self) -> &str {
        match &self.stage {
            Stage::Direct { label, .. } => label,
            Stage::Krylov(k) => &k.label,
            Stage::Hypre { .. } => "hypre",
        }
    }

    /// Solves $Ax = b$ and reports; the set-up time is reported by the first solve only.
    ///
    /// # Errors
    /// As [`LinearSolver::solve`].
    pub fn solve(&self, b: &[f64]) -> Result<(Vec<f64>, SolveInfo)> {
        let a = self.a;
        if b.len() != a.nrows() {
            return Err(Error::Solver {
                solver: self.label().into(),
                message: format!(
                    "matrix is {}x{} and right-hand side has {} entries",
                    a.nrows(),
                    a.ncols(),
                    b.len()
                ),
            });
        }
        let first = !self.solved.swap(true, std::sync::atomic::Ordering::Relaxed);
        match &self.stage {
            Stage::Direct { lu, label } => {
                let (x, mut info) = lu.solve(a, b, first)?;
                info.solver.clone_from(label);
                Ok((x, info))
            }
            Stage::Hypre { method, params } => hypre::solve(*method, a, b, params),
            Stage::Krylov(k) => {
                let setup = if first { k.setup_seconds } else { 0.0 };
                match krylov::solve(k.method, a, b, &k.params, k.m.as_ref(), setup) {
                    Ok((x, mut info)) => {
                        info.solver.clone_from(&k.label);
                        Ok((x, info))
                    }
                    Err(e) => {
                        let Some(fallback) = &k.fallback else {
                            return Err(e);
                        };
                        let (lu, fresh) = match fallback.get() {
                            Some(lu) => (lu, false),
                            None => {
                                let lu = LuFactors::new(a)?;
                                (fallback.get_or_init(|| lu), true)
                            }
                        };
                        let (x, mut info) = lu.solve(a, b, fresh)?;
                        info.solver = auto_fallback_label(&e);
                        Ok((x, info))
                    }
                }
            }
        }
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
    fn solve(&self, a: &CsrMatrix, b: &[f64]) -> Result<(Vec<f64>, SolveInfo)> {
        self.solve_with(a, b, None)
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
