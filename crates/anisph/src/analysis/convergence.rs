//! One level of the pipeline (cloud → neighbours → operators → assembly → solve → errors)
//! and the least-squares rate fit $\log e = \log C + \alpha \log h$.

use crate::analysis::norms::{relative_l2, relative_max};
use crate::assembly::{assemble, assemble_factored, grounded, LinearSystem};
use crate::cloud::{lattice, Distribution, ParticleCloud};
use crate::error::Result;
use crate::geometry::{Aabb, Vector};
use crate::kernel::{Kernel, KernelKind};
use crate::linalg::{
    krylov, relative_residual, AmgMatrix, KrylovMethod, LinearSolver, PrecondKind, RankOneUpdate,
    SolveInfo, SolverKind, AUTO_DIRECT_LIMIT,
};
use crate::neighbours::cell_grid;
use crate::operators::{GradientKind, SphOperators};
use crate::problem::{Problem, SampledProblem};
use crate::scheme::mfd::SeiboldParams;
use crate::scheme::{SchemeContext, SchemeKind, SphericalPart};
use std::time::Instant;

/// Everything that defines a run except the resolution.
#[derive(Clone, Debug)]
pub struct Setup<const D: usize> {
    /// The domain box.
    pub domain: Aabb<D>,
    /// Particle distribution.
    pub distribution: Distribution,
    /// $\kappa = h/\Delta x$.
    pub kappa: f64,
    /// Kernel.
    pub kernel: KernelKind,
    /// Scheme.
    pub scheme: SchemeKind,
    /// Linear solver.
    pub solver: SolverKind,
    /// Parameters of the `seibold` scheme (ignored by the others).
    pub seibold: SeiboldParams,
    /// The gradient used for the velocity and inside the deviatoric part.
    pub gradient: GradientKind,
    /// A given cloud (read from a file) instead of the lattice of `domain` and
    /// `distribution`; its smoothing length is $\kappa\,\Delta x$ and `n` is ignored.
    pub cloud: Option<std::sync::Arc<ParticleCloud<D>>>,
    /// When `cloud` was renumbered (see [`crate::cloud::order`]): its particle `k` is row
    /// `input_order[k]` of the file; outputs are written back in the file's order.
    pub input_order: Option<std::sync::Arc<Vec<u32>>>,
    /// The problem.
    pub problem: Problem<D>,
}

impl<const D: usize> Setup<D> {
    /// `problem` on the unit box with the defaults: uniform lattice, $\kappa = 1.3$, cubic
    /// spline, `lukyanov-vuik`, solver `auto`. Change fields with struct update syntax:
    /// `Setup { scheme: SchemeKind::Seibold, ..Setup::new(problem) }`.
    pub fn new(problem: Problem<D>) -> Self {
        Self {
            domain: Aabb::unit(),
            distribution: Distribution::Uniform,
            kappa: 1.3,
            kernel: KernelKind::default(),
            scheme: SchemeKind::default(),
            solver: SolverKind::default(),
            seibold: SeiboldParams::default(),
            gradient: GradientKind::default(),
            cloud: None,
            input_order: None,
            problem,
        }
    }
}

/// A discretised problem at one level: what assembly and the analyses read.
#[derive(Debug)]
pub struct Discretisation<'a, const D: usize> {
    /// The cloud.
    pub cloud: &'a ParticleCloud<D>,
    /// The problem sampled at the particles.
    pub problem: &'a SampledProblem<D>,
    /// Operators, moments and (for `seibold`) stencils.
    pub ctx: &'a SchemeContext<'a, D>,
    /// The scheme.
    pub scheme: SchemeKind,
    /// See [`Problem::compatibility_tolerance`].
    pub compatibility_tolerance: f64,
}

/// Builds the cloud with `n` cells per side and everything the scheme needs, then calls `f`.
///
/// # Errors
/// Any input or numerical error on the way, or `f`'s.
pub fn with_discretisation<const D: usize, T>(
    setup: &Setup<D>,
    n: usize,
    f: impl FnOnce(&Discretisation<'_, D>) -> Result<T>,
) -> Result<T> {
    let out = discretise(setup, n, f);
    // errors name particles as the user numbered them
    match &setup.input_order {
        Some(order) => out.map_err(|e| e.renumber_particle(order)),
        None => out,
    }
}

fn discretise<const D: usize, T>(
    setup: &Setup<D>,
    n: usize,
    f: impl FnOnce(&Discretisation<'_, D>) -> Result<T>,
) -> Result<T> {
    let cloud = match &setup.cloud {
        Some(c) => {
            let mut c = (**c).clone();
            c.smoothing_length = setup.kappa * c.spacing;
            c
        }
        None => lattice(&setup.domain, n, setup.kappa, setup.distribution)?,
    };
    let mut cloud = cloud;
    setup.problem.boundary.apply(&mut cloud);
    if setup.scheme == SchemeKind::Seibold && setup.problem.mobility.is_discontinuous() {
        return Err(crate::Error::InvalidParameter {
            name: "scheme".into(),
            message: "seibold discretises the non-conservative form M:grad grad p + (div M).grad p, which is undefined where M jumps (the tensor uses step/sign or regions); use lukyanov-vuik or lv-tensor".into(),
        });
    }
    let sampled = setup.problem.sample(&cloud)?;
    let nl = cell_grid(
        &cloud.positions,
        setup.kernel.support() * cloud.smoothing_length,
    );
    let mut ops = SphOperators::new(&cloud, &nl, &setup.kernel)?;
    if setup.gradient == GradientKind::Quadratic {
        ops = ops.with_quadratic_gradient();
    }
    let mut ctx = SchemeContext::new(&ops, &sampled.mobility)?;
    ctx.gradient = setup.gradient;
    if setup.problem.mobility.is_discontinuous() {
        let field = &setup.problem.mobility;
        ctx = ctx.with_line_harmonic_mobility(|r| field.spherical_at(r).unwrap_or(f64::NAN));
    }
    // Seibold needs the divergence of M; prepare ignores it for the other schemes
    let divergence = if setup.scheme == SchemeKind::Seibold {
        mobility_divergence(&setup.problem, &cloud, &sampled, &ops)
    } else {
        Vec::new()
    };
    ctx.prepare(setup.scheme, &sampled.mobility, &divergence, setup.seibold)?;
    f(&Discretisation {
        cloud: &cloud,
        problem: &sampled,
        ctx: &ctx,
        scheme: setup.scheme,
        compatibility_tolerance: setup.problem.compatibility_tolerance,
    })
}

/// Errors and sizes of one level.
#[derive(Clone, Debug, serde::Serialize)]
pub struct LevelResult {
    /// Cells per (longest) side.
    pub n: usize,
    /// Smoothing length $h = \kappa\Delta x$.
    pub h: f64,
    /// Particle spacing $\Delta x$.
    pub dx: f64,
    /// Number of particles.
    pub particles: usize,
    /// Number of unknowns.
    pub unknowns: usize,
    /// Non-zeros of $A$; where the deviatoric part was applied factored (`factored`), of its
    /// assembled spherical part $A_S$.
    pub nnz: usize,
    /// The full scheme's deviatoric part was kept factored ([`crate::assembly::FactoredSystem`],
    /// `[solver] deviatoric = "factored"`), not multiplied out into $A$.
    pub factored: bool,
    /// Mean neighbours per particle.
    pub neighbours: f64,
    /// Relative discrete $L^2$ error of $p$ over interior particles (NaN without exact solution).
    pub err_p: f64,
    /// Relative discrete $L^2$ error of $u$.
    pub err_u: f64,
    /// Relative max error of $p$.
    pub err_p_max: f64,
    /// Relative max error of $u$.
    pub err_u_max: f64,
    /// The linear solve.
    pub solve: SolveInfo,
    /// For a pure-Neumann problem: the compatibility of its data.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub neumann: Option<NeumannReport>,
    /// Wall time of the whole level, seconds.
    pub seconds: f64,
}

/// The compatibility of a pure-Neumann solve.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct NeumannReport {
    /// The quadrature check of the data.
    #[serde(flatten)]
    pub compatibility: crate::assembly::Compatibility,
    /// The multiplier $\lambda$: the constant added to the source at the interior rows that
    /// makes the discrete system consistent (compare with defect / volume).
    pub multiplier: f64,
}

/// The fields of one solve.
#[derive(Clone, Debug)]
pub struct Solution<const D: usize> {
    /// The cloud.
    pub cloud: ParticleCloud<D>,
    /// $p_h$ at every particle (Dirichlet values at Dirichlet particles).
    pub pressure: Vec<f64>,
    /// $u_h = -M\langle\nabla p_h\rangle^*$ at every particle.
    pub velocity: Vec<Vector<D>>,
    /// The assembled system; where the deviatoric part was applied factored
    /// ([`LevelResult::factored`]), its matrix is the spherical part $A_S$ only (the unknowns
    /// and the right-hand side are those of the whole system).
    pub system: LinearSystem,
}

/// $\nabla\cdot M$ at every particle: symbolic for formula tensors, otherwise the corrected
/// divergence of each column of the sampled tensors.
fn mobility_divergence<const D: usize>(
    problem: &Problem<D>,
    cloud: &ParticleCloud<D>,
    sampled: &SampledProblem<D>,
    ops: &SphOperators<'_, D>,
) -> Vec<Vector<D>> {
    problem
        .mobility
        .divergence(&cloud.positions)
        .unwrap_or_else(|| {
            let mut d = vec![[0.0; D]; cloud.len()];
            for j in 0..D {
                let col: Vec<Vector<D>> = sampled
                    .mobility
                    .iter()
                    .map(|m| std::array::from_fn(|i| m.matrix()[i][j]))
                    .collect();
                for (dk, v) in d.iter_mut().zip(ops.divergence(&col)) {
                    dk[j] = v;
                }
            }
            d
        })
}

/// Runs one level: builds the cloud with `n` cells per side, assembles, solves, and measures
/// the errors against the exact solution when there is one.
///
/// # Errors
/// Any input error (tensor not SPD at a particle, …) or numerical failure on the way.
pub fn run_level<const D: usize>(setup: &Setup<D>, n: usize) -> Result<(LevelResult, Solution<D>)> {
    let t0 = Instant::now();
    with_discretisation(setup, n, |d| solve_discretisation(d, setup.solver, n, t0))
}

/// A system, its solution and the solver's report.
type Solved = (LinearSystem, Vec<f64>, SolveInfo);

/// The assembled system and its solution (for a full scheme with `amg_matrix = "spherical"`:
/// GMRES on the full matrix preconditioned by the AMG of the spherical part, assembled too).
fn solve_assembled<const D: usize>(
    d: &Discretisation<'_, D>,
    solver: SolverKind,
) -> Result<Solved> {
    let (cloud, sampled) = (d.cloud, d.problem);
    let system = assemble(&d.scheme, d.ctx, cloud, sampled, d.compatibility_tolerance)?;
    if let Some((x, solve)) = solve_pure_neumann(d, solver, &system)? {
        return Ok((system, x, solve));
    }
    // strategy (b): AMG of the spherical part preconditions the full operator
    let t_s = Instant::now();
    let spherical = if d.scheme.has_deviatoric()
        && d.ctx.is_anisotropic()
        && system.neumann.is_none()
        && solver.wants_spherical_part(&system.matrix)
    {
        let part = SphericalPart(d.scheme);
        Some(assemble(&part, d.ctx, cloud, sampled, d.compatibility_tolerance)?.matrix)
    } else {
        None
    };
    let spherical_seconds = t_s.elapsed().as_secs_f64();
    let (x, mut solve) = solver.solve_with(&system.matrix, &system.rhs, spherical)?;
    // the spherical part's assembly is preconditioner set-up
    solve.setup_seconds += spherical_seconds;
    Ok((system, x, solve))
}

/// A pure-Neumann system solved by a Krylov method: on $A + e w^T$ (see
/// [`crate::assembly::NeumannParts`]), preconditioned from $A$ grounded at one unknown (or
/// from its spherical part, for a full scheme with `amg_matrix = "spherical"`). Taken by the
/// Krylov solvers and by `auto` above [`AUTO_DIRECT_LIMIT`] non-zeros; `None` for every other
/// case (the bordered system then goes to the LU, as does `auto` where GMRES fails).
fn solve_pure_neumann<const D: usize>(
    d: &Discretisation<'_, D>,
    solver: SolverKind,
    system: &LinearSystem,
) -> Result<Option<(Vec<f64>, SolveInfo)>> {
    let Some(parts) = system.neumann_parts() else {
        return Ok(None);
    };
    let (method, preconditioner, params) = match solver {
        SolverKind::Auto { params } if parts.matrix.nnz() > AUTO_DIRECT_LIMIT => {
            (KrylovMethod::Gmres, PrecondKind::Amg, params)
        }
        SolverKind::Krylov {
            method,
            preconditioner,
            params,
        } => (method, preconditioner, params),
        _ => return Ok(None),
    };
    let t0 = Instant::now();
    let spherical = preconditioner == PrecondKind::Amg
        && params.amg_matrix == AmgMatrix::Spherical
        && d.scheme.has_deviatoric()
        && d.ctx.is_anisotropic();
    let pc_matrix = if spherical {
        let part = SphericalPart(d.scheme);
        let s = assemble(&part, d.ctx, d.cloud, d.problem, d.compatibility_tolerance)?;
        grounded(&s.neumann_parts().expect("pure Neumann").matrix)
    } else {
        grounded(&parts.matrix)
    };
    let pc = preconditioner.build(&pc_matrix);
    let setup = t0.elapsed().as_secs_f64();
    let outcome = pc.and_then(|pc| {
        let op = RankOneUpdate {
            a: &parts.matrix,
            u: parts.column.clone(),
            v: parts.mean.clone(),
        };
        let solve = |r: &[f64]| krylov::solve(method, &op, r, &params, pc.as_ref(), setup);
        bordered_neumann_solve(&parts, system, solve, params.tolerance)
    });
    let auto = matches!(solver, SolverKind::Auto { .. });
    match outcome {
        Ok((x, mut info)) => {
            let of = if spherical {
                " (AMG of the spherical part)"
            } else {
                ""
            };
            info.solver = format!(
                "{}{}+{}{of}, pure Neumann: A + e w^T",
                if auto { "auto: " } else { "" },
                method.name(),
                preconditioner.name()
            );
            Ok(Some((x, info)))
        }
        Err(e) if auto => {
            let (x, mut info) = SolverKind::Direct.solve(&system.matrix, &system.rhs)?;
            info.solver = crate::linalg::auto_fallback_label(&e);
            Ok(Some((x, info)))
        }
        Err(e) => Err(e),
    }
}

/// The bordered solution from a solve of $(A + e w^T) q = b$ by `solve`, with the bordered
/// system's true residual in the report. The shift that gives $p$ zero mean adds the
/// rounding of $A\mathbf 1$ to it (measured 2.6·10⁻¹⁰ after a solve to 10⁻¹⁰ at 10⁵ unknowns,
/// the floor of $\epsilon\,\|A\|\,\|p\|/\|b\|$ for these right-hand sides), so the solve is
/// accepted up to 10 times the tolerance, as the Krylov solvers accept their own restarts; above
/// that it is [`crate::Error::NoConvergence`].
fn bordered_neumann_solve(
    parts: &crate::assembly::NeumannParts,
    system: &LinearSystem,
    solve: impl FnOnce(&[f64]) -> Result<(Vec<f64>, SolveInfo)>,
    tolerance: f64,
) -> Result<(Vec<f64>, SolveInfo)> {
    let n = parts.matrix.nrows();
    let (q, mut info) = solve(&system.rhs[..n])?;
    let x = parts.bordered_solution(&q);
    info.residual = relative_residual(&system.matrix, &x, &system.rhs);
    if info.residual.is_nan() || info.residual > 10.0 * tolerance {
        return Err(crate::Error::NoConvergence {
            iterations: info.iterations,
            residual: info.residual,
        });
    }
    Ok((x, info))
}

/// The full scheme with its deviatoric part factored ([`assemble_factored`]) and solved by
/// [`SolverKind::solve_operator`], where the solver has a factored method and the system is
/// not pure Neumann (nor, under `auto`, at most [`AUTO_DIRECT_LIMIT`] non-zeros in its
/// spherical part: the full matrix is then small, and `auto` takes the direct solver as
/// before). The returned system holds the spherical part $A_S$ as its matrix (the flag is
/// true). Under `auto`, a failed GMRES falls back on the LU of the assembled system, as it
/// does there, and returns that system (the flag is false).
fn solve_factored<const D: usize>(
    d: &Discretisation<'_, D>,
    solver: SolverKind,
) -> Result<Option<(Solved, bool)>> {
    if !(d.scheme.has_deviatoric() && d.ctx.is_anisotropic()) || solver.factored_method().is_none()
    {
        return Ok(None);
    }
    let auto = matches!(solver, SolverKind::Auto { .. });
    let f = assemble_factored(
        d.scheme,
        d.ctx,
        d.cloud,
        d.problem,
        d.compatibility_tolerance,
    )?;
    if f.system.neumann.is_some() || (auto && f.system.matrix.nnz() <= AUTO_DIRECT_LIMIT) {
        return Ok(None);
    }
    match solver.solve_operator(&f, f.system.matrix.clone(), &f.system.rhs) {
        Ok((x, info)) => Ok(Some(((f.system, x, info), true))),
        Err(e) if auto => {
            drop(f);
            let (system, x, mut info) = solve_assembled(d, SolverKind::Direct)?;
            info.solver = crate::linalg::auto_fallback_label(&e);
            Ok(Some(((system, x, info), false)))
        }
        Err(e) => Err(e),
    }
}

/// Assembles and solves a discretisation, computes the velocity and the errors; `t0` is when
/// the level started (for its wall time).
///
/// # Errors
/// Assembly or solver failures.
pub fn solve_discretisation<const D: usize>(
    d: &Discretisation<'_, D>,
    solver: SolverKind,
    n: usize,
    t0: Instant,
) -> Result<(LevelResult, Solution<D>)> {
    {
        let (cloud, sampled, ops) = (d.cloud, d.problem, d.ctx.ops);
        let ((system, x, solve), factored) = match solve_factored(d, solver)? {
            Some(solved) => solved,
            None => (solve_assembled(d, solver)?, false),
        };
        let pressure = system.scatter(&x, &sampled.dirichlet);
        let compatibility = system.neumann.map(|c| NeumannReport {
            multiplier: system.multiplier(&x).unwrap_or(0.0),
            compatibility: c,
        });
        // pure Neumann: p is fixed up to a constant, compare with the exact solution of zero mean
        let exact_pressure = sampled
            .exact_pressure
            .as_ref()
            .map(|pe| match system.neumann {
                Some(_) => {
                    let (mut s, mut v) = (0.0, 0.0);
                    for &i in &system.unknowns {
                        s += cloud.volumes[i] * pe[i];
                        v += cloud.volumes[i];
                    }
                    pe.iter().map(|p| p - s / v).collect()
                }
                None => pe.clone(),
            });
        let velocity: Vec<Vector<D>> = ops
            .gradient_of_kind(&pressure, d.ctx.gradient)
            .iter()
            .zip(&sampled.mobility)
            .map(|(g, m)| {
                let u = m.apply(g);
                std::array::from_fn(|k| -u[k])
            })
            .collect();
        let interior = &system.unknowns;
        let (err_p, err_p_max, err_u, err_u_max) = match (&exact_pressure, &sampled.exact_velocity)
        {
            (Some(pe), Some(ue)) => {
                let uh: Vec<f64> = velocity.iter().flatten().copied().collect();
                let ux: Vec<f64> = ue.iter().flatten().copied().collect();
                (
                    relative_l2(&pressure, pe, &cloud.volumes, interior, 1),
                    relative_max(&pressure, pe, interior, 1),
                    relative_l2(&uh, &ux, &cloud.volumes, interior, D),
                    relative_max(&uh, &ux, interior, D),
                )
            }
            _ => (f64::NAN, f64::NAN, f64::NAN, f64::NAN),
        };
        let result = LevelResult {
            n,
            h: cloud.smoothing_length,
            dx: cloud.spacing,
            particles: cloud.len(),
            unknowns: system.unknowns.len(),
            nnz: system.matrix.nnz(),
            factored,
            neighbours: ops.neighbours.mean_count(),
            err_p,
            err_u,
            err_p_max,
            err_u_max,
            solve,
            neumann: compatibility,
            seconds: t0.elapsed().as_secs_f64(),
        };
        Ok((
            result,
            Solution {
                cloud: cloud.clone(),
                pressure,
                velocity,
                system,
            },
        ))
    }
}

/// A fitted error model $e \approx C h^\alpha$.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct RateFit {
    /// $C$.
    pub constant: f64,
    /// $\alpha$.
    pub order: f64,
}

/// Least-squares fit of $\log e$ against $\log h$; `None` with fewer than two usable points
/// (positive, finite errors).
pub fn fit_rate(h: &[f64], e: &[f64]) -> Option<RateFit> {
    let pts: Vec<(f64, f64)> = h
        .iter()
        .zip(e)
        .filter(|(h, e)| **h > 0.0 && **e > 0.0 && e.is_finite())
        .map(|(h, e)| (h.ln(), e.ln()))
        .collect();
    if pts.len() < 2 {
        return None;
    }
    let n = pts.len() as f64;
    let mx = pts.iter().map(|p| p.0).sum::<f64>() / n;
    let my = pts.iter().map(|p| p.1).sum::<f64>() / n;
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx) * (p.0 - mx)).sum();
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    if sxx == 0.0 {
        return None;
    }
    let order = sxy / sxx;
    Some(RateFit {
        constant: (my - order * mx).exp(),
        order,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fit_recovers_a_power_law() {
        let h = [0.1, 0.05, 0.025, 0.0125];
        let e: Vec<f64> = h.iter().map(|h: &f64| 0.35 * h.powf(1.9)).collect();
        let f = fit_rate(&h, &e).unwrap();
        assert!((f.order - 1.9).abs() < 1e-12 && (f.constant - 0.35).abs() < 1e-12);
        assert!(fit_rate(&h[..1], &e[..1]).is_none());
    }
}
