//! `anisph._anisph`: the compiled half of the Python module `anisph`.
//!
//! Everything a Python call does goes through `Plan`: a validated case (the TOML the Python
//! layer writes from its keyword arguments, or a case file), with particles and per-particle
//! values given as arrays. Its methods run the library's one pipeline (cloud → discretisation
//! → the solve plan → fields) on a thread of their own with the GIL released, and return
//! plain arrays in the caller's particle order; `python/anisph/` turns them into numpy and
//! scipy objects. Long calls watch for Ctrl-C (`run`).

use anisph::analysis::{monotone, study, with_discretisation, LevelResult, Setup};
use anisph::io::csv::PointArrays;
use anisph::io::fields::PointData;
use anisph::io::{output, Case, InDimension, ParticleValues};
use numpy::{PyArray1, PyReadonlyArray1};
use pyo3::exceptions::{PyKeyboardInterrupt, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::sync::{Arc, Mutex};

pyo3::create_exception!(
    _anisph,
    InputError,
    PyValueError,
    "Bad input: a case, an array or a parameter that cannot be solved as given (the command-line tool's exit code 2)."
);
pyo3::create_exception!(
    _anisph,
    SolverError,
    PyRuntimeError,
    "A numerical failure: the solver did not converge or broke down (`iterations` and `residual` where known)."
);

/// The Python exception for a library error, with the command-line tool's message.
fn py_error(py: Python<'_>, e: anisph::Error) -> PyErr {
    let message = e.to_string();
    let (iterations, residual) = match &e {
        anisph::Error::Interrupted => return PyKeyboardInterrupt::new_err(message),
        anisph::Error::NoConvergence {
            iterations,
            residual,
        } => (Some(*iterations), Some(*residual)),
        e if e.is_input_error() => return InputError::new_err(message),
        _ => (None, None),
    };
    let err = SolverError::new_err(message);
    let value = err.value(py);
    // a fresh exception object takes attributes
    let _ = value.setattr("iterations", iterations);
    let _ = value.setattr("residual", residual);
    err
}

/// The thread pool of [`set_threads`]; `None`: rayon's global pool (all cores).
static POOL: Mutex<Option<Arc<rayon::ThreadPool>>> = Mutex::new(None);

/// Sets the number of threads anisph's calls use (default: one per core).
#[pyfunction]
fn set_threads(threads: usize) -> PyResult<()> {
    if threads == 0 {
        return Err(InputError::new_err("threads must be at least 1"));
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
    *POOL.lock().unwrap_or_else(|p| p.into_inner()) = Some(Arc::new(pool));
    Ok(())
}

/// The number of threads anisph's calls use.
#[pyfunction]
fn threads() -> usize {
    match &*POOL.lock().unwrap_or_else(|p| p.into_inner()) {
        Some(p) => p.current_num_threads(),
        None => rayon::current_num_threads(),
    }
}

/// Runs `work` on a thread of its own with the GIL released, so other Python threads run
/// meanwhile; the calling thread checks for signals every 50 ms and, on Ctrl-C, asks the work
/// to stop ([`anisph::request_interrupt`]: at its next Krylov iteration or stage) and raises
/// `KeyboardInterrupt` once it has. A panic becomes a `RuntimeError`, never a
/// `PanicException`.
fn run<T: Send>(py: Python<'_>, work: impl FnOnce() -> anisph::Result<T> + Send) -> PyResult<T> {
    let pool = POOL.lock().unwrap_or_else(|p| p.into_inner()).clone();
    anisph::clear_interrupt();
    let mut interrupted: Option<PyErr> = None;
    let outcome = py.detach(|| {
        std::thread::scope(|scope| {
            let (done, wait) = std::sync::mpsc::channel::<()>();
            let worker = scope.spawn(move || {
                let out = match &pool {
                    Some(p) => p.install(work),
                    None => work(),
                };
                let _ = done.send(());
                out
            });
            while let Err(std::sync::mpsc::RecvTimeoutError::Timeout) =
                wait.recv_timeout(std::time::Duration::from_millis(50))
            {
                if interrupted.is_none() {
                    if let Err(e) = Python::attach(|py| py.check_signals()) {
                        anisph::request_interrupt();
                        interrupted = Some(e);
                    }
                }
            }
            worker.join()
        })
    });
    anisph::clear_interrupt();
    if let Some(e) = interrupted {
        return Err(e);
    }
    match outcome {
        Ok(result) => result.map_err(|e| py_error(py, e)),
        Err(panic) => {
            let what = panic
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_default();
            Err(PyRuntimeError::new_err(format!(
                "internal error in anisph (please report it): {what}"
            )))
        }
    }
}

/// A validated case with its particles and values: what every call of the Python layer runs.
#[pyclass(frozen, module = "anisph._anisph")]
struct Plan {
    case: Case,
}

/// A flat float64 array from a dict entry, if present.
fn floats(d: &Bound<'_, PyDict>, key: &str) -> PyResult<Option<Vec<f64>>> {
    match d.get_item(key)? {
        Some(v) if !v.is_none() => {
            let a: PyReadonlyArray1<'_, f64> = v.extract().map_err(|_| {
                InputError::new_err(format!("`{key}`: expected a flat float64 array"))
            })?;
            Ok(Some(a.as_slice()?.to_vec()))
        }
        _ => Ok(None),
    }
}

/// A list of strings from a dict entry, if present.
fn strings(d: &Bound<'_, PyDict>, key: &str) -> PyResult<Option<Vec<String>>> {
    match d.get_item(key)? {
        Some(v) if !v.is_none() => {
            Ok(Some(v.extract().map_err(|_| {
                InputError::new_err(format!("`{key}`: expected a list of strings"))
            })?))
        }
        _ => Ok(None),
    }
}

#[pymethods]
impl Plan {
    /// The case `text` (TOML, as a case file; `name` locates it in messages and relative paths
    /// against it), with `points` (a dict: `dimension`, `points`, optional `volumes`, `kinds`,
    /// `boundary`, `normals`, `areas`; flat arrays) for a case whose `particles.file` they
    /// stand for, and `values` (`tensors`, `source`, `dirichlet`: flat arrays per particle).
    #[new]
    #[pyo3(signature = (text, name, points = None, values = None))]
    fn new(
        text: &str,
        name: &str,
        points: Option<Bound<'_, PyDict>>,
        values: Option<Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let py_err = |e: anisph::Error| InputError::new_err(e.to_string());
        let mut case = Case::from_toml(text, name).map_err(py_err)?;
        if let Some(p) = points {
            let dimension: usize = p
                .get_item("dimension")?
                .ok_or_else(|| InputError::new_err("points: no `dimension`"))?
                .extract()?;
            let arrays = PointArrays {
                dimension,
                positions: floats(&p, "points")?.unwrap_or_default(),
                volumes: floats(&p, "volumes")?,
                kinds: strings(&p, "kinds")?,
                boundary: strings(&p, "boundary")?,
                normals: floats(&p, "normals")?,
                areas: floats(&p, "areas")?,
            };
            case = case.with_points(arrays).map_err(py_err)?;
        }
        if let Some(v) = values {
            let values = ParticleValues {
                tensors: floats(&v, "tensors")?,
                source: floats(&v, "source")?,
                dirichlet: floats(&v, "dirichlet")?,
            };
            case = case.with_values(values).map_err(py_err)?;
        }
        Ok(Self { case })
    }

    /// What the case is: dimension, n, levels, scheme, kernel, gradient, kappa, solver,
    /// boundary, tensor, and whether it reads a point file.
    fn describe<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let c = &self.case;
        let d = PyDict::new(py);
        d.set_item("dimension", c.dimension)?;
        d.set_item("n", c.n)?;
        d.set_item("levels", c.levels.clone())?;
        d.set_item("scheme", c.scheme.to_string())?;
        d.set_item("kernel", c.kernel.to_string())?;
        d.set_item("gradient", c.gradient.name())?;
        d.set_item("kappa", c.kappa)?;
        d.set_item("solver", c.solver.label())?;
        d.set_item("boundary", c.boundary_label())?;
        d.set_item("tensor", c.tensor_label())?;
        d.set_item("points", c.points.is_some())?;
        Ok(d)
    }

    /// The particles at the case's `n` (generated and given their kinds, nothing more): their fields (`points`, `volume`, `kind`, `faces`,
    /// `normal`, `boundary`) and part names, in the caller's order.
    fn cloud<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let n = self.case.n;
        let data = run(py, || self.case.in_dimension(CloudTask { n })?)?;
        fields_dict(py, data)
    }

    /// The assembled system at the case's `n` (the whole one, or its spherical part):
    /// `indptr`, `indices`, `data`, `rhs`, `rows` (the particle of each unknown, in the
    /// caller's numbering) and `particles`.
    fn system<'py>(&self, py: Python<'py>, spherical: bool) -> PyResult<Bound<'py, PyDict>> {
        let n = self.case.n;
        let s = run(py, || {
            self.case.in_dimension(SystemTask { n, spherical })?
        })?;
        let d = PyDict::new(py);
        d.set_item("indptr", PyArray1::from_vec(py, s.indptr))?;
        d.set_item("indices", PyArray1::from_vec(py, s.indices))?;
        d.set_item("data", PyArray1::from_vec(py, s.values))?;
        d.set_item("rhs", PyArray1::from_vec(py, s.rhs))?;
        d.set_item("rows", PyArray1::from_vec(py, s.rows))?;
        d.set_item("columns", s.columns)?;
        d.set_item("particles", s.particles)?;
        Ok(d)
    }

    /// One solve at the case's `n`: the level's report as JSON (`anisph solve`'s numbers) and
    /// the output fields of `anisph solve` (`p`, `u`, ...), in the caller's order.
    fn solve<'py>(&self, py: Python<'py>) -> PyResult<(String, Bound<'py, PyDict>)> {
        let n = self.case.n;
        let (level, data) = run(py, || self.case.in_dimension(SolveTask { n })?)?;
        let json =
            serde_json::to_string(&level).map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
        Ok((json, fields_dict(py, data)?))
    }

    /// The convergence study over the case's levels: `anisph study CASE --json`.
    fn study(&self, py: Python<'_>) -> PyResult<String> {
        let case = &self.case;
        let report = run(py, || {
            let levels = case.in_dimension(StudyTask {
                levels: &case.levels,
            })??;
            Ok(case.study_report(levels))
        })?;
        to_json(&report)
    }

    /// The monotonicity report at the case's `n`: `anisph monotone --json`.
    fn monotone(&self, py: Python<'_>) -> PyResult<String> {
        let n = self.case.n;
        let report = run(py, || self.case.in_dimension(MonotoneTask { n })?)?;
        to_json(&report)
    }
}

fn to_json(value: &impl serde::Serialize) -> PyResult<String> {
    serde_json::to_string(value).map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

/// Fields as a dict of flat arrays (`points`: 3 per particle), integers as int64, plus
/// `components` (per field) and `part_names`.
fn fields_dict(py: Python<'_>, data: PointData) -> PyResult<Bound<'_, PyDict>> {
    let d = PyDict::new(py);
    let points: Vec<f64> = data.points.iter().flatten().copied().collect();
    d.set_item("points", PyArray1::from_vec(py, points))?;
    let components = PyDict::new(py);
    for f in data.fields {
        components.set_item(&f.name, f.components)?;
        match f.integer {
            true => {
                let v: Vec<i64> = f.values.iter().map(|&x| x as i64).collect();
                d.set_item(&f.name, PyArray1::from_vec(py, v))?
            }
            false => d.set_item(&f.name, PyArray1::from_vec(py, f.values))?,
        }
    }
    d.set_item("components", components)?;
    d.set_item("part_names", data.part_names)?;
    Ok(d)
}

/// Maps internal particle `k` to the caller's numbering.
fn caller_index(order: Option<&[u32]>, k: usize) -> i64 {
    order.map_or(k, |o| o[k] as usize) as i64
}

struct CloudTask {
    n: usize,
}

impl InDimension for CloudTask {
    type Output = anisph::Result<PointData>;
    fn run<const D: usize>(self, setup: Setup<D>) -> Self::Output {
        let order = setup.input_order.as_deref();
        let cloud = anisph::analysis::particles(&setup, self.n).map_err(|e| match order {
            Some(o) => e.renumber_particle(o),
            None => e,
        })?;
        let mut data = output::cloud_fields(&cloud);
        if let Some(order) = order {
            data.restore_order(order);
        }
        Ok(data)
    }
}

struct System {
    indptr: Vec<i64>,
    indices: Vec<i64>,
    values: Vec<f64>,
    rhs: Vec<f64>,
    rows: Vec<i64>,
    columns: usize,
    particles: usize,
}

struct SystemTask {
    n: usize,
    spherical: bool,
}

impl InDimension for SystemTask {
    type Output = anisph::Result<System>;
    fn run<const D: usize>(self, setup: Setup<D>) -> Self::Output {
        use anisph::assembly::assemble;
        use anisph::scheme::SphericalPart;
        let order = setup.input_order.as_deref().map(|o| &o[..]);
        with_discretisation(&setup, self.n, |d| {
            let tolerance = d.compatibility_tolerance;
            let system = match self.spherical {
                true => assemble(
                    &SphericalPart(d.scheme),
                    d.ctx,
                    d.cloud,
                    d.problem,
                    tolerance,
                )?,
                false => assemble(&d.scheme, d.ctx, d.cloud, d.problem, tolerance)?,
            };
            let rows = system.unknowns.iter().map(|&k| caller_index(order, k));
            let columns = system.matrix.ncols();
            let (indptr, indices, values) = system.matrix.into_parts();
            Ok(System {
                indptr: indptr.into_iter().map(|x| x as i64).collect(),
                indices: indices.into_iter().map(i64::from).collect(),
                values,
                rhs: system.rhs,
                rows: rows.collect(),
                columns,
                particles: d.cloud.len(),
            })
        })
    }
}

struct SolveTask {
    n: usize,
}

impl InDimension for SolveTask {
    type Output = anisph::Result<(LevelResult, PointData)>;
    fn run<const D: usize>(self, setup: Setup<D>) -> Self::Output {
        let t0 = std::time::Instant::now();
        let (level, mut data) = with_discretisation(&setup, self.n, |d| {
            let (level, solution) = anisph::analysis::solve_discretisation(
                d,
                setup.solver,
                setup.solve_options,
                self.n,
                t0,
            )?;
            Ok((level, output::solution_fields(d, &solution, None)))
        })?;
        if let Some(order) = &setup.input_order {
            data.restore_order(order);
        }
        Ok((level, data))
    }
}

struct StudyTask<'a> {
    levels: &'a [usize],
}

impl InDimension for StudyTask<'_> {
    type Output = anisph::Result<Vec<LevelResult>>;
    fn run<const D: usize>(self, setup: Setup<D>) -> Self::Output {
        study::run_levels(&setup, self.levels, |_| {})
    }
}

struct MonotoneTask {
    n: usize,
}

impl InDimension for MonotoneTask {
    type Output = anisph::Result<monotone::MonotoneReport>;
    fn run<const D: usize>(self, setup: Setup<D>) -> Self::Output {
        let params = monotone::MonotoneParams::default();
        let mut report = with_discretisation(&setup, self.n, |d| monotone::analyse(d, &params))?;
        if let Some(order) = &setup.input_order {
            report.worst_positive_particle =
                report.worst_positive_particle.map(|k| order[k] as usize);
        }
        Ok(report)
    }
}

/// The schemes: (name, summary, is the default).
#[pyfunction]
fn schemes() -> Vec<(String, String, bool)> {
    use anisph::scheme::SchemeKind;
    SchemeKind::ALL
        .iter()
        .map(|k| {
            (
                k.name().to_string(),
                k.summary().to_string(),
                *k == SchemeKind::default(),
            )
        })
        .collect()
}

/// The kernels' names (the first is the default).
#[pyfunction]
fn kernels() -> Vec<String> {
    let mut all: Vec<_> = anisph::kernel::KernelKind::ALL.to_vec();
    all.sort_by_key(|k| *k != anisph::kernel::KernelKind::default());
    all.iter().map(|k| k.to_string()).collect()
}

/// The compiled module.
#[pymodule]
fn _anisph(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("InputError", m.py().get_type::<InputError>())?;
    m.add("SolverError", m.py().get_type::<SolverError>())?;
    m.add_class::<Plan>()?;
    m.add_function(wrap_pyfunction!(schemes, m)?)?;
    m.add_function(wrap_pyfunction!(kernels, m)?)?;
    m.add_function(wrap_pyfunction!(set_threads, m)?)?;
    m.add_function(wrap_pyfunction!(threads, m)?)?;
    Ok(())
}
