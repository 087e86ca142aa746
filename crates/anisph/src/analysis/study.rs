//! Convergence studies: a set-up run over levels, fitted, and reported as JSON.

use super::{fit_rate, run_level, LevelResult, RateFit, Setup};
use crate::error::Result;
use serde::Serialize;

/// One row of a study table: one set-up over all levels.
#[derive(Clone, Debug, Serialize)]
pub struct StudyRow {
    /// Tensor label (`D`, `N`, or the case's tensor).
    pub tensor: String,
    /// Distribution label.
    pub distribution: String,
    /// $C_p$ of $e_p \approx C_p h^{\alpha_p}$ (null if not fitted).
    #[serde(rename = "C_p")]
    pub c_p: Option<f64>,
    /// $\alpha_p$.
    pub alpha_p: Option<f64>,
    /// $C_u$.
    #[serde(rename = "C_u")]
    pub c_u: Option<f64>,
    /// $\alpha_u$.
    pub alpha_u: Option<f64>,
    /// The deck's values for this row, when it is one of the deck's.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub deck: Option<super::deck::DeckRow>,
    /// Per-level results.
    pub levels: Vec<LevelResult>,
}

impl StudyRow {
    /// Fits the rows' levels.
    pub fn new(tensor: String, distribution: String, levels: Vec<LevelResult>) -> Self {
        let h: Vec<f64> = levels.iter().map(|l| l.h).collect();
        let ep: Vec<f64> = levels.iter().map(|l| l.err_p).collect();
        let eu: Vec<f64> = levels.iter().map(|l| l.err_u).collect();
        let (p, u): (Option<RateFit>, Option<RateFit>) = (fit_rate(&h, &ep), fit_rate(&h, &eu));
        Self {
            tensor,
            distribution,
            c_p: p.map(|f| f.constant),
            alpha_p: p.map(|f| f.order),
            c_u: u.map(|f| f.constant),
            alpha_u: u.map(|f| f.order),
            deck: None,
            levels,
        }
    }
}

/// The discretisation choices a sweep applies to every set-up it runs (where it does not sweep
/// them itself).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Discretising {
    /// $\kappa = h/\Delta x$ (default 1.3).
    pub kappa: f64,
    /// The kernel (default the cubic spline).
    pub kernel: crate::kernel::KernelKind,
    /// The linear solver (default `auto`).
    pub solver: crate::linalg::SolverKind,
}

impl Default for Discretising {
    fn default() -> Self {
        Self {
            kappa: 1.3,
            kernel: Default::default(),
            solver: Default::default(),
        }
    }
}

impl Discretising {
    /// `setup` with these choices.
    pub fn apply<const D: usize>(&self, setup: Setup<D>) -> Setup<D> {
        Setup {
            kappa: self.kappa,
            kernel: self.kernel,
            solver: self.solver,
            ..setup
        }
    }

    /// The choices for a JSON record.
    pub fn json(&self) -> serde_json::Value {
        serde_json::json!({
            "kappa": self.kappa, "kernel": self.kernel.to_string(), "solver": self.solver.label(),
        })
    }
}

/// A whole study, as written by `--json`.
#[derive(Clone, Debug, Serialize)]
pub struct StudyReport {
    /// Scheme name.
    pub scheme: String,
    /// Kernel name.
    pub kernel: String,
    /// $\kappa$.
    pub kappa: f64,
    /// What $h$ in the fits means.
    pub h_definition: &'static str,
    /// Parameters the run used that the table does not show.
    pub parameters: serde_json::Value,
    /// The rows.
    pub rows: Vec<StudyRow>,
}

/// Runs `setup` at every level in `levels`, calling `progress` after each.
///
/// # Errors
/// The first failure of any level.
pub fn run_levels<const D: usize>(
    setup: &Setup<D>,
    levels: &[usize],
    mut progress: impl FnMut(&LevelResult),
) -> Result<Vec<LevelResult>> {
    levels
        .iter()
        .map(|&n| {
            let (r, _) = run_level(setup, n)?;
            progress(&r);
            Ok(r)
        })
        .collect()
}
