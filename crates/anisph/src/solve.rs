//! The solve stage: how a discretised system is solved, decided in one place
//! (docs/method.md §13).
//!
//! [`solve`] asks the solver one question ([`SolverKind::method_for`]: the LU, a Krylov method
//! with a preconditioner, or hypre, for a system of this size) and follows one plan, assembling
//! each matrix it needs at most once:
//!
//! * **assembled**: the whole system assembled; the LU, hypre, or a Krylov method preconditioned
//!   from the assembled matrix, or, for a scheme with a deviatoric part and
//!   `amg_matrix = "spherical"` (the default), from its spherical part;
//! * **factored**: a Krylov method with the AMG of the spherical part on the full scheme kept as
//!   a product ([`FactoredSystem`](crate::assembly::FactoredSystem), `deviatoric = "factored"`, the default): only the spherical
//!   part is assembled (docs/method.md §7.2);
//! * **pure Neumann by a Krylov method**: on $A + e w^T$, preconditioned from $A$ (or its
//!   spherical part) grounded at one unknown (docs/method.md §8.3).
//!
//! `auto`'s fallback, the LU of the assembled system where its GMRES failed, is [`Prepared`]'s
//! for every plan. The words "spherical" and "deviatoric" belong here and to the schemes;
//! `linalg` knows operators, preconditioners and matrices.

mod limiter;

pub use limiter::{Limiter, LimiterParams, LimiterReport, UnrestrictedSystem};

use crate::assembly::{
    assemble, assemble_factored, base_rhs, grounded, is_pure_neumann, system_rows, two_point_nnz,
    Discretisation, LinearSystem, NeumannParts,
};
use crate::error::{Error, Result};
use crate::linalg::{
    auto_fallback_label, relative_residual, CsrMatrix, LinearOperator, LuFactors, Method,
    PrecondKind, PreparedSolver, RankOneUpdate, SolveInfo, SolverKind,
};
use crate::scheme::SphericalPart;
use std::time::Instant;

/// The matrix anisph's AMG is built from, for schemes with a deviatoric part.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub enum AmgMatrix {
    /// The spherical (two-point, M-matrix-like) part; Krylov still runs on the full operator.
    /// Measured faster at 10⁵–10⁶ particles (`anisph bench`): more iterations, a much cheaper
    /// hierarchy.
    #[default]
    Spherical,
    /// The full matrix.
    Full,
}

impl AmgMatrix {
    /// The name used in case files (`[solver] amg_matrix`).
    pub fn name(self) -> &'static str {
        match self {
            AmgMatrix::Spherical => "spherical",
            AmgMatrix::Full => "full",
        }
    }
}

impl std::fmt::Display for AmgMatrix {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for AmgMatrix {
    type Err = Error;
    /// By name; [`Error::InvalidParameter`] naming the case key for an unknown one.
    fn from_str(name: &str) -> Result<Self> {
        match name {
            "spherical" => Ok(AmgMatrix::Spherical),
            "full" => Ok(AmgMatrix::Full),
            _ => Err(Error::parameter(
                "solver.amg_matrix",
                format!("unknown value `{name}` (expected spherical or full)"),
            )),
        }
    }
}

/// How a Krylov solver with the AMG of the spherical part applies a full scheme's deviatoric
/// part $\mathrm{Div}\cdot M_D\cdot\mathrm{Grad}$.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub enum DeviatoricForm {
    /// As the product it is ([`FactoredSystem`](crate::assembly::FactoredSystem)): the spherical part is assembled, the
    /// deviatoric part applied from the gradient weights. Measured faster from assembly to
    /// solution at 10⁶ particles (`anisph bench`: a quarter of the assembly time, each product
    /// about 1.65× an SpMV of the multiplied-out matrix).
    #[default]
    Factored,
    /// Multiplied out into the matrix (docs/method.md §7.1), as every other solver needs it.
    Assembled,
}

impl DeviatoricForm {
    /// The name used in case files (`[solver] deviatoric`).
    pub fn name(self) -> &'static str {
        match self {
            DeviatoricForm::Factored => "factored",
            DeviatoricForm::Assembled => "assembled",
        }
    }
}

impl std::fmt::Display for DeviatoricForm {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for DeviatoricForm {
    type Err = Error;
    /// By name; [`Error::InvalidParameter`] naming the case key for an unknown one.
    fn from_str(name: &str) -> Result<Self> {
        match name {
            "factored" => Ok(DeviatoricForm::Factored),
            "assembled" => Ok(DeviatoricForm::Assembled),
            _ => Err(Error::parameter(
                "solver.deviatoric",
                format!("unknown value `{name}` (expected factored or assembled)"),
            )),
        }
    }
}

/// What the solve stage may choose for a full scheme (`[solver] amg_matrix`, `deviatoric`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct SolveOptions {
    /// What the AMG is built from.
    pub amg_matrix: AmgMatrix,
    /// How the deviatoric part is applied where the AMG is built from the spherical part.
    pub deviatoric: DeviatoricForm,
    /// The monotone fall-back (`[scheme] limiter`): with [`Limiter::Afc`] the system is solved
    /// as the flux-corrected nonlinear one (its own plan: the whole system assembled).
    pub limiter: Limiter,
}

impl SolveOptions {
    /// An input error unless `solver` can use these options: they choose what anisph's AMG is
    /// built from, so with any other solver (the LU, hypre, ILU(0), ...) they would have no
    /// effect. `given` names the options that were set explicitly (case keys or flags).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming the option.
    pub fn check(self, solver: SolverKind, given: &[&str]) -> Result<()> {
        let uses_amg = matches!(
            solver,
            SolverKind::Auto { .. }
                | SolverKind::Krylov {
                    preconditioner: PrecondKind::Amg,
                    ..
                }
        );
        match given.first() {
            Some(key) if !uses_amg => Err(Error::parameter(
                *key,
                format!(
                    "has no effect with the solver `{}`: it chooses what anisph's AMG is built from (solvers auto or METHOD+amg)",
                    solver.label()
                ),
            )),
            _ => Ok(()),
        }
    }
}

/// A solved system.
#[derive(Debug)]
pub struct Solved {
    /// The system; where the deviatoric part was applied factored, its matrix is the spherical
    /// part $A_S$ only (the unknowns and the right-hand side are those of the whole system).
    pub system: LinearSystem,
    /// The solution at the unknowns (and, pure Neumann, the multiplier last).
    pub solution: Vec<f64>,
    /// The solver's report.
    pub info: SolveInfo,
    /// The deviatoric part was applied factored.
    pub factored: bool,
    /// The limiter's report, where the system was solved flux-corrected; `system.matrix` is
    /// then the last Picard step's M-matrix $B(p)$, with $B(p)\,p = b$.
    pub limiter: Option<LimiterReport>,
}

/// Solves the discretised system with `solver` and `options` (see the module).
///
/// # Errors
/// Assembly errors ([`Error::IncompatibleNeumann`], ...), or the solver's.
pub fn solve<const D: usize>(
    d: &Discretisation<'_, D>,
    solver: SolverKind,
    options: SolveOptions,
) -> Result<Solved> {
    let deviatoric = d.scheme.has_deviatoric_part(d.ctx);
    // anisph's AMG built from the spherical part, where the method preconditions with AMG
    let spherical_amg = |m: Method| {
        deviatoric
            && options.amg_matrix == AmgMatrix::Spherical
            && matches!(
                m,
                Method::Krylov {
                    preconditioner: PrecondKind::Amg,
                    ..
                }
            )
    };
    let pure_neumann = is_pure_neumann(d.cloud, d.problem);
    if options.limiter == Limiter::Afc {
        return solve_limited(d, solver, pure_neumann);
    }
    if deviatoric && !pure_neumann && options.deviatoric == DeviatoricForm::Factored {
        // `auto` decides on the spherical part's size, counted before anything is assembled
        let nnz = if solver.is_auto() {
            two_point_nnz(d)
        } else {
            0
        };
        if spherical_amg(solver.method_for_nnz(nnz)) {
            return solve_factored(d, solver);
        }
    }
    let system = assemble(
        &d.scheme,
        d.ctx,
        d.cloud,
        d.problem,
        d.compatibility_tolerance,
    )?;
    let assemble_spherical = || {
        let t = Instant::now();
        let s = assemble(
            &SphericalPart(d.scheme),
            d.ctx,
            d.cloud,
            d.problem,
            d.compatibility_tolerance,
        )?;
        Ok::<_, Error>((s, t.elapsed().as_secs_f64()))
    };
    if let Some(parts) = system.neumann_parts() {
        let method = solver.method_for_nnz(parts.matrix.nnz());
        let spherical = match spherical_amg(method) {
            true => assemble_spherical()?.0.neumann_parts(),
            false => None,
        };
        let (solution, info) = match method {
            Method::Krylov { .. } => {
                solve_pure_neumann(solver, method, &system, &parts, spherical)?
            }
            _ => Prepared::new(solver, &system.matrix, None)?.solve(&system.rhs)?,
        };
        return Ok(Solved {
            system,
            solution,
            info,
            factored: false,
            limiter: None,
        });
    }
    let (spherical, seconds) = match spherical_amg(solver.method_for(&system.matrix)) {
        true => {
            let (s, t) = assemble_spherical()?;
            (Some(s.matrix), t)
        }
        false => (None, 0.0),
    };
    let (solution, mut info) =
        Prepared::new(solver, &system.matrix, spherical)?.solve(&system.rhs)?;
    // the spherical part's assembly is the preconditioner's set-up
    info.setup_seconds += seconds;
    Ok(Solved {
        system,
        solution,
        info,
        factored: false,
        limiter: None,
    })
}

/// The limited plan: the scheme's rows assembled over all particles, solved flux-corrected
/// ([`UnrestrictedSystem::solve`]).
///
/// # Errors
/// [`Error::InvalidParameter`] for a pure-Neumann problem (its bordered system has no maximum
/// principle to keep); the limiter's and the linear solver's errors.
fn solve_limited<const D: usize>(
    d: &Discretisation<'_, D>,
    solver: SolverKind,
    pure_neumann: bool,
) -> Result<Solved> {
    if pure_neumann {
        return Err(Error::parameter(
            "scheme.limiter",
            "needs a Dirichlet or Robin part of the boundary: a pure-Neumann solution is fixed only up to a constant, and its bordered system has no maximum principle to keep",
        ));
    }
    let (cloud, problem) = (d.cloud, d.problem);
    if cloud.unknowns().len() == cloud.len() && problem.boundary.rows.is_empty() {
        return Err(Error::NoDirichlet);
    }
    let rows = system_rows(
        &d.scheme,
        d.ctx,
        cloud,
        &problem.mobility,
        &problem.boundary.rows,
    );
    let base = base_rhs(cloud, problem);
    let unrestricted = UnrestrictedSystem {
        rows: &rows,
        cloud,
        base: &base,
        dirichlet: &problem.dirichlet,
    };
    let (system, solution, info, report) = unrestricted.solve(solver, &LimiterParams::default())?;
    Ok(Solved {
        system,
        solution,
        info,
        factored: false,
        limiter: Some(report),
    })
}

/// The factored plan: Krylov on [`FactoredSystem`](crate::assembly::FactoredSystem) with the AMG of `spherical`; under `auto`, a
/// failed GMRES falls back on the LU of the assembled system, which is then the one returned.
fn solve_factored<const D: usize>(d: &Discretisation<'_, D>, solver: SolverKind) -> Result<Solved> {
    let f = assemble_factored(
        d.scheme,
        d.ctx,
        d.cloud,
        d.problem,
        d.compatibility_tolerance,
    )?;
    let pc = f.system.matrix.clone();
    let outcome = Prepared::on_operator(
        solver,
        &f,
        pc,
        " (AMG of the spherical part, deviatoric part factored)",
    )
    .and_then(|p| p.solve(&f.system.rhs));
    match outcome {
        Ok((x, info)) => Ok(Solved {
            system: f.system,
            solution: x,
            info,
            factored: true,
            limiter: None,
        }),
        Err(e) if solver.is_auto() => {
            drop(f);
            let system = assemble(
                &d.scheme,
                d.ctx,
                d.cloud,
                d.problem,
                d.compatibility_tolerance,
            )?;
            let (x, info) = lu_fallback(&system.matrix, &system.rhs, &e, None)?;
            Ok(Solved {
                system,
                solution: x,
                info,
                factored: false,
                limiter: None,
            })
        }
        Err(e) => Err(e),
    }
}

/// A pure-Neumann system (`parts` of `system`) by the Krylov `method` on $A + e w^T$
/// (docs/method.md §8.3), preconditioned from $A$, or from `spherical` (its spherical part),
/// grounded at one unknown.
fn solve_pure_neumann(
    solver: SolverKind,
    method: Method,
    system: &LinearSystem,
    parts: &NeumannParts,
    spherical: Option<NeumannParts>,
) -> Result<(Vec<f64>, SolveInfo)> {
    let Method::Krylov {
        method,
        preconditioner,
        params,
    } = method
    else {
        unreachable!("the caller matched a Krylov method");
    };
    let t0 = Instant::now();
    let pc_source = match &spherical {
        Some(s) => &s.matrix,
        None => &parts.matrix,
    };
    let of = if spherical.is_some() {
        " (AMG of the spherical part)"
    } else {
        ""
    };
    let pc = preconditioner.build_from(grounded(pc_source));
    let setup = t0.elapsed().as_secs_f64();
    let outcome = pc.and_then(|pc| {
        let op = RankOneUpdate {
            a: &parts.matrix,
            u: parts.column.clone(),
            v: parts.mean.clone(),
        };
        let n = parts.matrix.nrows();
        let (q, mut info) = crate::linalg::krylov_solve(
            method,
            &op,
            &system.rhs[..n],
            &params,
            pc.as_ref(),
            setup,
        )?;
        let x = parts.bordered_solution(&q);
        // the shift to zero mean adds the rounding of A·1 to the residual (docs/method.md §8.3)
        info.residual = relative_residual(&system.matrix, &x, &system.rhs);
        if info.residual.is_nan() || info.residual > 10.0 * params.tolerance {
            return Err(Error::NoConvergence {
                iterations: info.iterations,
                residual: info.residual,
            });
        }
        info.solver = format!(
            "{}{}+{}{of}, pure Neumann: A + e w^T",
            if solver.is_auto() { "auto: " } else { "" },
            method.name(),
            preconditioner.name()
        );
        Ok((x, info))
    });
    match outcome {
        Err(e) if solver.is_auto() => lu_fallback(&system.matrix, &system.rhs, &e, None),
        other => other,
    }
}

/// `auto`'s fallback where its GMRES failed with `e`: the LU of `a` (factorised here, or given
/// as `lu`), labelled so in the report.
fn lu_fallback(
    a: &CsrMatrix,
    b: &[f64],
    e: &Error,
    lu: Option<&LuFactors>,
) -> Result<(Vec<f64>, SolveInfo)> {
    let lu_solve = match lu {
        Some(lu) => lu.solve(a, b, false),
        None => LuFactors::new(a).and_then(|lu| lu.solve(a, b, true)),
    };
    let (x, mut info) = lu_solve.map_err(|lu_error| both_failed(e, &lu_error))?;
    info.solver = auto_fallback_label(e);
    Ok((x, info))
}

/// `auto`'s error where GMRES failed with `gmres` and the LU fallback with `lu`: both causes,
/// and where GMRES stalled close to the tolerance, the looser tolerance that would accept it.
fn both_failed(gmres: &Error, lu: &Error) -> Error {
    let hint = match gmres {
        Error::NoConvergence { residual, .. } if *residual < 1e-6 => format!(
            "; GMRES stalled at a relative residual of {residual:.1e}, the accuracy double \
             precision attains on this system: `[solver] tolerance = {:.0e}` accepts it",
            10f64.powf(residual.log10().ceil())
        ),
        _ => String::new(),
    };
    Error::Solver {
        solver: "auto".into(),
        message: format!(
            "gmres+amg failed ({gmres}), and so did its fallback, the LU of the assembled \
             system ({lu}){hint}"
        ),
    }
}

/// A solver set up once for many right-hand sides: the LU factors or the preconditioner are
/// built here; under `auto`, a failed GMRES falls back on the LU of the matrix, factorised at
/// the first failure and kept.
pub struct Prepared<'a> {
    solver: SolverKind,
    stage: PreparedSolver<'a>,
    /// The assembled matrix for `auto`'s fallback (`None` on an operator without one).
    matrix: Option<&'a CsrMatrix>,
    lu: std::sync::OnceLock<LuFactors>,
}

impl<'a> Prepared<'a> {
    /// `solver` set up for the assembled matrix `a`; where it is anisph's AMG and `spherical` is
    /// given (the spherical part of a full scheme, same unknowns), the AMG is built from it.
    ///
    /// # Errors
    /// A failed factorisation or preconditioner set-up (`auto` falls back on the LU then).
    pub fn new(solver: SolverKind, a: &'a CsrMatrix, spherical: Option<CsrMatrix>) -> Result<Self> {
        let method = solver.method_for(a);
        let amg_of_spherical = matches!(
            method,
            Method::Krylov {
                preconditioner: PrecondKind::Amg,
                ..
            }
        ) && spherical.is_some();
        let suffix = if amg_of_spherical {
            " (AMG of the spherical part)"
        } else {
            ""
        };
        let pc = spherical.filter(|_| amg_of_spherical);
        let stage = match method.prepare(a, Some(a), pc) {
            Ok(s) => s,
            Err(e) if solver.is_auto() && !matches!(method, Method::Direct) => Method::Direct
                .prepare(a, Some(a), None)
                .map(|s| s.labelled(auto_fallback_label(&e)))?,
            Err(e) => return Err(e),
        };
        Ok(Self::labelled(solver, stage, Some(a), suffix))
    }

    /// `solver`'s Krylov method on the operator `a`, preconditioned from `pc_matrix`, `suffix`
    /// ending its label.
    ///
    /// # Errors
    /// [`Error::Solver`] if the solver has no Krylov method for it; a failed set-up.
    pub fn on_operator(
        solver: SolverKind,
        a: &'a dyn LinearOperator,
        pc_matrix: CsrMatrix,
        suffix: &str,
    ) -> Result<Self> {
        let method = solver.method_for_nnz(usize::MAX);
        let stage = method.prepare(a, None, Some(pc_matrix))?;
        Ok(Self::labelled(solver, stage, None, suffix))
    }

    fn labelled(
        solver: SolverKind,
        stage: PreparedSolver<'a>,
        matrix: Option<&'a CsrMatrix>,
        suffix: &str,
    ) -> Self {
        let auto = if solver.is_auto() && !stage.label().starts_with("auto") {
            "auto: "
        } else {
            ""
        };
        let label = format!("{auto}{}{suffix}", stage.label());
        Self {
            solver,
            stage: stage.labelled(label),
            matrix,
            lu: std::sync::OnceLock::new(),
        }
    }

    /// The solver's name as its reports give it.
    pub fn label(&self) -> &str {
        self.stage.label()
    }

    /// Solves and reports; the set-up time is reported by the first solve only.
    ///
    /// # Errors
    /// As [`PreparedSolver::solve`]; under `auto` a Krylov failure is an error only where there
    /// is no assembled matrix to fall back on.
    pub fn solve(&self, b: &[f64]) -> Result<(Vec<f64>, SolveInfo)> {
        match self.stage.solve(b) {
            Err(e) if self.solver.is_auto() && self.stage.is_iterative() => {
                let Some(a) = self.matrix else {
                    return Err(e);
                };
                let lu = match self.lu.get() {
                    Some(lu) => lu,
                    None => {
                        let lu =
                            LuFactors::new(a).map_err(|lu_error| both_failed(&e, &lu_error))?;
                        self.lu.get_or_init(|| lu)
                    }
                };
                lu_fallback(a, b, &e, Some(lu))
            }
            other => other,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn options_are_refused_where_the_solver_would_ignore_them() {
        let o = SolveOptions::default();
        for name in ["auto", "gmres+amg", "bicgstab+amg"] {
            assert!(
                o.check(name.parse().unwrap(), &["solver.amg_matrix"])
                    .is_ok(),
                "{name}"
            );
        }
        for name in ["direct", "gmres+ilu0", "cg+jacobi", "hypre-gmres"] {
            let e = o
                .check(name.parse().unwrap(), &["solver.deviatoric"])
                .unwrap_err()
                .to_string();
            assert!(
                e.contains("solver.deviatoric") && e.contains("no effect"),
                "{name}: {e}"
            );
        }
        // nothing given explicitly: nothing to refuse
        assert!(o.check(SolverKind::Direct, &[]).is_ok());
    }

    /// Where GMRES stalled near the tolerance and the LU fallback ran out of memory (the quarter
    /// five-spot with two rate wells at 10^5 particles), the error names both and the tolerance
    /// that accepts the stalled residual.
    #[test]
    fn a_failed_fallback_names_both_failures_and_the_tolerance_that_would_do() {
        let gmres = Error::NoConvergence {
            iterations: 87,
            residual: 4.443e-9,
        };
        let lu = Error::Solver {
            solver: "direct".into(),
            message: "factorisation failed: OutOfMemory".into(),
        };
        let m = both_failed(&gmres, &lu).to_string();
        for needle in ["4.443e-9", "87", "OutOfMemory", "tolerance = 1e-8"] {
            assert!(m.contains(needle), "{needle}: {m}");
        }
        let far = Error::NoConvergence {
            iterations: 10_000,
            residual: 0.3,
        };
        assert!(!both_failed(&far, &lu).to_string().contains("tolerance ="));
    }
}
