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
use crate::problem::{expr::Expr, Problem, ScalarField};
use crate::scheme::SchemeKind;
use std::path::Path;

mod domain;
mod grid;
mod sections;
mod spec;
mod values;

/// What `anisph solve` writes.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct OutputOptions {
    /// Output folder (the case's `directory`, relative to the case file), if the case names one.
    pub directory: Option<std::path::PathBuf>,
    /// Write `<case>.vtu`, in this format.
    pub vtu: Option<crate::io::vtk::VtuFormat>,
    /// Write `<case>.csv`: always (`Some(true)`), never (`Some(false)`), or up to
    /// [`OutputOptions::CSV_AUTO_LIMIT`] particles (`None`, the default).
    pub csv: Option<bool>,
    /// Write the system as MatrixMarket.
    pub matrix: bool,
}

impl OutputOptions {
    /// Above this many particles the CSV is written only when `[output] csv = true`: at
    /// $10^6$ it is hundreds of MB that take longer to write than the solve.
    pub const CSV_AUTO_LIMIT: usize = 200_000;

    /// Whether the CSV is written for `particles`.
    pub fn writes_csv(&self, particles: usize) -> bool {
        self.csv.unwrap_or(particles <= Self::CSV_AUTO_LIMIT)
    }
}

/// Work on a case's [`Setup`] in the dimension the case file names (see
/// [`Case::in_dimension`]; a closure cannot be generic over `D`, a trait method can).
pub trait InDimension {
    /// What the work returns (its own `Result`, if it can fail).
    type Output;
    /// Does the work in dimension `D`.
    fn run<const D: usize>(self, setup: Setup<D>) -> Self::Output;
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
    /// `deviatoric` was given (case key or flag), not defaulted.
    deviatoric_given: bool,
    /// $\kappa$.
    pub kappa: f64,
    /// The distribution.
    pub distribution: Distribution,
    /// `particles.spacing`: a graded cloud's relative spacing (`None`: uniform spacing).
    pub grading: Option<std::sync::Arc<crate::cloud::Grading>>,
    /// A point file to read instead of generating a lattice (path resolved against the case).
    pub points: Option<std::path::PathBuf>,
    /// How the particles of the point file are numbered for the solve (outputs keep the
    /// file's order).
    pub order: crate::cloud::ParticleOrder,
    /// `[particles] incomplete_support = "allow"`: interior particles with a cut kernel support
    /// are what the user means (a free surface), not an unmarked boundary.
    pub allow_incomplete_support: bool,
    /// Outputs of `anisph solve`.
    pub output: OutputOptions,
    tensor_from_file: bool,
    /// `tensor = { grid = ... }`.
    grid: Option<grid::GridInput>,
    /// `[[problem.well]]`, checked.
    wells: Vec<spec::WellSpec>,
    shaped: Option<domain::DomainDesc>,
    min: Vec<f64>,
    max: Vec<f64>,
    exact: Option<Expr>,
    source_expr: Option<Expr>,
    dirichlet_expr: Option<Expr>,
    tensor: Vec<Vec<Expr>>,
    tensor_text: Vec<Vec<String>>,
    boundary: crate::problem::BoundaryConditions,
    /// The parts `[boundary]` names (box faces or part names).
    boundary_keys: Vec<String>,
    compatibility_tolerance: f64,
    random: Option<RandomMedium>,
    regions: usize,
    /// Particles given as arrays ([`Case::with_points`]) instead of read from `points`.
    given_points: Option<std::sync::Arc<super::csv::PointArrays>>,
    /// Per-particle data given as arrays ([`Case::with_values`]).
    values: ParticleValues,
}

/// A checked `[[problem.well]]` in dimension `D`.
fn well<const D: usize>(w: &spec::WellSpec) -> crate::problem::Well<D> {
    let point = |p: &Vec<f64>| std::array::from_fn(|k| p[k]);
    let shape = match (&w.at, &w.from, &w.to) {
        (Some(a), _, _) => crate::problem::WellShape::Point(point(a)),
        (_, Some(a), Some(b)) => crate::problem::WellShape::Segment(point(a), point(b)),
        _ => unreachable!("sections::wells checks the shape"),
    };
    crate::problem::Well {
        name: w.name.clone().unwrap_or_default(),
        shape,
        rate: w.rate,
        radius: w.radius,
    }
}

/// Per-particle data given as arrays, in the order of the particles as given (a point
/// cloud's rows, or a generated lattice's particles); each replaces the case's formula.
#[derive(Clone, Debug, Default)]
pub struct ParticleValues {
    /// $M$ at each particle, row-major, $D^2$ entries per particle.
    pub tensors: Option<Vec<f64>>,
    /// $g$ at each particle.
    pub source: Option<Vec<f64>>,
    /// $p_D$ at each particle (read at the Dirichlet particles).
    pub dirichlet: Option<Vec<f64>>,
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

    /// The deviatoric form the user asked for (`[solver] deviatoric` or `--deviatoric`), if any.
    pub fn deviatoric_given(&self) -> Option<crate::solve::DeviatoricForm> {
        self.deviatoric_given
            .then_some(self.solve_options.deviatoric)
    }

    /// Sets how the deviatoric part is applied (`--deviatoric`).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming `--deviatoric` where the solver would ignore it.
    pub fn set_deviatoric(&mut self, form: crate::solve::DeviatoricForm) -> Result<()> {
        self.solve_options.check(self.solver, &["--deviatoric"])?;
        self.solve_options.deviatoric = form;
        self.deviatoric_given = true;
        Ok(())
    }

    /// The particles of a case whose `particles.file` is given as arrays, not read from it
    /// (the Python module's `Cloud.from_arrays`); checked as a point file is when set up.
    ///
    /// # Errors
    /// [`Error::Config`] if the case reads no point file or the dimensions differ.
    pub fn with_points(mut self, points: super::csv::PointArrays) -> Result<Self> {
        if self.points.is_none() || points.dimension != self.dimension {
            return Err(Error::config(
                format!("{}: particles.file", self.source),
                format!(
                    "given {}D particles for a {}D case that {} a point file",
                    points.dimension,
                    self.dimension,
                    if self.points.is_some() {
                        "reads"
                    } else {
                        "does not read"
                    }
                ),
            ));
        }
        self.given_points = Some(std::sync::Arc::new(points));
        Ok(self)
    }

    /// Per-particle tensors, sources or Dirichlet values in place of the case's formulas
    /// (validated, and their lengths checked, when set up at the case's `n`).
    ///
    /// # Errors
    /// [`Error::Config`] at `problem.tensor` for tensors given with an `exact` solution (its
    /// source and velocity are derived from the tensor's formulas).
    pub fn with_values(mut self, values: ParticleValues) -> Result<Self> {
        if values.tensors.is_some() && self.exact.is_some() {
            return Err(Error::config(
                format!("{}: problem.tensor", self.source),
                "per-particle tensors cannot go with an `exact` solution (its source and velocity are derived from the tensor's formulas): give the tensor as formulas, or the source instead of `exact`",
            ));
        }
        if values.tensors.is_some() {
            let d = self.dimension;
            self.tensor_text = vec![vec!["per-particle".to_string(); d]; d];
        }
        self.values = values;
        Ok(self)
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
        let raw = sections::read_tables(text, source)?;
        let d = raw.dimension;
        let at = sections::Parsing { source, d };
        sections::domain(&at, d, &raw.domain)?;
        let shaped = domain::read(&at, &raw.domain)?;
        if shaped.is_some() && raw.particles.file.is_some() {
            return Err(at.error(
                "particles.file",
                "a point file brings its own particles; [[domain.part]] shapes generate them (give [domain] min and max, or no file)",
            ));
        }
        let p = &raw.particles;
        let (levels, distribution) = sections::particles(&at, p)?;
        let allow_incomplete_support = sections::incomplete_support(&at, p)?;
        let grading = sections::grading(&at, p)?.map(std::sync::Arc::new);
        let data = sections::scalar_data(&at, &raw.problem)?;
        let base = Path::new(source).parent().unwrap_or(Path::new(""));
        let points = p.file.as_ref().map(|f| base.join(f));
        let has_exact = data.exact.is_some();
        let mut tensor = sections::tensor(&at, &raw.problem.tensor, points.is_some(), has_exact)?;
        let (min, max) = shaped.as_ref().map_or_else(
            || {
                let box_of = |b: &Option<Vec<f64>>| b.clone().unwrap_or_default();
                (box_of(&raw.domain.min), box_of(&raw.domain.max))
            },
            |g| (g.min.clone(), g.max.clone()),
        );
        let grid = match &raw.problem.tensor {
            spec::TensorSpec::Grid(g) => Some(grid::read(&at, g, base, (&min, &max))?),
            _ => None,
        };
        let regions = sections::regions(&at, &raw.problem, &mut tensor)?;
        let random = sections::random_medium(&at, raw.problem.random.as_ref(), has_exact)?;
        let wells = sections::wells(&at, &raw.problem.well)?;
        if has_exact && !wells.is_empty() {
            return Err(at.error(
                "problem.well",
                "wells add to the source: give `source` (and `dirichlet`), not `exact`",
            ));
        }
        // a point file's parts are known when it is read: here, the parts `[boundary]` names
        let file_parts = points
            .as_ref()
            .and_then(|_| sections::point_file_parts(&at, &raw.boundary))
            .transpose()?;
        let (boundary, compatibility_tolerance) = sections::boundary(
            &at,
            &raw.boundary,
            shaped
                .as_ref()
                .map(|g| &g.names[..])
                .or(file_parts.as_deref()),
            has_exact,
        )?;
        let (solver, mut solve_options, solve_keys) = sections::solver(&at, &raw.solver)?;
        solve_options.limiter = raw.scheme.limiter;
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
            deviatoric_given: solve_keys.contains(&"solver.deviatoric"),
            solve_keys,
            kappa: p.kappa,
            distribution,
            grading,
            points,
            order: p.order.unwrap_or_default(),
            allow_incomplete_support,
            output: OutputOptions {
                vtu: sections::vtu_format(&at, &raw.output)?,
                directory: raw.output.directory.map(|d| base.join(d)),
                csv: raw.output.csv,
                matrix: raw.output.matrix,
            },
            tensor_from_file: tensor.from_file,
            grid,
            wells,
            min,
            max,
            shaped,
            exact: data.exact,
            source_expr: data.source,
            dirichlet_expr: data.dirichlet,
            tensor: tensor.formulas,
            tensor_text: tensor.texts,
            boundary,
            boundary_keys: raw.boundary.parts.keys().cloned().collect(),
            compatibility_tolerance,
            random,
            regions,
            given_points: None,
            values: ParticleValues::default(),
        };
        case.check_constant_tensor()?;
        Ok(case)
    }

    /// A constant tensor is validated at load time, so the error names the key.
    fn check_constant_tensor(&self) -> Result<()> {
        if self.tensor_from_file
            || self.grid.is_some()
            || !self.tensor.iter().flatten().all(Expr::is_constant)
        {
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

    /// Calls `task` with the set-up in the case's dimension: the one place where the run-time
    /// dimension becomes the const generic `D`.
    ///
    /// # Errors
    /// As [`Case::setup`]; `task`'s own errors are in its [`InDimension::Output`].
    pub fn in_dimension<T: InDimension>(&self, task: T) -> Result<T::Output> {
        Ok(match self.dimension {
            1 => task.run(self.setup::<1>()?),
            2 => task.run(self.setup::<2>()?),
            _ => task.run(self.setup::<3>()?),
        })
    }

    /// The run set-up in dimension `D`.
    ///
    /// # Panics
    /// If `D` is not the case's dimension (use [`Case::in_dimension`]).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for an invalid domain.
    pub fn setup<const D: usize>(&self) -> Result<Setup<D>> {
        assert_eq!(D, self.dimension, "Case::setup: wrong dimension");
        let mut file = match (&self.given_points, &self.points) {
            (Some(arrays), Some(path)) => Some(super::csv::points_from_arrays::<D>(
                arrays,
                &path.display().to_string(),
                self.kappa,
            )?),
            (None, Some(path)) => Some(super::csv::read_points::<D>(path, self.kappa)?),
            _ => None,
        };
        // values at a point cloud's particles are checked in their given order
        let given_values = file
            .as_ref()
            .map(|f| self.particle_values(true, || Ok(f.cloud.positions.clone())))
            .transpose()?;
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
            grading: self.grading.clone(),
            kappa: self.kappa,
            kernel: self.kernel,
            scheme: self.scheme,
            solver: self.solver,
            solve_options: self.solve_options,
            seibold: Default::default(),
            gradient: self.gradient,
            cloud: file.as_ref().map(|f| std::sync::Arc::new(f.cloud.clone())),
            input_order,
            geometry: self
                .shaped
                .as_ref()
                .map(|g| g.geometry::<D>().map(std::sync::Arc::new))
                .transpose()?,
            kinds_given: file.as_ref().is_some_and(|f| f.kinds_given),
            allow_incomplete_support: self.allow_incomplete_support,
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
        setup.problem.boundary = match &file {
            Some(f) => self.point_file_boundary(f)?,
            None => self.boundary.clone(),
        };
        if let Some(g) = &self.grid {
            setup.problem.mobility =
                crate::problem::TensorField::Grid(std::sync::Arc::new(g.field::<D>()?));
        }
        if let Some(r) = &self.random {
            let factor = r.field::<D>()?;
            setup.problem.mobility = crate::problem::TensorField::Lognormal {
                base: Box::new(setup.problem.mobility.clone()),
                factor: Box::new(factor),
            };
        }
        setup.problem.compatibility_tolerance = self.compatibility_tolerance;
        setup.problem.wells = self.wells.iter().map(well::<D>).collect();
        let values = match given_values {
            Some(v) => v,
            None => self.particle_values(false, || {
                Ok(crate::analysis::particles(&setup, self.n)?.positions)
            })?,
        };
        values.apply(
            &mut setup.problem,
            setup.input_order.as_deref().map(|o| &o[..]),
        );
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

    /// The conditions on a point file's boundary: the box faces' as parsed, or, for a file with
    /// a `boundary` column, one per part the file names (Dirichlet where `[boundary]` is
    /// silent).
    ///
    /// # Errors
    /// [`Error::Config`] at `boundary.<name>` for a name the file does not have, for box faces
    /// given to a file with parts, and for a flux part without the particles' normals.
    fn point_file_boundary<const D: usize>(
        &self,
        file: &super::csv::PointFile<D>,
    ) -> Result<crate::problem::BoundaryConditions> {
        use crate::problem::{BoundaryConditions, FaceCondition};
        let at = |key: &str| format!("{}: boundary.{key}", self.source);
        let faces = |b: &String| crate::cloud::is_face_name(D, b);
        let Some(surface) = &file.cloud.surface else {
            return match self.boundary_keys.iter().find(|k| !faces(k)) {
                Some(k) => Err(Error::config(
                    at(k),
                    format!("the point file has no `boundary` column naming its parts, so its boundary is the faces of its bounding box ({})", self.boundary.names().join(", ")),
                )),
                None => Ok(self.boundary.clone()),
            };
        };
        let parts = surface.names.join(", ");
        if let Some(k) = self
            .boundary_keys
            .iter()
            .find(|k| !surface.names.contains(k))
        {
            return Err(Error::config(
                at(k),
                format!("the point file has no boundary part `{k}` (its `boundary` column names: {parts})"),
            ));
        }
        let named = self.boundary.names();
        let conditions: Vec<(String, FaceCondition)> = (surface.names.iter())
            .map(|name| {
                let c = match named.iter().position(|n| n == name) {
                    Some(b) if self.boundary_keys.contains(name) => self.boundary.face(b).clone(),
                    _ => FaceCondition::Dirichlet(None),
                };
                (name.clone(), c)
            })
            .collect();
        if !file.normals_given {
            let flux = conditions
                .iter()
                .find(|(_, c)| !matches!(c, FaceCondition::Dirichlet(_)));
            if let Some((name, c)) = flux {
                return Err(Error::config(
                    at(name),
                    format!("a {} part needs the particles' outward normals: add the columns {} to the point file", c.name(), ["nx", "ny", "nz"][..D].join(", ")),
                ));
            }
        }
        Ok(BoundaryConditions::named(conditions))
    }

    /// How the particles are generated: the distribution, or the grading of a graded cloud.
    pub fn particles_label(&self) -> String {
        match &self.grading {
            Some(g) => g.to_string(),
            None => self.distribution.to_string(),
        }
    }

    /// The study report of this case (`anisph study CASE --json`) from its one row of levels.
    pub fn study_report(
        &self,
        levels: Vec<crate::analysis::LevelResult>,
    ) -> crate::analysis::study::StudyReport {
        let row = crate::analysis::study::StudyRow::new(
            self.tensor_label(),
            self.particles_label(),
            levels,
        );
        crate::analysis::study::StudyReport {
            scheme: self.scheme.to_string(),
            kernel: self.kernel.to_string(),
            kappa: self.kappa,
            h_definition: "smoothing length h = kappa * dx",
            parameters: serde_json::json!({ "case": self.source, "levels": self.levels, "solver": self.solver.label(), "boundary": self.boundary_label() }),
            rows: vec![row],
        }
    }

    /// The boundary conditions, e.g. `left dirichlet, right neumann, bottom robin, top dirichlet`.
    pub fn boundary_label(&self) -> String {
        let names = self.boundary.names();
        (0..names.len())
            .map(|b| format!("{} {}", names[b], self.boundary.face(b).name()))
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
        let mut label = match &self.grid {
            Some(g) => g.label(),
            None => format!("[{}]", rows.join(", ")),
        };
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

#[cfg(test)]
mod tests {
    use super::sections::eigen_tensor;
    use super::spec::EigenSpec;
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
