//! Case files (TOML): the description of a problem and a study.
//!
//! ```toml
//! dimension = 2
//! [domain]
//! min = [0.0, 0.0]
//! max = [1.0, 1.0]
//! [particles]
//! distribution = "jitter"     # uniform | jitter | smooth
//! amplitude = 0.1             # epsilon (jitter) or delta (smooth)
//! seed = 7
//! kappa = 1.3
//! levels = [20, 40, 80]       # n: dx = (max - min)/n on the longest side
//! [problem]
//! exact = "sin(pi*x)*cosh(y) + x*y^2"   # or: source = "..." and dirichlet = "..." (default 0)
//! tensor = [["13/16", "3*sqrt(3)/16"], ["3*sqrt(3)/16", "7/16"]]
//! [scheme]
//! name = "lukyanov-vuik"
//! kernel = "cubic-spline"
//! ```
//!
//! Unknown keys are errors that name the key; every error names the file and, where toml
//! knows it, the line and column.

use crate::analysis::Setup;
use crate::cloud::Distribution;
use crate::error::{Error, Result};
use crate::geometry::{Aabb, SymTensor};
use crate::kernel::KernelKind;
use crate::linalg::SolverKind;
use crate::problem::{expr::Expr, parse_in, Problem, ScalarField};
use crate::scheme::SchemeKind;
use serde::Deserialize;
use std::path::Path;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct CaseFile {
    dimension: usize,
    domain: DomainSpec,
    particles: ParticlesSpec,
    problem: ProblemSpec,
    #[serde(default)]
    scheme: SchemeSpec,
    #[serde(default)]
    solver: SolverSpec,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct DomainSpec {
    min: Vec<f64>,
    max: Vec<f64>,
}

#[derive(Debug, Deserialize, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
enum DistributionName {
    Uniform,
    Jitter,
    Smooth,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ParticlesSpec {
    #[serde(default = "default_distribution")]
    distribution: DistributionName,
    amplitude: Option<f64>,
    #[serde(default = "default_seed")]
    seed: u64,
    #[serde(default = "default_kappa")]
    kappa: f64,
    levels: Option<Vec<usize>>,
    n: Option<usize>,
}

fn default_distribution() -> DistributionName {
    DistributionName::Uniform
}
fn default_seed() -> u64 {
    7
}
fn default_kappa() -> f64 {
    1.3
}

#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum Entry {
    Number(f64),
    Formula(String),
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ProblemSpec {
    exact: Option<String>,
    source: Option<String>,
    dirichlet: Option<String>,
    tensor: Vec<Vec<Entry>>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct SchemeSpec {
    #[serde(default)]
    name: SchemeKind,
    #[serde(default)]
    kernel: KernelKind,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct SolverSpec {
    #[serde(default)]
    name: SolverKind,
}

/// A validated case, dimension known only at run time.
#[derive(Debug)]
pub struct Case {
    /// Where it came from (for messages).
    pub source: String,
    /// 1, 2 or 3.
    pub dimension: usize,
    /// Refinement levels (cells per longest side), for studies.
    pub levels: Vec<usize>,
    /// The single level for one solve (`n`, else the first of `levels`).
    pub n: usize,
    /// Scheme.
    pub scheme: SchemeKind,
    /// Kernel.
    pub kernel: KernelKind,
    /// Solver.
    pub solver: SolverKind,
    /// $\kappa$.
    pub kappa: f64,
    /// The distribution.
    pub distribution: Distribution,
    min: Vec<f64>,
    max: Vec<f64>,
    exact: Option<Expr>,
    source_expr: Option<Expr>,
    dirichlet_expr: Option<Expr>,
    tensor: Vec<Vec<Expr>>,
    tensor_text: Vec<Vec<String>>,
}

/// 1-based line and column of a byte offset.
fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let col = before.len() - before.rfind('\n').map_or(0, |p| p + 1) + 1;
    (line, col)
}

impl Case {
    /// Reads and validates a case file.
    ///
    /// # Errors
    /// [`Error::Io`] if it cannot be read, [`Error::Config`] for anything wrong in it.
    pub fn from_path(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|source| Error::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_toml(&text, &path.display().to_string())
    }

    /// Parses and validates case text; `source` names it in errors.
    ///
    /// # Errors
    /// [`Error::Config`] naming the file, line and column, or the key.
    pub fn from_toml(text: &str, source: &str) -> Result<Self> {
        let raw: CaseFile = toml::from_str(text).map_err(|e| {
            let location = match e.span() {
                Some(span) => {
                    let (l, c) = line_col(text, span.start);
                    format!("{source}:{l}:{c}")
                }
                None => source.to_string(),
            };
            Error::config(location, e.message().trim().replace('\n', " "))
        })?;
        let at = |key: &str| format!("{source}: {key}");
        let d = raw.dimension;
        if !(1..=3).contains(&d) {
            return Err(Error::config(
                at("dimension"),
                format!("must be 1, 2 or 3, got {d}"),
            ));
        }
        for (key, v) in [
            ("domain.min", &raw.domain.min),
            ("domain.max", &raw.domain.max),
        ] {
            if v.len() != d {
                return Err(Error::config(
                    at(key),
                    format!("needs {d} coordinates, got {}", v.len()),
                ));
            }
        }
        for k in 0..d {
            if raw.domain.min[k].partial_cmp(&raw.domain.max[k]) != Some(std::cmp::Ordering::Less) {
                return Err(Error::config(
                    at("domain"),
                    format!(
                        "min[{k}] = {} must be below max[{k}] = {}",
                        raw.domain.min[k], raw.domain.max[k]
                    ),
                ));
            }
        }
        let p = &raw.particles;
        let levels = p.levels.clone().unwrap_or_default();
        if p.levels.is_some() && levels.is_empty() {
            return Err(Error::config(
                at("particles.levels"),
                "is empty: list at least one level, e.g. [20, 40, 80]",
            ));
        }
        if p.levels.is_none() && p.n.is_none() {
            return Err(Error::config(
                at("particles"),
                "needs `levels` (for a study) or `n` (for one solve)",
            ));
        }
        if let Some(bad) = levels.iter().chain(p.n.iter()).find(|&&n| n < 2) {
            return Err(Error::config(
                at("particles.levels"),
                format!("every level needs n >= 2, got {bad}"),
            ));
        }
        if !(p.kappa.is_finite() && p.kappa > 0.0) {
            return Err(Error::config(
                at("particles.kappa"),
                format!("must be positive, got {}", p.kappa),
            ));
        }
        let amplitude = p.amplitude;
        let distribution = match p.distribution {
            DistributionName::Uniform => Distribution::Uniform,
            DistributionName::Jitter => {
                let a = amplitude.ok_or_else(|| {
                    Error::config(
                        at("particles.amplitude"),
                        "missing: jitter needs an amplitude in [0, 0.5)",
                    )
                })?;
                if !(0.0..0.5).contains(&a) {
                    return Err(Error::config(
                        at("particles.amplitude"),
                        format!("jitter amplitude must be in [0, 0.5), got {a}"),
                    ));
                }
                Distribution::Jitter {
                    amplitude: a,
                    seed: p.seed,
                }
            }
            DistributionName::Smooth => {
                let a = amplitude.ok_or_else(|| {
                    Error::config(
                        at("particles.amplitude"),
                        "missing: smooth needs an amplitude delta",
                    )
                })?;
                Distribution::Smooth { amplitude: a }
            }
        };
        let formula = |key: String, src: &str| -> Result<Expr> {
            match d {
                1 => parse_in::<1>(src, &key),
                2 => parse_in::<2>(src, &key),
                _ => parse_in::<3>(src, &key),
            }
            .map_err(|e| Error::config(at(&key), e.to_string()))
        };
        let opt =
            |key: &str, v: &Option<String>| v.as_ref().map(|s| formula(key.into(), s)).transpose();
        let exact = opt("problem.exact", &raw.problem.exact)?;
        let source_expr = opt("problem.source", &raw.problem.source)?;
        let dirichlet_expr = opt("problem.dirichlet", &raw.problem.dirichlet)?;
        match (&exact, &source_expr, &dirichlet_expr) {
            (Some(_), None, None) | (None, Some(_), _) => {}
            (Some(_), _, _) => {
                return Err(Error::config(at("problem"), "give either `exact` (source and Dirichlet data are derived from it) or `source` (and `dirichlet`, default 0), not both"))
            }
            (None, None, _) => return Err(Error::config(at("problem"), "missing field `exact` (or `source` for a problem without exact solution)")),
        }
        if raw.problem.tensor.len() != d || raw.problem.tensor.iter().any(|r| r.len() != d) {
            return Err(Error::config(
                at("problem.tensor"),
                format!("must be a {d}x{d} array of numbers or formulas"),
            ));
        }
        let mut tensor = Vec::new();
        let mut tensor_text = Vec::new();
        for (r, row) in raw.problem.tensor.iter().enumerate() {
            let mut er = Vec::new();
            let mut tr = Vec::new();
            for (c, entry) in row.iter().enumerate() {
                let text = match entry {
                    Entry::Number(v) => format!("{v}"),
                    Entry::Formula(s) => s.clone(),
                };
                er.push(formula(format!("problem.tensor[{r}][{c}]"), &text)?);
                tr.push(text);
            }
            tensor.push(er);
            tensor_text.push(tr);
        }
        let case = Case {
            source: source.to_string(),
            dimension: d,
            n: p.n.unwrap_or_else(|| levels[0]),
            levels,
            scheme: raw.scheme.name,
            kernel: raw.scheme.kernel,
            solver: raw.solver.name,
            kappa: p.kappa,
            distribution,
            min: raw.domain.min,
            max: raw.domain.max,
            exact,
            source_expr,
            dirichlet_expr,
            tensor,
            tensor_text,
        };
        case.check_constant_tensor()?;
        Ok(case)
    }

    /// A constant tensor is validated at load time, so the error names the key.
    fn check_constant_tensor(&self) -> Result<()> {
        if !self.tensor.iter().flatten().all(Expr::is_constant) {
            return Ok(());
        }
        let d = self.dimension;
        let m = |r: usize, c: usize| self.tensor[r][c].eval(&[]);
        let res = match d {
            1 => SymTensor::<1>::new([[m(0, 0)]], 0, &[0.0]).map(|_| ()),
            2 => SymTensor::<2>::new(
                std::array::from_fn(|r| std::array::from_fn(|c| m(r, c))),
                0,
                &[0.0; 2],
            )
            .map(|_| ()),
            _ => SymTensor::<3>::new(
                std::array::from_fn(|r| std::array::from_fn(|c| m(r, c))),
                0,
                &[0.0; 3],
            )
            .map(|_| ()),
        };
        res.map_err(|e| {
            let msg = e.to_string();
            let msg = msg
                .split_once(" is ")
                .map(|(_, rest)| format!("is {rest}"))
                .unwrap_or(msg);
            Error::config(format!("{}: problem.tensor", self.source), msg)
        })
    }

    /// The run set-up in dimension `D`.
    ///
    /// # Panics
    /// If `D` is not the case's dimension (dispatch on [`Case::dimension`] first).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for an invalid domain.
    pub fn setup<const D: usize>(&self) -> Result<Setup<D>> {
        assert_eq!(D, self.dimension, "Case::setup: wrong dimension");
        let min: [f64; D] = std::array::from_fn(|k| self.min[k]);
        let max: [f64; D] = std::array::from_fn(|k| self.max[k]);
        let tensor: [[Expr; D]; D] =
            std::array::from_fn(|r| std::array::from_fn(|c| self.tensor[r][c].clone()));
        Ok(Setup {
            domain: Aabb::new(min, max)?,
            distribution: self.distribution,
            kappa: self.kappa,
            kernel: self.kernel,
            scheme: self.scheme,
            solver: self.solver,
            seibold: Default::default(),
            problem: match &self.exact {
                Some(e) => Problem::from_expressions(e.clone(), tensor),
                None => {
                    let source =
                        ScalarField::Formula(self.source_expr.clone().unwrap_or(Expr::Num(0.0)));
                    let dirichlet =
                        ScalarField::Formula(self.dirichlet_expr.clone().unwrap_or(Expr::Num(0.0)));
                    let mut p = Problem::from_expressions(Expr::Num(0.0), tensor);
                    p.source = source;
                    p.dirichlet = dirichlet;
                    p.exact = None;
                    p
                }
            },
        })
    }

    /// The tensor as written, e.g. `[[1, 0], [0, 1/4]]`.
    pub fn tensor_label(&self) -> String {
        let rows: Vec<String> = self
            .tensor_text
            .iter()
            .map(|r| format!("[{}]", r.join(", ")))
            .collect();
        format!("[{}]", rows.join(", "))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"
dimension = 2
[domain]
min = [0.0, 0.0]
max = [1.0, 1.0]
[particles]
distribution = "jitter"
amplitude = 0.1
seed = 7
kappa = 1.3
levels = [20, 40, 80]
[problem]
exact = "sin(pi*x)*cosh(y) + x*y^2"
tensor = [["13/16", "3*sqrt(3)/16"], ["3*sqrt(3)/16", "7/16"]]
[scheme]
name = "lukyanov-vuik"
kernel = "cubic-spline"
"#;

    fn err(text: &str) -> String {
        Case::from_toml(text, "case.toml").unwrap_err().to_string()
    }

    #[test]
    fn reads_the_issue_example() {
        let c = Case::from_toml(GOOD, "case.toml").unwrap();
        assert_eq!(c.dimension, 2);
        assert_eq!(c.levels, vec![20, 40, 80]);
        assert_eq!(
            c.distribution,
            Distribution::Jitter {
                amplitude: 0.1,
                seed: 7
            }
        );
        assert_eq!(
            c.tensor_label(),
            "[[13/16, 3*sqrt(3)/16], [3*sqrt(3)/16, 7/16]]"
        );
        let s = c.setup::<2>().unwrap();
        assert_eq!(s.scheme, SchemeKind::LukyanovVuik);
    }

    #[test]
    fn errors_name_the_problem() {
        let e = err(&GOOD.replace("seed = 7", "seed = 7\nsede = 3"));
        assert!(
            e.contains("case.toml:10:1") && e.contains("unknown field `sede`"),
            "{e}"
        );
        let e = err(&GOOD.replace("exact = \"sin(pi*x)*cosh(y) + x*y^2\"\n", ""));
        assert!(e.contains("missing field `exact`"), "{e}");
        let e = err(&GOOD.replace("[problem]\n", "[problem]\nsource = \"1\"\n"));
        assert!(e.contains("not both"), "{e}");
        let c = Case::from_toml(
            &GOOD.replace(
                "exact = \"sin(pi*x)*cosh(y) + x*y^2\"",
                "source = \"step(x - 0.5)\"",
            ),
            "s.toml",
        )
        .unwrap();
        assert!(c.setup::<2>().unwrap().problem.exact.is_none());
        let e = err(&GOOD.replace("7/16\"]]", "-7/16\"]]"));
        assert!(
            e.contains("problem.tensor") && e.contains("not positive definite"),
            "{e}"
        );
        let e = err(&GOOD.replace("x*y^2", "x*y^^2"));
        assert!(
            e.contains("problem.exact") && e.contains("character"),
            "{e}"
        );
        let e = err(&GOOD.replace("[20, 40, 80]", "[]"));
        assert!(e.contains("particles.levels") && e.contains("empty"), "{e}");
        let e = err(&GOOD.replace("lukyanov-vuik", "lukyanov"));
        assert!(e.contains("unknown variant `lukyanov`"), "{e}");
        let e = err(&GOOD.replace("dimension = 2", "dimension = 3"));
        assert!(e.contains("domain.min"), "{e}");
        let e = err(&GOOD.replace("cosh(y)", "cosh(z)"));
        assert!(e.contains("2-dimensional"), "{e}");
        for e in [
            err("dimension = 2\n[domain"),
            err(&GOOD.replace("amplitude = 0.1", "amplitude = 0.7")),
        ] {
            assert!(!e.contains('\n'), "one line: {e}");
        }
    }
}
