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
    #[serde(default)]
    output: OutputSpec,
    #[serde(default)]
    boundary: BoundarySpec,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct BoundarySpec {
    left: Option<FaceSpec>,
    right: Option<FaceSpec>,
    bottom: Option<FaceSpec>,
    top: Option<FaceSpec>,
    back: Option<FaceSpec>,
    front: Option<FaceSpec>,
    compatibility_tolerance: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(
    untagged,
    expecting = "\"dirichlet\", \"neumann\" (data from the exact solution), { dirichlet = \"p\" }, { neumann = \"q\" } or { robin = { alpha = a, beta = b, gamma = \"...\" } }"
)]
enum FaceSpec {
    Word(String),
    Table(FaceTable),
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct FaceTable {
    dirichlet: Option<String>,
    neumann: Option<String>,
    robin: Option<RobinSpec>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RobinSpec {
    alpha: f64,
    beta: f64,
    gamma: Option<String>,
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
    file: Option<String>,
    order: Option<crate::cloud::ParticleOrder>,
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
    tensor: TensorSpec,
    #[serde(default)]
    region: Vec<RegionSpec>,
    random: Option<RandomSpec>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RegionSpec {
    #[serde(rename = "where")]
    condition: String,
    tensor: TensorSpec,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RandomSpec {
    #[serde(default)]
    mean: f64,
    variance: f64,
    correlation_length: CorrelationLength,
    #[serde(default = "default_seed")]
    seed: u64,
    #[serde(default = "default_modes")]
    modes: usize,
}

fn default_modes() -> usize {
    1000
}

#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum CorrelationLength {
    One(f64),
    PerAxis(Vec<f64>),
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct SchemeSpec {
    #[serde(default)]
    name: SchemeKind,
    #[serde(default)]
    kernel: KernelKind,
    #[serde(default)]
    gradient: crate::operators::GradientKind,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SolverSpec {
    #[serde(default = "default_solver")]
    name: String,
    preconditioner: Option<String>,
    tolerance: Option<f64>,
    max_iterations: Option<usize>,
    restart: Option<usize>,
    amg_matrix: Option<String>,
    deviatoric: Option<String>,
}

impl Default for SolverSpec {
    fn default() -> Self {
        Self {
            name: default_solver(),
            preconditioner: None,
            tolerance: None,
            max_iterations: None,
            restart: None,
            amg_matrix: None,
            deviatoric: None,
        }
    }
}

fn default_solver() -> String {
    "auto".into()
}

/// `[solver] amg_matrix` and `deviatoric` and the keys given, refused where `solver` would not
/// use them.
fn solve_options(
    raw: &SolverSpec,
    solver: SolverKind,
) -> Result<(crate::solve::SolveOptions, Vec<&'static str>)> {
    use crate::solve::{AmgMatrix, DeviatoricForm, SolveOptions};
    let mut options = SolveOptions::default();
    let mut given = Vec::new();
    if let Some(m) = raw.amg_matrix.as_deref() {
        options.amg_matrix = AmgMatrix::from_name(m)?;
        given.push("solver.amg_matrix");
    }
    if let Some(f) = raw.deviatoric.as_deref() {
        options.deviatoric = DeviatoricForm::from_name(f)?;
        given.push("solver.deviatoric");
    }
    options.check(solver, &given)?;
    Ok((options, given))
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct OutputSpec {
    directory: Option<String>,
    #[serde(default = "yes")]
    vtu: bool,
    #[serde(default = "yes")]
    csv: bool,
    #[serde(default)]
    matrix: bool,
}

fn yes() -> bool {
    true
}

impl Default for OutputSpec {
    fn default() -> Self {
        Self {
            directory: None,
            vtu: true,
            csv: true,
            matrix: false,
        }
    }
}

/// What `anisph solve` writes.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct OutputOptions {
    /// Output folder (relative to the working directory), if the case names one.
    pub directory: Option<std::path::PathBuf>,
    /// Write `<case>.vtu`.
    pub vtu: bool,
    /// Write `<case>.csv`.
    pub csv: bool,
    /// Write the system as MatrixMarket.
    pub matrix: bool,
}

#[derive(Debug, Deserialize)]
#[serde(
    untagged,
    expecting = "a DxD array of numbers or formulas, a table { eigenvalues = [...], angle = degrees } (2D) / { eigenvalues = [...], angles = [z, y, x] } (3D), or \"file\" (columns of the point file)"
)]
enum TensorSpec {
    Matrix(Vec<Vec<Entry>>),
    Eigen(EigenSpec),
    File(String),
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct EigenSpec {
    eigenvalues: Vec<f64>,
    angle: Option<f64>,
    angles: Option<Vec<f64>>,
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
    /// Gradient of the velocity and the deviatoric part.
    pub gradient: crate::operators::GradientKind,
    /// Solver.
    pub solver: SolverKind,
    /// `[solver] amg_matrix` and `deviatoric`.
    pub solve_options: crate::solve::SolveOptions,
    /// The `[solver]` keys among those that were given (checked against a new solver).
    solve_keys: Vec<&'static str>,
    /// $\kappa$.
    pub kappa: f64,
    /// The distribution.
    pub distribution: Distribution,
    /// A point file to read instead of generating a lattice (path resolved against the case).
    pub points: Option<std::path::PathBuf>,
    /// How the particles of the point file are numbered for the solve (outputs keep the
    /// file's order).
    pub order: crate::cloud::ParticleOrder,
    /// Outputs of `anisph solve`.
    pub output: OutputOptions,
    tensor_from_file: bool,
    min: Vec<f64>,
    max: Vec<f64>,
    exact: Option<Expr>,
    source_expr: Option<Expr>,
    dirichlet_expr: Option<Expr>,
    tensor: Vec<Vec<Expr>>,
    tensor_text: Vec<Vec<String>>,
    boundary: crate::problem::BoundaryConditions,
    compatibility_tolerance: f64,
    random: Option<RandomMedium>,
    regions: usize,
}

/// `[problem.random]`, lengths already one per axis.
#[derive(Debug)]
struct RandomMedium {
    mean: f64,
    variance: f64,
    correlation_length: Vec<f64>,
    seed: u64,
    modes: usize,
}

impl RandomMedium {
    /// The field in dimension `D` (`correlation_length` has `D` entries).
    fn field<const D: usize>(&self) -> Result<crate::problem::random::LognormalField<D>> {
        crate::problem::random::LognormalField::new(crate::problem::random::LognormalParams {
            mean: self.mean,
            variance: self.variance,
            correlation_length: std::array::from_fn(|k| self.correlation_length[k]),
            modes: self.modes,
            seed: self.seed,
        })
    }
}

/// 1-based line and column of a byte offset.
fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let col = before.len() - before.rfind('\n').map_or(0, |p| p + 1) + 1;
    (line, col)
}

impl Case {
    /// Replaces the solver (a command-line override).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] if a `[solver]` key of the case would have no effect with it.
    pub fn set_solver(&mut self, solver: SolverKind) -> Result<()> {
        self.solve_options.check(solver, &self.solve_keys)?;
        self.solver = solver;
        Ok(())
    }

    /// Sets how the deviatoric part is applied (`--deviatoric`).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming `--deviatoric` where the solver would ignore it.
    pub fn set_deviatoric(&mut self, form: crate::solve::DeviatoricForm) -> Result<()> {
        self.solve_options.check(self.solver, &["--deviatoric"])?;
        self.solve_options.deviatoric = form;
        Ok(())
    }

    /// Reads and validates a case file.
    ///
    /// # Errors
    /// [`Error::Io`] if it cannot be read, [`Error::Config`] for anything wrong in it.
    pub fn from_path(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|cause| Error::io(path, cause))?;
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
        if p.levels.is_none() && p.n.is_none() && p.file.is_none() {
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
        if p.order.is_some() && p.file.is_none() {
            return Err(Error::config(
                at("particles.order"),
                "applies to a point file (`file = ...`); a generated lattice is numbered row by row, which is already local",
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
        let base = std::path::Path::new(source)
            .parent()
            .unwrap_or(std::path::Path::new(""));
        let points = p.file.as_ref().map(|f| base.join(f));
        let source_expr = opt("problem.source", &raw.problem.source)?;
        let dirichlet_expr = opt("problem.dirichlet", &raw.problem.dirichlet)?;
        match (&exact, &source_expr, &dirichlet_expr) {
            (Some(_), None, None) | (None, Some(_), _) => {}
            (Some(_), _, _) => {
                return Err(Error::config(at("problem"), "give either `exact` (source and Dirichlet data are derived from it) or `source` (and `dirichlet`, default 0), not both"))
            }
            (None, None, _) => return Err(Error::config(at("problem"), "missing field `exact` (or `source` for a problem without exact solution)")),
        }
        let mut tensor = Vec::new();
        let mut tensor_text = Vec::new();
        let mut tensor_from_file = false;
        match &raw.problem.tensor {
            TensorSpec::Matrix(rows) => {
                if rows.len() != d || rows.iter().any(|r| r.len() != d) {
                    return Err(Error::config(
                        at("problem.tensor"),
                        format!("must be a {d}x{d} array of numbers or formulas"),
                    ));
                }
                for (r, row) in rows.iter().enumerate() {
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
            }
            TensorSpec::Eigen(e) => {
                let m =
                    eigen_tensor(d, e).map_err(|msg| Error::config(at("problem.tensor"), msg))?;
                for row in &m {
                    tensor.push(row.iter().map(|&v| Expr::Num(v)).collect());
                    tensor_text.push(row.iter().map(|v| format!("{v:.6}")).collect());
                }
            }
            TensorSpec::File(word) => {
                if word != "file" {
                    return Err(Error::config(at("problem.tensor"), format!("`{word}`: the only string value is \"file\" (tensor columns of the point file)")));
                }
                if points.is_none() {
                    return Err(Error::config(
                        at("problem.tensor"),
                        "\"file\" needs [particles] file = \"...\" with tensor columns",
                    ));
                }
                if exact.is_some() {
                    return Err(Error::config(at("problem"), "an exact solution needs the tensor as formulas (its source is derived symbolically); give `source` instead"));
                }
                tensor_from_file = true;
                for _ in 0..d {
                    tensor.push(vec![Expr::Num(0.0); d]);
                    tensor_text.push(vec!["file".into(); d]);
                }
            }
        }
        let mut regions = 0;
        if !raw.problem.region.is_empty() {
            if tensor_from_file {
                return Err(Error::config(
                    at("problem.region"),
                    "regions need the background tensor as formulas, not \"file\"",
                ));
            }
            let base = spec_texts(d, &raw.problem.tensor)
                .map_err(|m| Error::config(at("problem.tensor"), m))?;
            let mut combined = base.clone();
            let mut earlier: Vec<String> = Vec::new();
            for (k, r) in raw.problem.region.iter().enumerate() {
                let key = format!("problem.region[{k}]");
                let ind = indicator(&r.condition)
                    .map_err(|m| Error::config(at(&format!("{key}.where")), m))?;
                formula(format!("{key}.where"), &ind)?;
                let t = spec_texts(d, &r.tensor)
                    .map_err(|m| Error::config(at(&format!("{key}.tensor")), m))?;
                // first region wins where regions overlap
                let mut weight = format!("({ind})");
                for e in &earlier {
                    weight.push_str(&format!("*(1 - {e})"));
                }
                for i in 0..d {
                    for j in 0..d {
                        combined[i][j] = format!(
                            "{} + {weight}*(({}) - ({}))",
                            combined[i][j], t[i][j], base[i][j]
                        );
                    }
                }
                earlier.push(format!("({ind})"));
            }
            for i in 0..d {
                for j in 0..d {
                    tensor[i][j] = formula(format!("problem.tensor[{i}][{j}]"), &combined[i][j])?;
                }
            }
            regions = raw.problem.region.len();
        }
        let random = match &raw.problem.random {
            None => None,
            Some(r) => {
                let l = match &r.correlation_length {
                    CorrelationLength::One(v) => vec![*v; d],
                    CorrelationLength::PerAxis(v) if v.len() == d => v.clone(),
                    CorrelationLength::PerAxis(v) => {
                        return Err(Error::config(
                            at("problem.random.correlation_length"),
                            format!("needs one length or {d} (one per axis), got {}", v.len()),
                        ))
                    }
                };
                if exact.is_some() {
                    return Err(Error::config(at("problem.random"), "a random medium has no exact solution: give `source` (and boundary data) instead of `exact`"));
                }
                Some(RandomMedium {
                    mean: r.mean,
                    variance: r.variance,
                    correlation_length: l,
                    seed: r.seed,
                    modes: r.modes,
                })
            }
        };
        let boundary = boundary_conditions(d, &raw.boundary, exact.is_some(), &formula)
            .map_err(|(key, msg)| Error::config(at(&key), msg))?;
        let compatibility_tolerance = raw.boundary.compatibility_tolerance.unwrap_or(1e-2);
        if !(compatibility_tolerance.is_finite() && compatibility_tolerance > 0.0) {
            return Err(Error::config(
                at("boundary.compatibility_tolerance"),
                format!("must be positive, got {compatibility_tolerance}"),
            ));
        }
        let solver = SolverKind::from_spec(
            &raw.solver.name,
            raw.solver.preconditioner.as_deref(),
            raw.solver.tolerance,
            raw.solver.max_iterations,
            raw.solver.restart,
        )
        .map_err(|e| Error::config(at("solver"), e.to_string()))?;
        let (solve_options, solve_keys) = solve_options(&raw.solver, solver)
            .map_err(|e| Error::config(at("solver"), e.to_string()))?;
        let case = Case {
            source: source.to_string(),
            dimension: d,
            n: p.n.or_else(|| levels.first().copied()).unwrap_or(0),
            levels,
            scheme: raw.scheme.name,
            kernel: raw.scheme.kernel,
            gradient: raw.scheme.gradient,
            solver,
            solve_options,
            solve_keys,
            kappa: p.kappa,
            distribution,
            points,
            order: p.order.unwrap_or_default(),
            output: OutputOptions {
                directory: raw.output.directory.map(std::path::PathBuf::from),
                vtu: raw.output.vtu,
                csv: raw.output.csv,
                matrix: raw.output.matrix,
            },
            tensor_from_file,
            min: raw.domain.min,
            max: raw.domain.max,
            exact,
            source_expr,
            dirichlet_expr,
            tensor,
            tensor_text,
            boundary,
            compatibility_tolerance,
            random,
            regions,
        };
        case.check_constant_tensor()?;
        if let Some(r) = &case.random {
            // validate now, so the error names the key
            match d {
                1 => r.field::<1>().map(|_| ()),
                2 => r.field::<2>().map(|_| ()),
                _ => r.field::<3>().map(|_| ()),
            }
            .map_err(|e| Error::config(at("problem.random"), e.to_string()))?;
        }
        Ok(case)
    }

    /// A constant tensor is validated at load time, so the error names the key.
    fn check_constant_tensor(&self) -> Result<()> {
        if self.tensor_from_file || !self.tensor.iter().flatten().all(Expr::is_constant) {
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
        let mut file = match &self.points {
            Some(path) => Some(super::csv::read_points::<D>(path, self.kappa)?),
            None => None,
        };
        let mut input_order = None;
        if let (Some(f), crate::cloud::ParticleOrder::Morton) = (file.as_mut(), self.order) {
            let order = crate::cloud::morton_order(&f.cloud.positions);
            f.cloud = f.cloud.permuted(&order);
            if let Some(t) = &f.tensors {
                f.tensors = Some(crate::cloud::order::permute(t, &order));
            }
            input_order = Some(std::sync::Arc::new(order));
        }
        let min: [f64; D] = std::array::from_fn(|k| self.min[k]);
        let max: [f64; D] = std::array::from_fn(|k| self.max[k]);
        let tensor: [[Expr; D]; D] =
            std::array::from_fn(|r| std::array::from_fn(|c| self.tensor[r][c].clone()));
        let mut setup = Setup {
            domain: Aabb::new(min, max)?,
            distribution: self.distribution,
            kappa: self.kappa,
            kernel: self.kernel,
            scheme: self.scheme,
            solver: self.solver,
            solve_options: self.solve_options,
            seibold: Default::default(),
            gradient: self.gradient,
            cloud: file.as_ref().map(|f| std::sync::Arc::new(f.cloud.clone())),
            input_order,
            problem: match &self.exact {
                Some(e) => Problem::from_expressions(e.clone(), tensor),
                None => {
                    let mut p = Problem::from_expressions(Expr::Num(0.0), tensor);
                    p.source =
                        ScalarField::Formula(self.source_expr.clone().unwrap_or(Expr::Num(0.0)));
                    p.dirichlet =
                        ScalarField::Formula(self.dirichlet_expr.clone().unwrap_or(Expr::Num(0.0)));
                    p.exact = None;
                    p
                }
            },
        };
        setup.problem.boundary = self.boundary.clone();
        if let Some(r) = &self.random {
            let factor = r.field::<D>()?;
            setup.problem.mobility = crate::problem::TensorField::Lognormal {
                base: Box::new(setup.problem.mobility.clone()),
                factor: Box::new(factor),
            };
        }
        setup.problem.compatibility_tolerance = self.compatibility_tolerance;
        if self.tensor_from_file {
            let tensors = file.and_then(|f| f.tensors).ok_or_else(|| {
                Error::config(
                    format!("{}: problem.tensor", self.source),
                    "the point file has no tensor columns (m_xx, m_xy, ...)",
                )
            })?;
            setup.problem.mobility = crate::problem::TensorField::Values(tensors);
        }
        Ok(setup)
    }

    /// The boundary conditions, e.g. `left dirichlet, right neumann, bottom robin, top dirichlet`.
    pub fn boundary_label(&self) -> String {
        (0..2 * self.dimension)
            .map(|b| {
                format!(
                    "{} {}",
                    crate::cloud::face_name(b),
                    self.boundary.face(b).name()
                )
            })
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// The tensor as written, e.g. `[[1, 0], [0, 1/4]]`.
    pub fn tensor_label(&self) -> String {
        let rows: Vec<String> = self
            .tensor_text
            .iter()
            .map(|r| format!("[{}]", r.join(", ")))
            .collect();
        let mut label = format!("[{}]", rows.join(", "));
        if self.regions > 0 {
            label.push_str(&format!(" + {} region(s)", self.regions));
        }
        if let Some(r) = &self.random {
            label.push_str(&format!(
                " x lognormal(mean {}, variance {}, correlation {:?}, seed {})",
                r.mean, r.variance, r.correlation_length, r.seed
            ));
        }
        label
    }
}

/// Entry texts (full precision) of a matrix or eigen tensor specification.
fn spec_texts(d: usize, spec: &TensorSpec) -> std::result::Result<Vec<Vec<String>>, String> {
    match spec {
        TensorSpec::Matrix(rows) => {
            if rows.len() != d || rows.iter().any(|r| r.len() != d) {
                return Err(format!("must be a {d}x{d} array of numbers or formulas"));
            }
            Ok(rows
                .iter()
                .map(|r| {
                    r.iter()
                        .map(|e| match e {
                            Entry::Number(v) => format!("{v:e}"),
                            Entry::Formula(s) => s.clone(),
                        })
                        .collect()
                })
                .collect())
        }
        TensorSpec::Eigen(e) => Ok(eigen_tensor(d, e)?
            .iter()
            .map(|r| r.iter().map(|v| format!("{v:.17e}")).collect())
            .collect()),
        TensorSpec::File(_) => Err(
            "a region tensor must be a matrix or { eigenvalues, angle(s) }, not \"file\"".into(),
        ),
    }
}

/// `"x > 0.5 and y <= 0.3"` as a product of Heaviside steps (1/2 on the boundary of a region).
fn indicator(condition: &str) -> std::result::Result<String, String> {
    let mut factors = Vec::new();
    for part in condition.split("and").flat_map(|p| p.split("&&")) {
        let part = part.trim();
        let (a, op, b) = ["<=", ">=", "<", ">"]
            .iter()
            .find_map(|op| part.split_once(op).map(|(a, b)| (a, *op, b)))
            .ok_or_else(|| {
                format!("`{part}`: expected a comparison such as \"x > 0.5\" (operators < <= > >=, joined by `and`)")
            })?;
        if a.trim().is_empty() || b.trim().is_empty() || b.contains(['<', '>']) {
            return Err(format!("`{part}`: one comparison `a OP b` per term"));
        }
        factors.push(match op {
            ">" | ">=" => format!("step(({a}) - ({b}))"),
            _ => format!("step(({b}) - ({a}))"),
        });
    }
    Ok(factors.join("*"))
}

/// The `[boundary]` table: one condition per face of the box (Dirichlet where not given).
fn boundary_conditions(
    d: usize,
    spec: &BoundarySpec,
    has_exact: bool,
    formula: &dyn Fn(String, &str) -> Result<Expr>,
) -> std::result::Result<crate::problem::BoundaryConditions, (String, String)> {
    use crate::problem::FaceCondition;
    let given = [
        &spec.left,
        &spec.right,
        &spec.bottom,
        &spec.top,
        &spec.back,
        &spec.front,
    ];
    let mut faces = Vec::new();
    for (bit, f) in given.iter().enumerate() {
        let name = crate::cloud::face_name(bit);
        let key = format!("boundary.{name}");
        if bit >= 2 * d {
            if f.is_some() {
                return Err((
                    key,
                    format!(
                        "a {d}D box has no face `{name}` (faces: {})",
                        (0..2 * d)
                            .map(crate::cloud::face_name)
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                ));
            }
            continue;
        }
        let parse = |what: &str, src: &str| {
            formula(format!("{key}.{what}"), src).map_err(|e| (key.clone(), e.to_string()))
        };
        let c = match f {
            None => FaceCondition::Dirichlet(None),
            Some(FaceSpec::Word(w)) => match w.as_str() {
                "dirichlet" => FaceCondition::Dirichlet(None),
                "neumann" if has_exact => FaceCondition::Neumann(None),
                "neumann" => {
                    return Err((
                        key,
                        "\"neumann\" derives the flux from `exact`; without one give { neumann = \"q\" } (q = -n.M grad p, outward)".into(),
                    ))
                }
                other => {
                    return Err((
                        key,
                        format!("`{other}`: expected \"dirichlet\" or \"neumann\", or a table {{ dirichlet | neumann | robin = ... }}"),
                    ))
                }
            },
            Some(FaceSpec::Table(t)) => match (&t.dirichlet, &t.neumann, &t.robin) {
                (Some(p), None, None) => FaceCondition::Dirichlet(Some(parse("dirichlet", p)?)),
                (None, Some(q), None) => FaceCondition::Neumann(Some(parse("neumann", q)?)),
                (None, None, Some(r)) => FaceCondition::Robin {
                    alpha: r.alpha,
                    beta: r.beta,
                    gamma: r.gamma.as_deref().map(|g| parse("robin.gamma", g)).transpose()?,
                },
                _ => {
                    return Err((
                        key,
                        "give exactly one of `dirichlet`, `neumann`, `robin`".into(),
                    ))
                }
            },
        };
        faces.push(c);
    }
    let bc = crate::problem::BoundaryConditions::new(faces);
    bc.validate(has_exact).map_err(|e| match e {
        Error::InvalidParameter { name, message } => (name, message),
        other => ("boundary".into(), other.to_string()),
    })?;
    Ok(bc)
}

/// $R\,\mathrm{diag}(\lambda)\,R^T$: 2D $R$ = rotation by `angle` degrees; 3D
/// $R = R_z(\alpha) R_y(\beta) R_x(\gamma)$ with `angles = [alpha, beta, gamma]` degrees.
fn eigen_tensor(d: usize, e: &EigenSpec) -> std::result::Result<Vec<Vec<f64>>, String> {
    if e.eigenvalues.len() != d {
        return Err(format!(
            "needs {d} eigenvalues, got {}",
            e.eigenvalues.len()
        ));
    }
    if let Some(bad) = e.eigenvalues.iter().find(|v| !(v.is_finite() && **v > 0.0)) {
        return Err(format!(
            "eigenvalue {bad} is not positive: the tensor must be positive definite"
        ));
    }
    let rot: Vec<Vec<f64>> = match d {
        1 => vec![vec![1.0]],
        2 => {
            if e.angles.is_some() {
                return Err("2D takes `angle` (degrees), not `angles`".into());
            }
            let (s, c) = e.angle.unwrap_or(0.0).to_radians().sin_cos();
            vec![vec![c, -s], vec![s, c]]
        }
        _ => {
            if e.angle.is_some() {
                return Err("3D takes `angles = [z, y, x]` (degrees), not `angle`".into());
            }
            let a = e.angles.clone().unwrap_or_else(|| vec![0.0; 3]);
            if a.len() != 3 {
                return Err(format!(
                    "`angles` needs 3 values (z, y, x rotations in degrees), got {}",
                    a.len()
                ));
            }
            let (sa, ca) = a[0].to_radians().sin_cos();
            let (sb, cb) = a[1].to_radians().sin_cos();
            let (sg, cg) = a[2].to_radians().sin_cos();
            let rz = [[ca, -sa, 0.0], [sa, ca, 0.0], [0.0, 0.0, 1.0]];
            let ry = [[cb, 0.0, sb], [0.0, 1.0, 0.0], [-sb, 0.0, cb]];
            let rx = [[1.0, 0.0, 0.0], [0.0, cg, -sg], [0.0, sg, cg]];
            let mul = |p: &[[f64; 3]; 3], q: &[[f64; 3]; 3]| -> [[f64; 3]; 3] {
                std::array::from_fn(|i| {
                    std::array::from_fn(|j| (0..3).map(|k| p[i][k] * q[k][j]).sum())
                })
            };
            mul(&mul(&rz, &ry), &rx)
                .iter()
                .map(|r| r.to_vec())
                .collect()
        }
    };
    Ok((0..d)
        .map(|i| {
            (0..d)
                .map(|j| {
                    (0..d)
                        .map(|k| rot[i][k] * e.eigenvalues[k] * rot[j][k])
                        .sum()
                })
                .collect()
        })
        .collect())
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
    fn tensor_by_eigenvalues_and_angle() {
        let c = Case::from_toml(
            &GOOD.replace(
                "tensor = [[\"13/16\", \"3*sqrt(3)/16\"], [\"3*sqrt(3)/16\", \"7/16\"]]",
                "tensor = { eigenvalues = [1.0, 0.25], angle = 30.0 }",
            ),
            "e.toml",
        )
        .unwrap();
        let s = c.setup::<2>().unwrap();
        match s.problem.mobility {
            crate::problem::TensorField::Constant(t) => {
                let m = t.matrix();
                assert!(
                    (m[0][0] - 13.0 / 16.0).abs() < 1e-15
                        && (m[0][1] - 3f64.sqrt() * 3.0 / 16.0).abs() < 1e-15
                );
            }
            _ => panic!("expected a constant tensor"),
        }
        let e = Case::from_toml(
            &GOOD.replace(
                "tensor = [[\"13/16\", \"3*sqrt(3)/16\"], [\"3*sqrt(3)/16\", \"7/16\"]]",
                "tensor = { eigenvalues = [1.0, -0.25], angle = 30.0 }",
            ),
            "e.toml",
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("not positive"), "{e}");
        let m = eigen_tensor(
            3,
            &EigenSpec {
                eigenvalues: vec![1.0, 0.5, 0.25],
                angle: None,
                angles: Some(vec![30.0, 20.0, 10.0]),
            },
        )
        .unwrap();
        let tr: f64 = (0..3).map(|k| m[k][k]).sum();
        assert!((tr - 1.75).abs() < 1e-14 && (m[0][1] - m[1][0]).abs() < 1e-16);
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
