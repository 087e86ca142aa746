//! The monotonicity studies of `anisph study monotone`: the rotated-anisotropy test and the
//! anisotropy sweep (ratio × angle × scheme).

use super::monotone::{analyse, MonotoneParams, MonotoneReport};
use super::study::{run_levels, StudyRow};
use super::{deck, with_discretisation, Setup};
use crate::cloud::Distribution;
use crate::error::Result;
use crate::geometry::SymTensor;
use crate::linalg::SolverKind;
use crate::problem::{expr::Expr, Problem, ScalarField, TensorField};
use crate::scheme::SchemeKind;
use crate::solve::{Limiter, SolveOptions};
use serde::Serialize;

/// $R(\theta)\,\mathrm{diag}(1, 1/\text{ratio})\,R(\theta)^T$.
pub fn rotated(ratio: f64, angle_degrees: f64) -> [[f64; 2]; 2] {
    let (s, c) = angle_degrees.to_radians().sin_cos();
    let l2 = 1.0 / ratio;
    [
        [c * c + l2 * s * s, (1.0 - l2) * c * s],
        [(1.0 - l2) * c * s, s * s + l2 * c * c],
    ]
}

fn tensor_formulas(m: [[f64; 2]; 2]) -> [[String; 2]; 2] {
    std::array::from_fn(|r| std::array::from_fn(|c| format!("{:.17e}", m[r][c])))
}

/// The rotated-anisotropy test: unit square, $M = R(30°)\,\mathrm{diag}(1, 10^{-3})R^T$, zero
/// Dirichlet data, $g = 1$ on the central square $|x - \tfrac12|, |y - \tfrac12| < 0.1$.
pub fn rotated_problem(ratio: f64, angle_degrees: f64) -> Result<Problem<2>> {
    let m = rotated(ratio, angle_degrees);
    Ok(Problem::new(
        TensorField::Constant(SymTensor::new(m, 0, &[0.5, 0.5])?),
        ScalarField::Formula(Expr::parse(
            "step(0.1 - abs(x - 0.5))*step(0.1 - abs(y - 0.5))",
        )?),
        ScalarField::Constant(0.0),
    ))
}

/// One row of the rotated test.
#[derive(Clone, Debug, Serialize)]
pub struct RotatedRow {
    /// Scheme.
    pub scheme: String,
    /// Distribution.
    pub distribution: String,
    /// Cells per side.
    pub n: usize,
    /// $\min_I p_I$ (negative: undershoot below the boundary value 0).
    pub min_p: f64,
    /// $\max_I p_I$.
    pub max_p: f64,
    /// $\max(-\min p, 0)/\max p$.
    pub undershoot_relative: f64,
    /// Interior particles with $p < 0$.
    pub negative_particles: usize,
    /// The monotonicity report of the same matrix (its DMP test gives the overshoot).
    pub report: MonotoneReport,
}

fn setup(
    problem: Problem<2>,
    scheme: SchemeKind,
    distribution: Distribution,
    kappa: f64,
) -> Setup<2> {
    Setup {
        scheme,
        distribution,
        kappa,
        ..Setup::new(problem)
    }
}

/// Runs the rotated test at `n` cells per side.
///
/// # Errors
/// Numerical failures.
pub fn rotated_test(
    scheme: SchemeKind,
    distribution: Distribution,
    n: usize,
    ratio: f64,
    limiter: Limiter,
) -> Result<RotatedRow> {
    let s = setup(rotated_problem(ratio, 30.0)?, scheme, distribution, 1.3);
    with_discretisation(&s, n, |d| {
        let options = SolveOptions {
            limiter,
            ..SolveOptions::default()
        };
        let x = crate::solve::solve(d, SolverKind::Direct, options)?.solution;
        let min_p = x.iter().cloned().fold(f64::INFINITY, f64::min);
        let max_p = x.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let params = MonotoneParams {
            limiter,
            ..MonotoneParams::default()
        };
        let report = analyse(d, &params)?;
        Ok(RotatedRow {
            scheme: scheme.to_string(),
            distribution: distribution.to_string(),
            n,
            min_p,
            max_p,
            undershoot_relative: (-min_p).max(0.0) / max_p.abs().max(f64::MIN_POSITIVE),
            negative_particles: x.iter().filter(|&&p| p < 0.0).count(),
            report,
        })
    })
}

/// One point of the anisotropy sweep.
#[derive(Clone, Debug, Serialize)]
pub struct SweepRow {
    /// Scheme.
    pub scheme: String,
    /// Anisotropy ratio $\lambda_{\max}/\lambda_{\min}$.
    pub ratio: f64,
    /// Rotation angle in degrees.
    pub angle: f64,
    /// Cells per side of the monotonicity check.
    pub n_check: usize,
    /// The monotonicity report (the problem of docs/method.md §10 with that tensor).
    pub report: MonotoneReport,
    /// Convergence on the problem of docs/method.md §10 with that tensor.
    pub convergence: StudyRow,
}

/// What a sweep point runs on besides its tensor: the particles, the limiter and the gradient.
#[derive(Clone, Copy, Debug)]
pub struct SweepChoices {
    /// The particles.
    pub distribution: Distribution,
    /// The monotone fall-back of the checks and of the convergence levels.
    pub limiter: Limiter,
    /// The gradient of the velocity and of the deviatoric part.
    pub gradient: crate::operators::GradientKind,
}

/// Runs one sweep point: monotonicity at `n_check`, convergence over `levels`.
///
/// # Errors
/// Numerical failures.
pub fn sweep_point(
    scheme: SchemeKind,
    ratio: f64,
    angle: f64,
    n_check: usize,
    levels: &[usize],
    choices: SweepChoices,
) -> Result<SweepRow> {
    let SweepChoices {
        distribution,
        limiter,
        gradient,
    } = choices;
    let m = tensor_formulas(rotated(ratio, angle));
    let refs: [[&str; 2]; 2] = std::array::from_fn(|r| std::array::from_fn(|c| m[r][c].as_str()));
    let s = setup(
        Problem::manufactured(deck::EXACT, &refs)?,
        scheme,
        distribution,
        1.3,
    );
    let mut s = s;
    s.solve_options.limiter = limiter;
    s.gradient = gradient;
    let params = MonotoneParams {
        limiter,
        ..MonotoneParams::default()
    };
    let report = with_discretisation(&s, n_check, |d| analyse(d, &params))?;
    let convergence = StudyRow::new(
        format!("ratio {ratio} at {angle} deg"),
        distribution.to_string(),
        run_levels(&s, levels, |_| {})?,
    );
    Ok(SweepRow {
        scheme: scheme.to_string(),
        ratio,
        angle,
        n_check,
        report,
        convergence,
    })
}
