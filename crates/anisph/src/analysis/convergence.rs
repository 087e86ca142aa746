//! One level of the pipeline (cloud → neighbours → operators → assembly → solve → errors)
//! and the least-squares rate fit $\log e = \log C + \alpha \log h$.

use crate::analysis::flow::{boundary_flow, Balance, PartFlux, WellReport};
use crate::analysis::norms::{relative_l2, relative_max};
use crate::assembly::LinearSystem;
use crate::cloud::{lattice, Distribution, ParticleCloud};
use crate::error::Result;
use crate::geometry::{Aabb, SymTensor, Vector};
use crate::kernel::{Kernel, KernelKind};
use crate::linalg::{SolveInfo, SolverKind};
use crate::operators::{GradientKind, SphOperators};
use crate::problem::{Problem, SampledProblem};
use crate::scheme::mfd::SeiboldParams;
use crate::scheme::{PairScreen, SchemeContext, SchemeKind};
use crate::solve::{SolveOptions, Solved};
use rayon::prelude::*;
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
    /// What the solve stage may choose for a full scheme (`[solver] amg_matrix`, `deviatoric`).
    pub solve_options: SolveOptions,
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
    /// A domain that is not a box: clouds come from [`crate::cloud::shaped_lattice`] (`domain`
    /// is its bounding box).
    pub geometry: Option<std::sync::Arc<crate::domain::Geometry<D>>>,
    /// A spacing that varies over the domain: clouds come from [`crate::cloud::graded_fill`]
    /// on a box, [`crate::cloud::graded_shaped_fill`] in a `geometry` (`distribution` is then
    /// uniform, the fill being irregular itself).
    pub grading: Option<std::sync::Arc<crate::cloud::Grading>>,
    /// `cloud`'s kinds are the user's (a point file with a `kind` column): the boundary
    /// conditions check them ([`crate::problem::BoundaryConditions::check_kinds`]) instead of
    /// assigning them to the particles on the faces of the box.
    pub kinds_given: bool,
    /// The problem.
    pub problem: Problem<D>,
    /// Accept interior particles whose kernel support is cut (a free surface the user means);
    /// by default they are an error ([`crate::operators::check_support`]).
    pub allow_incomplete_support: bool,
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
            solve_options: SolveOptions::default(),
            seibold: SeiboldParams::default(),
            gradient: GradientKind::default(),
            cloud: None,
            input_order: None,
            geometry: None,
            grading: None,
            kinds_given: false,
            problem,
            allow_incomplete_support: false,
        }
    }
}

pub use crate::assembly::{BuildTimes, Discretisation};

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

/// The particles of `setup` at level `n` (the given cloud, a shaped domain's or the box's
/// lattice), with their kinds from the boundary conditions (or checked against them where the
/// cloud brings its own): the cloud every discretisation of `setup` is built on.
///
/// # Errors
/// Generation errors; kinds that do not fit the boundary conditions. Particles are numbered
/// as inside (see [`with_discretisation`] for the renumbering of errors).
pub fn particles<const D: usize>(setup: &Setup<D>, n: usize) -> Result<ParticleCloud<D>> {
    let mut cloud = match &setup.cloud {
        Some(c) => {
            let mut c = (**c).clone();
            c.smoothing_length = setup.kappa * c.spacing;
            c
        }
        None => match (&setup.geometry, &setup.grading) {
            (Some(shape), Some(g)) => crate::cloud::graded_shaped_fill(shape, n, setup.kappa, g)?,
            (Some(g), None) => crate::cloud::shaped_lattice(g, n, setup.kappa, setup.distribution)?,
            (None, Some(g)) => crate::cloud::graded_fill(&setup.domain, n, setup.kappa, g)?,
            (None, None) => lattice(&setup.domain, n, setup.kappa, setup.distribution)?,
        },
    };
    match setup.kinds_given && setup.cloud.is_some() {
        true => setup.problem.boundary.check_kinds(&cloud)?,
        false => setup.problem.boundary.apply(&mut cloud),
    }
    Ok(cloud)
}

fn discretise<const D: usize, T>(
    setup: &Setup<D>,
    n: usize,
    f: impl FnOnce(&Discretisation<'_, D>) -> Result<T>,
) -> Result<T> {
    let mut lap = Lap::start();
    let cloud = particles(setup, n)?;
    build_discretisation(setup, &cloud, SupportCheck::Whole, lap.seconds(), f)
}

/// Which particles the kernel-support check looks at.
#[derive(Clone, Copy, Debug)]
pub enum SupportCheck<'a> {
    /// Every interior particle, and the cloud's connectedness ([`crate::operators::check_support`]).
    Whole,
    /// The interior particles among these only ([`crate::operators::check_support_of`]): a
    /// distributed solve's owned particles, whose ghosts are cut at the halo's edge.
    Among(&'a [usize]),
}

/// [`with_discretisation`] on a cloud built elsewhere (its kinds already set): one rank's
/// owned and ghost particles in a distributed solve ([`crate::analysis::distributed`]).
///
/// # Errors
/// As [`with_discretisation`]; particles are numbered as in `cloud`.
pub fn with_cloud_discretisation<const D: usize, T>(
    setup: &Setup<D>,
    cloud: &ParticleCloud<D>,
    support: SupportCheck<'_>,
    f: impl FnOnce(&Discretisation<'_, D>) -> Result<T>,
) -> Result<T> {
    build_discretisation(setup, cloud, support, 0.0, f)
}

/// [`with_cloud_discretisation`], with the seconds the cloud took for [`BuildTimes`].
fn build_discretisation<const D: usize, T>(
    setup: &Setup<D>,
    cloud: &ParticleCloud<D>,
    support: SupportCheck<'_>,
    cloud_seconds: f64,
    f: impl FnOnce(&Discretisation<'_, D>) -> Result<T>,
) -> Result<T> {
    let mut lap = Lap::start();
    if setup.scheme == SchemeKind::Seibold && setup.problem.mobility.is_discontinuous() {
        return Err(crate::Error::InvalidParameter {
            name: "scheme".into(),
            message: "seibold discretises the non-conservative form M:grad grad p + (div M).grad p, which is undefined where M jumps (the tensor uses step/sign or regions); use lukyanov-vuik or lv-tensor".into(),
        });
    }
    let sampled = setup.problem.sample(cloud)?;
    let sampling = lap.seconds();
    let nl = cloud.neighbours(setup.kernel.support());
    let neighbours = lap.seconds();
    match support {
        SupportCheck::Whole => crate::operators::check_support(
            cloud,
            &nl,
            &setup.kernel,
            setup.allow_incomplete_support,
        )?,
        SupportCheck::Among(_) if setup.allow_incomplete_support => {}
        SupportCheck::Among(owned) => {
            crate::operators::check_support_of(cloud, &nl, &setup.kernel, owned)?
        }
    }
    crate::error::check_interrupt()?;
    let mut ops = SphOperators::new(cloud, &nl, &setup.kernel)?;
    if setup.gradient == GradientKind::Quadratic {
        ops = ops.with_quadratic_gradient();
    }
    let mut ctx = SchemeContext::new(&ops, &sampled.mobility)?;
    ctx.gradient = setup.gradient;
    let screen = if setup.problem.mobility.is_discontinuous() {
        Some(PairScreen::Jumps)
    } else {
        let examinable = setup.problem.mobility.is_formula();
        (examinable && ctx.has_steep_pairs()).then_some(PairScreen::Steep)
    };
    if let Some(screen) = screen {
        let field = &setup.problem.mobility;
        ctx =
            ctx.with_line_harmonic_mobility(|r| field.spherical_at(r).unwrap_or(f64::NAN), screen)?;
    }
    // Seibold needs the divergence of M; prepare ignores it for the other schemes
    let divergence = if setup.scheme == SchemeKind::Seibold {
        mobility_divergence(&setup.problem, cloud, &sampled, &ops)
    } else {
        Vec::new()
    };
    ctx.prepare(setup.scheme, &sampled.mobility, &divergence, setup.seibold)?;
    crate::error::check_interrupt()?;
    let times = BuildTimes {
        cloud: cloud_seconds,
        sampling,
        neighbours,
        operators: lap.seconds(),
    };
    f(&Discretisation {
        cloud,
        problem: &sampled,
        ctx: &ctx,
        scheme: setup.scheme,
        compatibility_tolerance: setup.problem.compatibility_tolerance,
        times,
    })
}

/// Seconds since the last call (or the start).
struct Lap(std::time::Instant);

impl Lap {
    fn start() -> Self {
        Lap(std::time::Instant::now())
    }

    fn seconds(&mut self) -> f64 {
        let now = std::time::Instant::now();
        let s = now.duration_since(self.0).as_secs_f64();
        self.0 = now;
        s
    }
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
    /// The flux limiter's report (`[scheme] limiter = "afc"`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub limiter: Option<crate::solve::LimiterReport>,
    /// For a pure-Neumann problem: the compatibility of its data.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub neumann: Option<NeumannReport>,
    /// The wells: rate and pressure.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub wells: Vec<WellReport>,
    /// The outflow through each boundary part ([`crate::analysis::flow`]).
    pub boundary_flow: Vec<PartFlux>,
    /// Sources against the outflow through the boundary.
    pub balance: Balance,
    /// The medium as the particles sampled it (none for a constant tensor).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub medium: Option<MediumStats>,
    /// For a medium that jumps: the particles next to a jump and whether their gradients are
    /// one-sided ([`crate::scheme::InterfaceReport`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub interfaces: Option<crate::scheme::InterfaceReport>,
    /// Wall time of the whole level, seconds.
    pub seconds: f64,
}

/// Log-scale statistics of the tensor at the particles: of $\log_{10}$ of its spherical part
/// $\operatorname{tr}M/D$, and its anisotropy (largest over smallest eigenvalue).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct MediumStats {
    /// Mean of $\log_{10}(\operatorname{tr}M/D)$ over the particles.
    pub log10_mean: f64,
    /// Its standard deviation.
    pub log10_std: f64,
    /// Its smallest value.
    pub log10_min: f64,
    /// Its largest value.
    pub log10_max: f64,
    /// The largest $\lambda_{max}/\lambda_{min}$ at a particle.
    pub anisotropy_max: f64,
}

impl MediumStats {
    /// The statistics of `tensors`; `None` if all are the same.
    pub fn of<const D: usize>(tensors: &[SymTensor<D>]) -> Option<Self> {
        let first = tensors.first()?;
        if tensors.iter().all(|t| t.matrix() == first.matrix()) {
            return None;
        }
        let logs: Vec<f64> = tensors.iter().map(|t| t.spherical().log10()).collect();
        let n = logs.len() as f64;
        let mean = logs.iter().sum::<f64>() / n;
        let var = logs.iter().map(|l| (l - mean) * (l - mean)).sum::<f64>() / n;
        let anisotropy = |t: &SymTensor<D>| {
            let e = t.eigenvalues();
            e[D - 1] / e[0]
        };
        Some(Self {
            log10_mean: mean,
            log10_std: var.sqrt(),
            log10_min: logs.iter().copied().fold(f64::INFINITY, f64::min),
            log10_max: logs.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            anisotropy_max: tensors.par_iter().map(anisotropy).reduce(|| 1.0, f64::max),
        })
    }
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
    with_discretisation(setup, n, |d| {
        solve_discretisation(d, setup.solver, setup.solve_options, n, t0)
    })
}

/// The velocity $u_h = -M\langle\nabla p_h\rangle$ at every particle of `d` from the pressure
/// at every particle (the gradient of the scheme's context: `gradient`, one-sided at jumps).
pub fn velocity_of<const D: usize>(d: &Discretisation<'_, D>, pressure: &[f64]) -> Vec<Vector<D>> {
    d.ctx
        .gradient_of(pressure)
        .iter()
        .zip(&d.problem.mobility)
        .map(|(g, m)| {
            let u = m.apply(g);
            std::array::from_fn(|k| -u[k])
        })
        .collect()
}

/// Assembles and solves a discretisation, computes the velocity and the errors; `t0` is when
/// the level started (for its wall time).
///
/// # Errors
/// Assembly or solver failures.
pub fn solve_discretisation<const D: usize>(
    d: &Discretisation<'_, D>,
    solver: SolverKind,
    options: SolveOptions,
    n: usize,
    t0: Instant,
) -> Result<(LevelResult, Solution<D>)> {
    {
        let (cloud, sampled, ops) = (d.cloud, d.problem, d.ctx.ops);
        let Solved {
            system,
            solution: x,
            info: solve,
            factored,
            limiter,
        } = crate::solve::solve(d, solver, options)?;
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
        let velocity = velocity_of(d, &pressure);
        let (boundary_flow, balance) = boundary_flow(sampled, &cloud.volumes, &velocity);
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
            limiter,
            neumann: compatibility,
            medium: MediumStats::of(&sampled.mobility),
            interfaces: d.ctx.interface_gradient.as_ref().map(|g| g.report),
            wells: (sampled.wells.iter())
                .map(|w| WellReport::of(w, &pressure, &cloud.volumes))
                .collect(),
            boundary_flow,
            balance,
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
