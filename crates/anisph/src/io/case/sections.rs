//! One parser per TOML table of a case file: each checks its table and names the key it
//! refuses (`file: table.key`).

use super::spec::{
    BoundarySpec, CaseFile, CorrelationLength, DistributionName, DomainSpec, EigenSpec, Entry,
    FaceSpec, OutputSpec, ParticlesSpec, ProblemSpec, RandomSpec, SolverSpec, TensorSpec, VtuSpec,
};
use super::RandomMedium;
use crate::cloud::Distribution;
use crate::error::{Error, Result};
use crate::io::vtk::{Encoding, VtuFormat};
use crate::linalg::SolverKind;
use crate::problem::{expr::Expr, parse_in};

/// Where a parse is: the file (for error locations) and the dimension (for formulas).
pub(super) struct Parsing<'a> {
    pub(super) source: &'a str,
    pub(super) d: usize,
}

impl Parsing<'_> {
    /// `file: key`, the location of an error.
    pub(super) fn at(&self, key: &str) -> String {
        format!("{}: {key}", self.source)
    }

    /// A configuration error at `key`.
    pub(super) fn error(&self, key: &str, message: impl Into<String>) -> Error {
        Error::config(self.at(key), message)
    }

    /// A formula in the case's coordinates, its error naming `key`.
    pub(super) fn formula(&self, key: &str, src: &str) -> Result<Expr> {
        match self.d {
            1 => parse_in::<1>(src, key),
            2 => parse_in::<2>(src, key),
            _ => parse_in::<3>(src, key),
        }
        .map_err(|e| self.error(key, e.to_string()))
    }

    fn optional(&self, key: &str, src: &Option<String>) -> Result<Option<Expr>> {
        src.as_ref().map(|s| self.formula(key, s)).transpose()
    }
}

/// `[output] vtu`, `compress` and `float`: the `.vtu`'s format, or none.
pub(super) fn vtu_format(at: &Parsing, o: &OutputSpec) -> Result<Option<VtuFormat>> {
    let encoding = match &o.vtu {
        VtuSpec::Written(false) => {
            return match (o.compress, &o.float) {
                (Some(_), _) => {
                    Err(at.error("output.compress", "no .vtu is written (vtu = false)"))
                }
                (_, Some(_)) => Err(at.error("output.float", "no .vtu is written (vtu = false)")),
                _ => Ok(None),
            };
        }
        VtuSpec::Written(true) => Encoding::default(),
        VtuSpec::Encoding(name) => Encoding::from_name(name).ok_or_else(|| {
            let names = Encoding::NAMES.join("\", \"");
            at.error(
                "output.vtu",
                format!("`{name}` is not an encoding: \"{names}\" (or true, false)"),
            )
        })?,
    };
    if o.compress == Some(true) && encoding == Encoding::Ascii {
        return Err(at.error(
            "output.compress",
            "ASCII is not compressed: give vtu = \"binary\" or \"base64\"",
        ));
    }
    let float32 = match o.float.as_deref() {
        None | Some("float64") => false,
        Some("float32") => true,
        Some(other) => {
            return Err(at.error(
                "output.float",
                format!("`{other}` is not a real type of the .vtu: \"float64\" or \"float32\""),
            ))
        }
    };
    Ok(Some(VtuFormat {
        encoding,
        compress: o.compress.unwrap_or(encoding != Encoding::Ascii),
        float32,
    }))
}

/// 1-based line and column of a byte offset.
fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let col = before.len() - before.rfind('\n').map_or(0, |p| p + 1) + 1;
    (line, col)
}

/// The TOML text as tables, a syntax or type error naming `source:line:column`.
pub(super) fn read_tables(text: &str, source: &str) -> Result<CaseFile> {
    toml::from_str(text).map_err(|e| {
        let location = match e.span() {
            Some(span) => {
                let (l, c) = line_col(text, span.start);
                format!("{source}:{l}:{c}")
            }
            None => source.to_string(),
        };
        Error::config(location, e.message().trim().replace('\n', " "))
    })
}

/// `dimension` and `[domain]`: 1–3 coordinates each, `min < max` on every axis.
pub(super) fn domain(at: &Parsing, d: usize, domain: &DomainSpec) -> Result<()> {
    if !(1..=3).contains(&d) {
        return Err(at.error("dimension", format!("must be 1, 2 or 3, got {d}")));
    }
    if !domain.part.is_empty() {
        return Ok(());
    }
    let mut corners = Vec::new();
    for (key, v) in [("domain.min", &domain.min), ("domain.max", &domain.max)] {
        let Some(v) = v else {
            return Err(at.error(
                key,
                "a box domain needs min and max (or give [[domain.part]] shapes)",
            ));
        };
        if v.len() != d {
            return Err(at.error(key, format!("needs {d} coordinates, got {}", v.len())));
        }
        corners.push(v);
    }
    for k in 0..d {
        if corners[0][k].partial_cmp(&corners[1][k]) != Some(std::cmp::Ordering::Less) {
            return Err(at.error(
                "domain",
                format!(
                    "min[{k}] = {} must be below max[{k}] = {}",
                    corners[0][k], corners[1][k]
                ),
            ));
        }
    }
    Ok(())
}

/// `[particles]`: the levels (empty for one solve) and the distribution.
pub(super) fn particles(at: &Parsing, p: &ParticlesSpec) -> Result<(Vec<usize>, Distribution)> {
    let levels = p.levels.clone().unwrap_or_default();
    if p.levels.is_some() && levels.is_empty() {
        return Err(at.error(
            "particles.levels",
            "is empty: list at least one level, e.g. [20, 40, 80]",
        ));
    }
    if p.levels.is_none() && p.n.is_none() && p.file.is_none() {
        return Err(at.error(
            "particles",
            "needs `levels` (for a study) or `n` (for one solve)",
        ));
    }
    if let Some(bad) = levels.iter().find(|&&n| n < 2) {
        return Err(at.error(
            "particles.levels",
            format!("every level needs n >= 2, got {bad}"),
        ));
    }
    if let Some(bad) = p.n.filter(|&n| n < 2) {
        return Err(at.error("particles.n", format!("needs n >= 2, got {bad}")));
    }
    if p.file.is_some() {
        // a point file is one cloud: the keys that describe generated clouds would be dropped
        let generated = [
            ("levels", p.levels.is_some()),
            ("n", p.n.is_some()),
            ("distribution", p.distribution.is_some()),
            ("amplitude", p.amplitude.is_some()),
            ("seed", p.seed.is_some()),
            ("spacing", p.spacing.is_some()),
        ];
        if let Some((key, _)) = generated.iter().find(|(_, given)| *given) {
            return Err(at.error(
                &format!("particles.{key}"),
                "describes generated clouds, but `file` gives the particles: a point file is one cloud (remove the key, or the file)",
            ));
        }
    }
    if p.order.is_some() && p.file.is_none() {
        return Err(at.error(
            "particles.order",
            "applies to a point file (`file = ...`); a generated lattice is numbered row by row, which is already local",
        ));
    }
    if !(p.kappa.is_finite() && p.kappa > 0.0) {
        return Err(at.error(
            "particles.kappa",
            format!("must be positive, got {}", p.kappa),
        ));
    }
    Ok((levels, distribution(at, p)?))
}

/// `particles.spacing`: the relative spacing of a graded cloud, a positive number or formula
/// (docs/case-format.md), with the fill's seed `particles.seed`.
pub(super) fn grading(at: &Parsing, p: &ParticlesSpec) -> Result<Option<crate::cloud::Grading>> {
    let key = "particles.spacing";
    let formula = match &p.spacing {
        None => return Ok(None),
        Some(Entry::Number(v)) => v.to_string(),
        Some(Entry::Formula(f)) => f.clone(),
    };
    let expr = at.formula(key, &formula)?.compile();
    let seed = p.seed.unwrap_or(super::spec::default_seed());
    Ok(Some(crate::cloud::Grading::new(formula, seed, move |x| {
        expr.eval(x)
    })))
}

/// `particles.incomplete_support`: `"error"` (the default) or `"allow"`.
pub(super) fn incomplete_support(at: &Parsing, p: &ParticlesSpec) -> Result<bool> {
    match p.incomplete_support.as_deref() {
        None | Some("error") => Ok(false),
        Some("allow") => Ok(true),
        Some(other) => Err(at.error(
            "particles.incomplete_support",
            format!("`{other}`: expected \"error\" (the default: interior particles with a cut kernel support are refused) or \"allow\""),
        )),
    }
}

fn distribution(at: &Parsing, p: &ParticlesSpec) -> Result<Distribution> {
    let amplitude = |what: &str| {
        p.amplitude
            .ok_or_else(|| at.error("particles.amplitude", format!("missing: {what}")))
    };
    let name = p.distribution.unwrap_or(DistributionName::Uniform);
    if p.spacing.is_some() {
        if name != DistributionName::Uniform || p.amplitude.is_some() {
            return Err(at.error(
                "particles.distribution",
                "a graded cloud (`spacing`) is irregular itself: it takes no distribution or amplitude (its `seed` seeds the fill)",
            ));
        }
        return Ok(Distribution::Uniform);
    }
    if name == DistributionName::Uniform {
        for (key, given) in [
            ("amplitude", p.amplitude.is_some()),
            ("seed", p.seed.is_some()),
        ] {
            if given {
                return Err(at.error(
                    &format!("particles.{key}"),
                    "applies to distribution = \"jitter\" (and amplitude to \"smooth\"); the lattice is uniform",
                ));
            }
        }
    }
    if name == DistributionName::Smooth && p.seed.is_some() {
        return Err(at.error(
            "particles.seed",
            "the smooth map is not random: seed applies to distribution = \"jitter\"",
        ));
    }
    Ok(match name {
        DistributionName::Uniform => Distribution::Uniform,
        DistributionName::Jitter => {
            let a = amplitude("jitter needs an amplitude in [0, 0.5)")?;
            if !(0.0..0.5).contains(&a) {
                return Err(at.error(
                    "particles.amplitude",
                    format!("jitter amplitude must be in [0, 0.5), got {a}"),
                ));
            }
            Distribution::Jitter {
                amplitude: a,
                seed: p.seed.unwrap_or(7),
            }
        }
        DistributionName::Smooth => Distribution::Smooth {
            amplitude: amplitude("smooth needs an amplitude delta")?,
        },
    })
}

/// `[problem]`'s scalar data: `exact`, or `source` with `dirichlet` (default 0).
pub(super) struct ScalarData {
    pub(super) exact: Option<Expr>,
    pub(super) source: Option<Expr>,
    pub(super) dirichlet: Option<Expr>,
}

pub(super) fn scalar_data(at: &Parsing, problem: &ProblemSpec) -> Result<ScalarData> {
    let data = ScalarData {
        exact: at.optional("problem.exact", &problem.exact)?,
        source: at.optional("problem.source", &problem.source)?,
        dirichlet: at.optional("problem.dirichlet", &problem.dirichlet)?,
    };
    match (&data.exact, &data.source, &data.dirichlet) {
        (Some(_), None, None) | (None, Some(_), _) => Ok(data),
        (Some(_), _, _) => Err(at.error("problem", "give either `exact` (source and Dirichlet data are derived from it) or `source` (and `dirichlet`, default 0), not both")),
        (None, None, _) => Err(at.error("problem", "missing field `exact` (or `source` for a problem without exact solution)")),
    }
}

/// The tensor's entries as formulas, as written (for labels), and whether they come from the
/// point file's columns.
pub(super) struct TensorEntries {
    pub(super) formulas: Vec<Vec<Expr>>,
    pub(super) texts: Vec<Vec<String>>,
    pub(super) from_file: bool,
}

/// `problem.tensor`: a matrix of numbers or formulas, eigenvalues and angles, or `"file"`.
pub(super) fn tensor(
    at: &Parsing,
    spec: &TensorSpec,
    has_points: bool,
    has_exact: bool,
) -> Result<TensorEntries> {
    let d = at.d;
    let mut t = TensorEntries {
        formulas: Vec::new(),
        texts: Vec::new(),
        from_file: false,
    };
    match spec {
        TensorSpec::Matrix(rows) => {
            if rows.len() != d || rows.iter().any(|r| r.len() != d) {
                return Err(at.error(
                    "problem.tensor",
                    format!("must be a {d}x{d} array of numbers or formulas"),
                ));
            }
            for (r, row) in rows.iter().enumerate() {
                let texts: Vec<String> = row
                    .iter()
                    .map(|entry| match entry {
                        Entry::Number(v) => format!("{v}"),
                        Entry::Formula(s) => s.clone(),
                    })
                    .collect();
                let formulas = texts
                    .iter()
                    .enumerate()
                    .map(|(c, text)| at.formula(&format!("problem.tensor[{r}][{c}]"), text));
                t.formulas.push(formulas.collect::<Result<_>>()?);
                t.texts.push(texts);
            }
        }
        TensorSpec::Eigen(e) => {
            let m = eigen_tensor(d, e).map_err(|msg| at.error("problem.tensor", msg))?;
            for row in &m {
                t.formulas.push(row.iter().map(|&v| Expr::Num(v)).collect());
                t.texts
                    .push(row.iter().map(|v| format!("{v:.6}")).collect());
            }
        }
        TensorSpec::File(word) => {
            if word != "file" {
                return Err(at.error("problem.tensor", format!("`{word}`: the only string value is \"file\" (tensor columns of the point file)")));
            }
            if !has_points {
                return Err(at.error(
                    "problem.tensor",
                    "\"file\" needs [particles] file = \"...\" with tensor columns",
                ));
            }
            if has_exact {
                return Err(at.error("problem", "an exact solution needs the tensor as formulas (its source is derived symbolically); give `source` instead"));
            }
            t.from_file = true;
            t.formulas = vec![vec![Expr::Num(0.0); d]; d];
            t.texts = vec![vec!["file".into(); d]; d];
        }
        TensorSpec::Grid(g) => {
            if has_exact {
                return Err(at.error("problem", "an exact solution needs the tensor as formulas (its source is derived symbolically); give `source` instead"));
            }
            t.formulas = vec![vec![Expr::Num(0.0); d]; d];
            t.texts = vec![vec![format!("grid {}", g.grid); d]; d];
        }
    }
    Ok(t)
}

/// `[[problem.region]]`: each region's tensor replaces the background where its condition
/// holds (the first region wins where regions overlap); returns the number of regions.
pub(super) fn regions(at: &Parsing, problem: &ProblemSpec, t: &mut TensorEntries) -> Result<usize> {
    if problem.region.is_empty() {
        return Ok(0);
    }
    if t.from_file || matches!(problem.tensor, TensorSpec::Grid(_)) {
        return Err(at.error(
            "problem.region",
            "regions need the background tensor as formulas, not \"file\" or a grid",
        ));
    }
    let d = at.d;
    let base = spec_texts(d, &problem.tensor).map_err(|m| at.error("problem.tensor", m))?;
    let mut combined = base.clone();
    let mut earlier: Vec<String> = Vec::new();
    for (k, r) in problem.region.iter().enumerate() {
        let key = format!("problem.region[{k}]");
        let ind = indicator(&r.condition).map_err(|m| at.error(&format!("{key}.where"), m))?;
        at.formula(&format!("{key}.where"), &ind)?;
        let region = spec_texts(d, &r.tensor).map_err(|m| at.error(&format!("{key}.tensor"), m))?;
        let mut weight = format!("({ind})");
        for e in &earlier {
            weight.push_str(&format!("*(1 - {e})"));
        }
        for i in 0..d {
            for j in 0..d {
                combined[i][j] = format!(
                    "{} + {weight}*(({}) - ({}))",
                    combined[i][j], region[i][j], base[i][j]
                );
            }
        }
        earlier.push(format!("({ind})"));
    }
    for i in 0..d {
        for j in 0..d {
            t.formulas[i][j] = at.formula(&format!("problem.tensor[{i}][{j}]"), &combined[i][j])?;
        }
    }
    Ok(problem.region.len())
}

/// `[problem.random]`: the lognormal factor, lengths one per axis.
pub(super) fn random_medium(
    at: &Parsing,
    spec: Option<&RandomSpec>,
    has_exact: bool,
) -> Result<Option<RandomMedium>> {
    let Some(r) = spec else { return Ok(None) };
    let d = at.d;
    let correlation_length = match &r.correlation_length {
        CorrelationLength::One(v) => vec![*v; d],
        CorrelationLength::PerAxis(v) if v.len() == d => v.clone(),
        CorrelationLength::PerAxis(v) => {
            return Err(at.error(
                "problem.random.correlation_length",
                format!("needs one length or {d} (one per axis), got {}", v.len()),
            ))
        }
    };
    if has_exact {
        return Err(at.error("problem.random", "a random medium has no exact solution: give `source` (and boundary data) instead of `exact`"));
    }
    let medium = RandomMedium {
        mean: r.mean,
        variance: r.variance,
        correlation_length,
        seed: r.seed,
        modes: r.modes,
    };
    // built once now, so that an invalid parameter is an error naming the key
    match d {
        1 => medium.field::<1>().map(|_| ()),
        2 => medium.field::<2>().map(|_| ()),
        _ => medium.field::<3>().map(|_| ()),
    }
    .map_err(|e| at.error("problem.random", e.to_string()))?;
    Ok(Some(medium))
}

/// `[boundary]`: the conditions of the boundary parts `names` (a box's faces, or a shaped
/// domain's names) and the compatibility tolerance of pure Neumann data.
pub(super) fn boundary(
    at: &Parsing,
    spec: &BoundarySpec,
    names: Option<&[String]>,
    has_exact: bool,
) -> Result<(crate::problem::BoundaryConditions, f64)> {
    let formula = |key: String, src: &str| at.formula(&key, src);
    let conditions = boundary_conditions(at.d, spec, names, has_exact, &formula)
        .map_err(|(key, msg)| at.error(&key, msg))?;
    let tolerance = spec.compatibility_tolerance.unwrap_or(1e-2);
    if !(tolerance.is_finite() && tolerance > 0.0) {
        return Err(at.error(
            "boundary.compatibility_tolerance",
            format!("must be positive, got {tolerance}"),
        ));
    }
    Ok((conditions, tolerance))
}

/// `[solver]`: the solver, its options and which option keys were given.
pub(super) fn solver(
    at: &Parsing,
    spec: &SolverSpec,
) -> Result<(SolverKind, crate::solve::SolveOptions, Vec<&'static str>)> {
    let solver = SolverKind::from_spec(
        &spec.name,
        spec.preconditioner.as_deref(),
        spec.tolerance,
        spec.max_iterations,
        spec.restart,
    )
    .map_err(|e| at.error("solver", e.to_string()))?;
    let (options, keys) =
        solve_options(spec, solver).map_err(|e| at.error("solver", e.to_string()))?;
    Ok((solver, options, keys))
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
        options.amg_matrix = m.parse::<AmgMatrix>()?;
        given.push("solver.amg_matrix");
    }
    if let Some(f) = raw.deviatoric.as_deref() {
        options.deviatoric = f.parse::<DeviatoricForm>()?;
        given.push("solver.deviatoric");
    }
    options.check(solver, &given)?;
    Ok((options, given))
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
        TensorSpec::File(_) | TensorSpec::Grid(_) => Err(
            "a region tensor must be a matrix or { eigenvalues, angle(s) }, not \"file\" or a grid"
                .into(),
        ),
    }
}

/// `"x > 0.5 and y <= 0.3"` as a product of Heaviside steps (1/2 on the boundary of a region).
pub(super) fn indicator(condition: &str) -> std::result::Result<String, String> {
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

/// For a case with a point file: the parts `[boundary]` names if any is not a box face (the
/// file's `boundary` column names them; checked when the file is read), else `None` (box
/// faces, as without a file).
pub(super) fn point_file_parts(at: &Parsing, spec: &BoundarySpec) -> Option<Result<Vec<String>>> {
    let face = |k: &String| crate::cloud::is_face_name(at.d, k);
    if spec.parts.keys().all(face) {
        return None;
    }
    let keys: Vec<String> = spec.parts.keys().cloned().collect();
    Some(match keys.len() <= crate::domain::MAX_PARTS {
        true => Ok(keys),
        false => Err(at.error(
            "boundary",
            format!(
                "at most {} boundary parts, got {}",
                crate::domain::MAX_PARTS,
                keys.len()
            ),
        )),
    })
}

/// The `[boundary]` table: one condition per face of the box, or per part of a shaped domain
/// (`names`), Dirichlet where not given.
fn boundary_conditions(
    d: usize,
    spec: &BoundarySpec,
    names: Option<&[String]>,
    has_exact: bool,
    formula: &dyn Fn(String, &str) -> Result<Expr>,
) -> std::result::Result<crate::problem::BoundaryConditions, (String, String)> {
    let faces: Vec<String> = (0..2 * d)
        .map(|b| crate::cloud::face_name(b).to_string())
        .collect();
    let known = names.unwrap_or(&faces);
    if let Some(unknown) = spec.parts.keys().find(|k| !known.contains(k)) {
        let what = match names {
            Some(_) => "the domain has no part".to_string(),
            None => format!("a {d}D box has no face"),
        };
        return Err((
            format!("boundary.{unknown}"),
            format!("{what} `{unknown}` (its boundary: {})", known.join(", ")),
        ));
    }
    let mut conditions = Vec::new();
    for name in known {
        let key = format!("boundary.{name}");
        conditions.push(face_condition(
            &key,
            spec.parts.get(name),
            has_exact,
            formula,
        )?);
    }
    let bc = match names {
        Some(n) => {
            crate::problem::BoundaryConditions::named(n.iter().cloned().zip(conditions).collect())
        }
        None => crate::problem::BoundaryConditions::new(conditions),
    };
    bc.validate(has_exact).map_err(|e| match e {
        Error::InvalidParameter { name, message } => (name, message),
        other => ("boundary".into(), other.to_string()),
    })?;
    Ok(bc)
}

/// The condition `f` of the part at `key` (Dirichlet if not given).
fn face_condition(
    key: &str,
    f: Option<&FaceSpec>,
    has_exact: bool,
    formula: &dyn Fn(String, &str) -> Result<Expr>,
) -> std::result::Result<crate::problem::FaceCondition, (String, String)> {
    use crate::problem::FaceCondition;
    let key = key.to_string();
    let parse = |what: &str, src: &str| {
        formula(format!("{key}.{what}"), src).map_err(|e| (key.clone(), e.to_string()))
    };
    Ok(match f {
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
    })
}

/// $R\,\mathrm{diag}(\lambda)\,R^T$: 2D $R$ = rotation by `angle` degrees; 3D
/// $R = R_z(\alpha) R_y(\beta) R_x(\gamma)$ with `angles = [alpha, beta, gamma]` degrees.
pub(super) fn eigen_tensor(d: usize, e: &EigenSpec) -> std::result::Result<Vec<Vec<f64>>, String> {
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
    let rot = rotation(d, e.angle, e.angles.as_deref())?;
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

/// The rotation of `angle` (2D, degrees) or `angles = [z, y, x]` (3D: $R_z R_y R_x$).
pub(super) fn rotation(
    d: usize,
    angle: Option<f64>,
    angles: Option<&[f64]>,
) -> std::result::Result<Vec<Vec<f64>>, String> {
    Ok(match d {
        1 => vec![vec![1.0]],
        2 => {
            if angles.is_some() {
                return Err("2D takes `angle` (degrees), not `angles`".into());
            }
            let (s, c) = angle.unwrap_or(0.0).to_radians().sin_cos();
            vec![vec![c, -s], vec![s, c]]
        }
        _ => {
            if angle.is_some() {
                return Err("3D takes `angles = [z, y, x]` (degrees), not `angle`".into());
            }
            let a = angles.map_or_else(|| vec![0.0; 3], <[f64]>::to_vec);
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
    })
}

/// `[[problem.well]]`: each a point or a segment in the case's dimension, a finite rate, a
/// positive radius; names default to `well1`, `well2`, ...
pub(super) fn wells(
    at: &Parsing,
    wells: &[super::spec::WellSpec],
) -> Result<Vec<super::spec::WellSpec>> {
    let d = at.d;
    let mut out = Vec::new();
    for (k, w) in wells.iter().enumerate() {
        let key = format!("problem.well[{k}]");
        let points: Vec<&Vec<f64>> = [&w.at, &w.from, &w.to].into_iter().flatten().collect();
        let shape_ok = matches!(
            (&w.at, &w.from, &w.to),
            (Some(_), None, None) | (None, Some(_), Some(_))
        );
        if !shape_ok {
            return Err(at.error(
                &key,
                "give `at = [...]` (a point source) or `from` and `to` (a line source), not both",
            ));
        }
        if let Some(p) = points
            .iter()
            .find(|p| p.len() != d || p.iter().any(|v| !v.is_finite()))
        {
            return Err(at.error(&key, format!("{p:?} is not a point of the {d}D domain")));
        }
        if w.from.is_some() && w.from == w.to {
            return Err(at.error(
                &key,
                "`from` and `to` are the same point: give `at` for a point source",
            ));
        }
        if !w.rate.is_finite() {
            return Err(at.error(
                &format!("{key}.rate"),
                format!("must be a finite number, got {}", w.rate),
            ));
        }
        if !(w.radius.is_finite() && w.radius > 0.0) {
            return Err(at.error(
                &format!("{key}.radius"),
                format!("must be positive, got {}", w.radius),
            ));
        }
        let mut w = w.clone();
        w.name.get_or_insert_with(|| format!("well{}", k + 1));
        out.push(w);
    }
    Ok(out)
}
