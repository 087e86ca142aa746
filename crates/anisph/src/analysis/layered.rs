//! The two-layer test: a medium whose tensor jumps across the line $x = a$, with a piecewise
//! exact solution that has continuous $p$ and continuous normal flux.
//!
//! $M = \mathrm{diag}(1, r)$ for $x < a$ and $c \cdot \mathrm{diag}(1, r)$ for $x > a$
//! (contrast $c$, anisotropy $r$, default $\tfrac14$), and
//! $p = \cosh(y)\,(x - a)\,\big(H(a - x) + H(x - a)/c\big) + y^2$, so that $M_{xx}\,\partial_x p =
//! \cosh y$ on both sides (the source $-\nabla\cdot(M\nabla p) = -c_\pm r\,\partial_y^2 p$
//! jumps too). The interface sits at $a = 0.525$ (anisph's choice), half-way between two lattice columns
//! for the default levels $n = 20, 60, 100$ ($a n = k + \tfrac12$), so every level sees the
//! interface at the same place relative to the particles (other positions make the error
//! constant change from level to level; a particle exactly on the interface gets the mean
//! tensor, $H(0) = \tfrac12$). Every scheme is run; besides the orders, the report gives the
//! largest error within $2h$ of the interface and elsewhere (the interface "overshoot").
//! `seibold` is reported as not applicable: it discretises the non-conservative form, undefined
//! where $M$ jumps.

use super::study::StudyRow;
use super::{run_level, Setup};
use crate::cloud::Distribution;
use crate::error::Result;
use crate::problem::Problem;
use rayon::prelude::*;
use serde::Serialize;

/// The two-layer problem's parameters.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct TwoLayer {
    /// Interface position $a$.
    pub interface: f64,
    /// Contrast $c$ between the layers.
    pub contrast: f64,
    /// $M_{yy}/M_{xx}$ in both layers (default $\tfrac14$; 1 for isotropic layers).
    pub ratio: f64,
}

impl Default for TwoLayer {
    fn default() -> Self {
        Self {
            interface: 0.525,
            contrast: 10.0,
            ratio: 0.25,
        }
    }
}

impl TwoLayer {
    /// The exact solution as a formula.
    pub fn exact(&self) -> String {
        let (a, c) = (self.interface, self.contrast);
        format!("cosh(y)*(x - {a})*(step({a} - x) + step(x - {a})/{c}) + y^2")
    }

    /// The manufactured problem.
    ///
    /// # Errors
    /// Only if the built-in formulas failed to parse (a bug).
    pub fn problem(&self) -> Result<Problem<2>> {
        let (a, c) = (self.interface, self.contrast);
        let m = format!("(1 + ({c} - 1)*step(x - {a}))");
        Problem::manufactured(
            &self.exact(),
            &[[m.as_str(), "0"], ["0", &format!("{m}*{}", self.ratio)]],
        )
    }
}

/// One scheme's result on the two-layer test.
#[derive(Clone, Debug, Serialize)]
pub struct LayeredRow {
    /// Scheme (and gradient) label.
    pub scheme: String,
    /// Distribution label.
    pub distribution: String,
    /// Fitted order of $p$.
    pub alpha_p: Option<f64>,
    /// Fitted order of $u$.
    pub alpha_u: Option<f64>,
    /// $e_p$ per level.
    pub err_p: Vec<f64>,
    /// $e_u$ per level.
    pub err_u: Vec<f64>,
    /// At the finest level: $\max |p_h - p|$ over interior particles within $2h$ of the
    /// interface, relative to $\max |p|$.
    pub interface_error: f64,
    /// The same away from the interface.
    pub elsewhere_error: f64,
    /// Why the scheme was not run, if it was not.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub not_applicable: Option<String>,
}

/// Runs the two-layer test for every `variant` and distribution over `levels`.
///
/// # Errors
/// The first failure.
pub fn run(
    test: &TwoLayer,
    variants: &[super::distortion::Variant],
    distributions: &[Distribution],
    levels: &[usize],
    choices: &super::study::Discretising,
) -> Result<Vec<LayeredRow>> {
    let problem = test.problem()?;
    let combos: Vec<_> = variants
        .iter()
        .flat_map(|v| distributions.iter().map(move |d| (*v, *d)))
        .collect();
    combos
        .into_par_iter()
        .map(|(v, d)| {
            let setup = choices.apply(Setup {
                distribution: d,
                scheme: v.scheme,
                gradient: v.gradient,
                ..Setup::new(problem.clone())
            });
            let mut results = Vec::new();
            let mut band = (0.0, 0.0);
            for (k, &n) in levels.iter().enumerate() {
                let (r, sol) = match run_level(&setup, n) {
                    Ok(x) => x,
                    Err(e @ crate::Error::InvalidParameter { .. })
                        if k == 0 && matches!(&e, crate::Error::InvalidParameter { name, .. } if name == "scheme") =>
                    {
                        return Ok(LayeredRow {
                            scheme: v.to_string(),
                            distribution: d.to_string(),
                            alpha_p: None,
                            alpha_u: None,
                            err_p: Vec::new(),
                            err_u: Vec::new(),
                            interface_error: f64::NAN,
                            elsewhere_error: f64::NAN,
                            not_applicable: Some(e.to_string()),
                        })
                    }
                    Err(e) => return Err(e),
                };
                if k + 1 == levels.len() {
                    band = interface_errors(test, &setup, &sol);
                }
                results.push(r);
            }
            let row = StudyRow::new(String::new(), d.to_string(), results);
            Ok(LayeredRow {
                scheme: v.to_string(),
                distribution: d.to_string(),
                alpha_p: row.alpha_p,
                alpha_u: row.alpha_u,
                err_p: row.levels.iter().map(|l| l.err_p).collect(),
                err_u: row.levels.iter().map(|l| l.err_u).collect(),
                interface_error: band.0,
                elsewhere_error: band.1,
                not_applicable: None,
            })
        })
        // in order, so the error returned is the first combination's, not whichever failed
        // first on the threads
        .collect::<Vec<_>>()
        .into_iter()
        .collect()
}

fn interface_errors(test: &TwoLayer, setup: &Setup<2>, sol: &super::Solution<2>) -> (f64, f64) {
    let exact = setup
        .problem
        .exact
        .as_ref()
        .expect("manufactured problem")
        .pressure
        .clone();
    let cloud = &sol.cloud;
    let h = cloud.smoothing_length;
    let (mut near, mut far, mut scale) = (0.0_f64, 0.0_f64, 0.0_f64);
    for i in cloud.interior() {
        let x = &cloud.positions[i];
        let pe = exact.eval(x);
        let e = (sol.pressure[i] - pe).abs();
        scale = scale.max(pe.abs());
        if (x[0] - test.interface).abs() <= 2.0 * h {
            near = near.max(e);
        } else {
            far = far.max(e);
        }
    }
    (near / scale, far / scale)
}
