//! The irregularity study the deck leaves open: how particle distortion affects each scheme.
//!
//! The deck's problem (SPEC §5.3: unit square, all-Dirichlet, $p = \sin(\pi x)\cosh(y) + xy^2$,
//! tensors D and N) on lattices jittered by $\varepsilon\,\Delta x$ and on the smooth map of
//! amplitude $\delta$, for every scheme, both tensors and several $\kappa$; each combination is a
//! convergence study over `levels`, reported as $\alpha_p$, $\alpha_u$ and the finest errors.
//! The combinations are independent and run in parallel.

use super::deck;
use super::study::{run_levels, StudyRow};
use super::Setup;
use crate::cloud::Distribution;
use crate::error::Result;
use crate::operators::GradientKind;
use crate::problem::Problem;
use crate::scheme::SchemeKind;
use rayon::prelude::*;
use serde::Serialize;

/// A scheme with the gradient it uses for the velocity and inside its deviatoric part.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct Variant {
    /// The scheme.
    pub scheme: SchemeKind,
    /// The gradient.
    pub gradient: GradientKind,
}

impl std::fmt::Display for Variant {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.gradient {
            GradientKind::Corrected => write!(f, "{}", self.scheme),
            GradientKind::Quadratic => write!(f, "{}+quadratic", self.scheme),
        }
    }
}

/// What the study sweeps.
#[derive(Clone, Debug, Serialize)]
pub struct DistortionParams {
    /// The schemes (default: every scheme with the corrected gradient, and `lv-tensor` with
    /// the quadratic one).
    pub variants: Vec<Variant>,
    /// `D` and/or `N` (the deck's tensors).
    pub tensors: Vec<String>,
    /// The distributions (default: jitter $\varepsilon$ = 0, 0.05, 0.1, 0.2, 0.3, 0.4 and the
    /// smooth map $\delta$ = 0.05, 0.1).
    pub distributions: Vec<Distribution>,
    /// $\kappa$ values (default 1.3 and 1.6).
    pub kappas: Vec<f64>,
    /// Refinement levels of every study (default 20, 40, 80).
    pub levels: Vec<usize>,
}

impl DistortionParams {
    /// The default sweep with jitter seed `seed`.
    pub fn with_seed(seed: u64) -> Self {
        let mut variants: Vec<Variant> = SchemeKind::ALL
            .iter()
            .map(|&scheme| Variant {
                scheme,
                gradient: GradientKind::Corrected,
            })
            .collect();
        variants.push(Variant {
            scheme: SchemeKind::LvTensor,
            gradient: GradientKind::Quadratic,
        });
        let mut distributions = vec![Distribution::Uniform];
        distributions.extend(
            [0.05, 0.1, 0.2, 0.3, 0.4]
                .iter()
                .map(|&amplitude| Distribution::Jitter { amplitude, seed }),
        );
        distributions.extend(
            [0.05, 0.1]
                .iter()
                .map(|&amplitude| Distribution::Smooth { amplitude }),
        );
        Self {
            variants,
            tensors: vec!["D".into(), "N".into()],
            distributions,
            kappas: vec![1.3, 1.6],
            levels: vec![20, 40, 80],
        }
    }

    /// Number of convergence studies (combinations).
    pub fn len(&self) -> usize {
        self.variants.len() * self.tensors.len() * self.distributions.len() * self.kappas.len()
    }

    /// True if there is nothing to run.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// One combination's result.
#[derive(Clone, Debug, Serialize)]
pub struct DistortionRow {
    /// Scheme (and gradient) label.
    pub scheme: String,
    /// `D` or `N`.
    pub tensor: String,
    /// The distribution label.
    pub distribution: String,
    /// `jitter`, `smooth` or `uniform`.
    pub family: &'static str,
    /// $\varepsilon$ or $\delta$ (0 for uniform).
    pub amplitude: f64,
    /// $\kappa$.
    pub kappa: f64,
    /// Fitted order of $p$.
    pub alpha_p: Option<f64>,
    /// Fitted order of $u$.
    pub alpha_u: Option<f64>,
    /// $e_p$ at the finest level.
    pub err_p_finest: f64,
    /// $e_u$ at the finest level.
    pub err_u_finest: f64,
    /// Errors per level.
    pub err_p: Vec<f64>,
    /// Errors per level.
    pub err_u: Vec<f64>,
}

fn family(d: &Distribution) -> (&'static str, f64) {
    match *d {
        Distribution::Uniform => ("jitter", 0.0),
        Distribution::Jitter { amplitude, .. } => ("jitter", amplitude),
        Distribution::Smooth { amplitude } => ("smooth", amplitude),
    }
}

/// Runs every combination; `progress` is called once per finished study (from any thread).
///
/// # Errors
/// The first failure of any study.
pub fn run(
    params: &DistortionParams,
    progress: impl Fn(&DistortionRow) + Sync,
) -> Result<Vec<DistortionRow>> {
    let mut combos = Vec::new();
    for &kappa in &params.kappas {
        for t in &params.tensors {
            for v in &params.variants {
                for d in &params.distributions {
                    combos.push((kappa, t.clone(), *v, *d));
                }
            }
        }
    }
    combos
        .into_par_iter()
        .map(|(kappa, tensor, v, d)| {
            let problem = Problem::<2>::manufactured(deck::EXACT, &deck::tensor(&tensor))?;
            let setup = Setup {
                distribution: d,
                kappa,
                scheme: v.scheme,
                gradient: v.gradient,
                ..Setup::new(problem)
            };
            let levels = run_levels(&setup, &params.levels, |_| {})?;
            let row = StudyRow::new(tensor.clone(), d.to_string(), levels);
            let last = row.levels.last().expect("at least one level");
            let (fam, amplitude) = family(&d);
            let out = DistortionRow {
                scheme: v.to_string(),
                tensor,
                distribution: d.to_string(),
                family: fam,
                amplitude,
                kappa,
                alpha_p: row.alpha_p,
                alpha_u: row.alpha_u,
                err_p_finest: last.err_p,
                err_u_finest: last.err_u,
                err_p: row.levels.iter().map(|l| l.err_p).collect(),
                err_u: row.levels.iter().map(|l| l.err_u).collect(),
            };
            progress(&out);
            Ok(out)
        })
        // in order, so the error returned is the first combination's, not whichever failed
        // first on the threads
        .collect::<Vec<_>>()
        .into_iter()
        .collect()
}
