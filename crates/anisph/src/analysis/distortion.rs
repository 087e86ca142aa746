//! The irregularity study the deck leaves open: how particle distortion affects each scheme.
//!
//! The deck's problem (docs/method.md §10: unit square, all-Dirichlet,
//! $p = \sin(\pi x)\cosh(y) + xy^2$) with the deck's tensors D and N and the heterogeneous
//! media $m(r)\,I$ and $m(r)\,N$, $m = 1 + \tfrac12\sin(2x + y)$ ([`TENSORS`]), on lattices
//! jittered by $\varepsilon\,\Delta x$ and on the smooth map of amplitude $\delta$, for every
//! scheme and several $\kappa$; each combination is a convergence study over `levels`, reported
//! as $\alpha_p$, $\alpha_u$ and the finest errors. Jittered clouds are drawn with each of
//! `seeds` and reported as the median with the spread (lowest and highest). The combinations
//! are independent and run in parallel.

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
    /// Names from [`TENSORS`].
    pub tensors: Vec<String>,
    /// The jitter seeds (every jittered cloud is drawn with each).
    pub seeds: Vec<u64>,
    /// The distributions (default: jitter $\varepsilon$ = 0, 0.05, 0.1, 0.2, 0.3, 0.4 and the
    /// smooth map $\delta$ = 0.05, 0.1).
    pub distributions: Vec<Distribution>,
    /// $\kappa$ values (default 1.3 and 1.6).
    pub kappas: Vec<f64>,
    /// Refinement levels of every study (default 20, 40, 80).
    pub levels: Vec<usize>,
    /// The kernel (default the cubic spline).
    pub kernel: crate::kernel::KernelKind,
    /// The linear solver (default `auto`).
    #[serde(serialize_with = "solver_label")]
    pub solver: crate::linalg::SolverKind,
}

fn solver_label<S: serde::Serializer>(
    s: &crate::linalg::SolverKind,
    out: S,
) -> std::result::Result<S::Ok, S::Error> {
    out.serialize_str(&s.label())
}

/// The tensors of the sweep: the deck's D and N, and $m(r)$ times the identity and N.
pub const TENSORS: [&str; 4] = ["D", "N", "mI", "mN"];

/// The heterogeneity $m(r)$ of the tensors `mI` and `mN`.
pub const HETEROGENEITY: &str = "1 + 0.5*sin(2*x + y)";

/// The entries of tensor `name` ([`TENSORS`]) as formulas.
///
/// # Errors
/// [`crate::Error::InvalidParameter`] naming `tensors` for another name.
pub fn tensor_formulas(name: &str) -> Result<[[String; 2]; 2]> {
    let (base, scaled) = match name {
        "D" | "N" => (name, false),
        "mI" => ("I", true),
        "mN" => ("N", true),
        _ => {
            return Err(crate::Error::parameter(
                "tensors",
                format!("unknown tensor `{name}` (expected {})", TENSORS.join(", ")),
            ))
        }
    };
    let entries = match base {
        "I" => [["1", "0"], ["0", "1"]],
        t => deck::tensor(t),
    };
    Ok(std::array::from_fn(|r| {
        std::array::from_fn(|c| match (scaled, entries[r][c]) {
            (false, e) => e.to_string(),
            (true, "0") => "0".to_string(),
            (true, e) => format!("({HETEROGENEITY})*({e})"),
        })
    }))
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
            tensors: TENSORS.iter().map(|t| t.to_string()).collect(),
            seeds: vec![seed],
            distributions,
            kappas: vec![1.3, 1.6],
            levels: vec![20, 40, 80],
            kernel: Default::default(),
            solver: Default::default(),
        }
    }

    /// Number of convergence studies (every jittered cloud once per seed).
    pub fn len(&self) -> usize {
        let clouds: usize = self.distributions.iter().map(|d| self.draws(d).len()).sum();
        self.variants.len() * self.tensors.len() * clouds * self.kappas.len()
    }

    /// The clouds of distribution `d`: one per seed for a jitter, else `d` itself.
    fn draws(&self, d: &Distribution) -> Vec<Distribution> {
        match *d {
            Distribution::Jitter { amplitude, .. } => self
                .seeds
                .iter()
                .map(|&seed| Distribution::Jitter { amplitude, seed })
                .collect(),
            other => vec![other],
        }
    }

    /// True if there is nothing to run.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// One cloud's convergence study within a [`DistortionRow`].
#[derive(Clone, Debug, Serialize)]
pub struct Draw {
    /// The jitter seed (`None` for the lattice and the smooth map).
    pub seed: Option<u64>,
    /// Fitted order of $p$.
    pub alpha_p: Option<f64>,
    /// Fitted order of $u$.
    pub alpha_u: Option<f64>,
    /// Errors per level.
    pub err_p: Vec<f64>,
    /// Errors per level.
    pub err_u: Vec<f64>,
}

/// One combination's result; over several seeds, the medians.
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
    /// Fitted order of $p$ (median over the seeds).
    pub alpha_p: Option<f64>,
    /// Fitted order of $u$ (median).
    pub alpha_u: Option<f64>,
    /// The lowest and highest $\alpha_p$ over the seeds.
    pub alpha_p_range: Option<(f64, f64)>,
    /// The lowest and highest $\alpha_u$ over the seeds.
    pub alpha_u_range: Option<(f64, f64)>,
    /// $e_p$ at the finest level (median).
    pub err_p_finest: f64,
    /// $e_u$ at the finest level (median).
    pub err_u_finest: f64,
    /// Errors per level (medians).
    pub err_p: Vec<f64>,
    /// Errors per level (medians).
    pub err_u: Vec<f64>,
    /// Each cloud's study.
    pub draws: Vec<Draw>,
}

/// The median of `v` (the mean of the middle two for an even count); NaN if empty.
fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => v[n / 2],
        n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

/// The median and the range of the fitted orders `of` each draw (`None` if none was fitted).
fn spread(draws: &[Draw], of: impl Fn(&Draw) -> Option<f64>) -> (Option<f64>, Option<(f64, f64)>) {
    let v: Vec<f64> = draws.iter().filter_map(of).collect();
    if v.is_empty() {
        return (None, None);
    }
    let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    (Some(median(v)), Some((lo, hi)))
}

impl DistortionRow {
    fn new(
        variant: &Variant,
        tensor: String,
        d: &Distribution,
        kappa: f64,
        draws: Vec<Draw>,
    ) -> Self {
        let (fam, amplitude) = family(d);
        let (alpha_p, alpha_p_range) = spread(&draws, |r| r.alpha_p);
        let (alpha_u, alpha_u_range) = spread(&draws, |r| r.alpha_u);
        let levels = draws.first().map_or(0, |r| r.err_p.len());
        let per_level = |of: &dyn Fn(&Draw) -> &Vec<f64>| -> Vec<f64> {
            (0..levels)
                .map(|k| median(draws.iter().map(|r| of(r)[k]).collect()))
                .collect()
        };
        let (err_p, err_u) = (per_level(&|r| &r.err_p), per_level(&|r| &r.err_u));
        Self {
            scheme: variant.to_string(),
            tensor,
            distribution: match d {
                Distribution::Jitter { amplitude, .. } => format!("jitter(eps={amplitude})"),
                other => other.to_string(),
            },
            family: fam,
            amplitude,
            kappa,
            alpha_p,
            alpha_u,
            alpha_p_range,
            alpha_u_range,
            err_p_finest: err_p.last().copied().unwrap_or(f64::NAN),
            err_u_finest: err_u.last().copied().unwrap_or(f64::NAN),
            err_p,
            err_u,
            draws,
        }
    }
}

fn family(d: &Distribution) -> (&'static str, f64) {
    match *d {
        Distribution::Uniform => ("jitter", 0.0),
        Distribution::Jitter { amplitude, .. } => ("jitter", amplitude),
        Distribution::Smooth { amplitude } => ("smooth", amplitude),
    }
}

/// Runs every combination; `progress` is called once per finished convergence study (a
/// scheme, tensor, cloud and kappa; from any thread).
///
/// # Errors
/// An unknown tensor name, or the first failure of any study.
pub fn run(
    params: &DistortionParams,
    progress: impl Fn(&Variant, &str, &Distribution, f64) + Sync,
) -> Result<Vec<DistortionRow>> {
    let mut combos = Vec::new();
    for &kappa in &params.kappas {
        for t in &params.tensors {
            let tensor = tensor_formulas(t)?;
            for v in &params.variants {
                for d in &params.distributions {
                    for draw in params.draws(d) {
                        combos.push((kappa, t.clone(), tensor.clone(), *v, *d, draw));
                    }
                }
            }
        }
    }
    let studies: Vec<Result<Draw>> = combos
        .par_iter()
        .map(|(kappa, name, tensor, v, _, draw)| {
            let m: [[&str; 2]; 2] =
                std::array::from_fn(|r| std::array::from_fn(|c| tensor[r][c].as_str()));
            let problem = Problem::<2>::manufactured(deck::EXACT, &m)?;
            let setup = Setup {
                distribution: *draw,
                kappa: *kappa,
                kernel: params.kernel,
                solver: params.solver,
                scheme: v.scheme,
                gradient: v.gradient,
                ..Setup::new(problem)
            };
            let levels = run_levels(&setup, &params.levels, |_| {})?;
            let row = StudyRow::new(name.clone(), draw.to_string(), levels);
            progress(v, name, draw, *kappa);
            Ok(Draw {
                seed: match draw {
                    Distribution::Jitter { seed, .. } => Some(*seed),
                    _ => None,
                },
                alpha_p: row.alpha_p,
                alpha_u: row.alpha_u,
                err_p: row.levels.iter().map(|l| l.err_p).collect(),
                err_u: row.levels.iter().map(|l| l.err_u).collect(),
            })
        })
        .collect();
    // in order, so the error returned is the first combination's, not whichever failed first
    // on the threads; the draws of one combination are consecutive
    let mut rows: Vec<DistortionRow> = Vec::new();
    let mut current: Vec<Draw> = Vec::new();
    for (k, (study, (kappa, name, _, v, d, _))) in studies.into_iter().zip(&combos).enumerate() {
        current.push(study?);
        let last_draw = combos
            .get(k + 1)
            .is_none_or(|next| (next.0, &next.1, next.3, next.4) != (*kappa, name, *v, *d));
        if last_draw {
            rows.push(DistortionRow::new(
                v,
                name.clone(),
                d,
                *kappa,
                std::mem::take(&mut current),
            ));
        }
    }
    Ok(rows)
}
