//! `anisph bench`: times every phase of the pipeline at given sizes, medians of repeated runs.

use anisph::analysis::deck;
use anisph::assembly::LinearSystem;
use anisph::assembly::{assemble, assemble_factored};
use anisph::cloud::{lattice, Distribution, ParticleCloud};
use anisph::geometry::Aabb;
use anisph::io::write_atomic;
use anisph::kernel::{Kernel, KernelKind};
use anisph::linalg::Amg;
use anisph::linalg::{
    CsrMatrix, KrylovMethod, KrylovParams, LinearOperator, LinearSolver, PrecondKind, SolverKind,
};
use anisph::neighbours::cell_grid;
use anisph::operators::SphOperators;
use anisph::problem::{Problem, SampledProblem};
use anisph::scheme::{SchemeContext, SchemeKind};
use anyhow::{Context, Result};
use indicatif::ProgressBar;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// Arguments of `anisph bench`.
#[derive(clap::Args)]
pub struct BenchArgs {
    /// Particle counts (approximate: n = N^(1/D) cells per side), comma separated.
    #[arg(long, value_delimiter = ',', default_value = "100000")]
    sizes: Vec<f64>,
    /// Dimensions, comma separated.
    #[arg(long, value_delimiter = ',', default_value = "2,3")]
    dims: Vec<usize>,
    /// Repetitions of every phase; the table shows medians.
    #[arg(long, default_value_t = 3)]
    repeat: usize,
    /// Relative residual of the solves.
    #[arg(long, default_value_t = 1e-8)]
    tolerance: f64,
    /// Write the results as JSON to FILE.
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// Write the particles and both assembled systems of every size to DIR.
    #[arg(long, value_name = "DIR")]
    export_matrix: Option<PathBuf>,
    /// Format of --export-matrix: `mtx` (points CSV, MatrixMarket) or `binary` (raw
    /// little-endian arrays, for 10^6 particles and more; the meta JSON names the files).
    #[arg(long, value_enum, default_value_t = ExportFormat::Mtx)]
    export_format: ExportFormat,
    /// Which full-scheme phases to run: `both` preconditioning strategies (AMG of the full
    /// matrix, and AMG of its spherical part), only `spherical` (the solver's default; skips
    /// the AMG of the full matrix, the memory hog in 3D), or `none` (two-point scheme only).
    /// The factored full scheme (assembly, GMRES + AMG of the spherical part, one product)
    /// runs with `both` and `spherical`.
    #[arg(long, value_enum, default_value_t = FullMode::Both)]
    full: FullMode,
    /// Skip the locality rows (the two-point system of a randomly numbered cloud, before and
    /// after Morton reordering).
    #[arg(long)]
    no_locality: bool,
    /// No progress line (it goes to stderr, and only when stderr is a terminal).
    #[arg(long, short)]
    quiet: bool,
}

/// The phase being timed, on a spinner line on stderr (drawn only when stderr is a terminal,
/// hidden with `--quiet`). The message changes between phases, never inside a timed one.
struct Progress {
    bar: ProgressBar,
}

impl Progress {
    fn new(quiet: bool) -> Self {
        Self {
            bar: super::spinner(quiet, "{prefix}: {msg}", Duration::from_secs(1)),
        }
    }

    /// The size now measured (`2D, N = 1e6`).
    fn size(&self, dimension: usize, size: f64) {
        self.bar.set_prefix(format!("{dimension}D, N = {size:.0e}"));
    }

    fn phase(&self, name: &str) {
        self.bar.set_message(name.to_string());
    }
}

impl Drop for Progress {
    /// Clears the line, on an error too (the error is printed after it).
    fn drop(&mut self) {
        self.bar.finish_and_clear();
    }
}

/// `--full`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum FullMode {
    Both,
    Spherical,
    None,
}

/// `--export-format`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum ExportFormat {
    Mtx,
    Binary,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn timed<T>(repeat: usize, mut f: impl FnMut() -> Result<T>) -> Result<(T, f64)> {
    let mut times = Vec::new();
    let mut last = None;
    for _ in 0..repeat.max(1) {
        // one result alive at a time (an AMG hierarchy at 10^7 unknowns is gigabytes)
        drop(last.take());
        let t = Instant::now();
        let out = f()?;
        times.push(t.elapsed().as_secs_f64());
        last = Some(out);
    }
    Ok((last.expect("at least one run"), median(times)))
}

/// A memory line of Linux's `/proc/self/status` (`VmHWM`, `VmRSS`, ...), bytes.
fn status_bytes(key: &str) -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s
        .lines()
        .find(|l| l.strip_prefix(key).is_some_and(|r| r.starts_with(':')))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// Peak resident memory of the process so far (Linux `VmHWM`), bytes.
fn peak_memory() -> Option<u64> {
    status_bytes("VmHWM")
}

/// Resident memory now (Linux `VmRSS`), bytes.
fn resident_memory() -> Option<u64> {
    status_bytes("VmRSS")
}

/// Runs `f` once and returns how far the resident memory rose above its level before `f`
/// (Linux: the peak is reset through `/proc/self/clear_refs`; `None` elsewhere).
fn memory_growth<T>(f: impl FnOnce() -> Result<T>) -> Result<(T, Option<u64>)> {
    let reset = std::fs::write("/proc/self/clear_refs", "5").is_ok();
    let base = resident_memory();
    let out = f()?;
    let growth = match (reset, base, peak_memory()) {
        (true, Some(b), Some(p)) => Some(p.saturating_sub(b)),
        _ => None,
    };
    Ok((out, growth))
}

/// Bytes of a CSR matrix: values (f64), column indices (u32), row pointers (usize).
fn matrix_bytes(a: &CsrMatrix) -> f64 {
    (a.nnz() * (8 + 4) + (a.nrows() + 1) * 8) as f64
}

/// Runs `f` `repeat` times: median set-up and solve times, the last run's iterations.
fn median_solve(
    repeat: usize,
    mut f: impl FnMut() -> Result<anisph::linalg::SolveInfo>,
) -> Result<SolveRow> {
    let (mut setups, mut solves, mut last) = (Vec::new(), Vec::new(), None);
    for _ in 0..repeat.max(1) {
        let info = f()?;
        setups.push(info.setup_seconds);
        solves.push(info.solve_seconds);
        last = Some(info);
    }
    let info = last.expect("at least one run");
    Ok(SolveRow {
        iterations: info.iterations,
        setup_seconds: median(setups),
        solve_seconds: median(solves),
        residual: info.residual,
    })
}

#[derive(serde::Serialize)]
struct SolveRow {
    iterations: usize,
    setup_seconds: f64,
    solve_seconds: f64,
    residual: f64,
}

/// SpMV and neighbour search on one numbering of the cloud.
#[derive(serde::Serialize)]
struct Locality {
    neighbours_seconds: f64,
    spmv_seconds: f64,
    spmv_gb_per_s: f64,
}

/// The two-point system of a randomly numbered cloud, as read, and after Morton reordering.
#[derive(serde::Serialize)]
struct LocalityRows {
    shuffled: Locality,
    morton: Locality,
    morton_order_seconds: f64,
}

/// Writing a solve's outputs for the bench cloud: a `.vtu` per encoding and the CSV.
#[derive(serde::Serialize)]
struct OutputRow {
    /// The fields written (those of a solve with an exact solution).
    fields: usize,
    /// `(format, seconds, bytes)`: binary compressed (the default), binary, base64
    /// compressed, ASCII, CSV.
    files: Vec<(String, f64, u64)>,
}

#[derive(serde::Serialize)]
struct BenchRow {
    dimension: usize,
    particles: usize,
    unknowns: usize,
    nnz_two_point: usize,
    nnz_full: Option<usize>,
    cloud_seconds: f64,
    neighbours_seconds: f64,
    operators_seconds: f64,
    assembly_two_point_seconds: f64,
    /// Resident-memory growth of one two-point assembly (the matrix included) / the matrix's
    /// bytes (values, column indices, row pointers); `None` where `/proc` cannot tell.
    assembly_two_point_memory_ratio: Option<f64>,
    assembly_full_seconds: Option<f64>,
    /// AMG on the full matrix (`--full both`), else on the two-point one.
    #[serde(flatten)]
    amg: AmgRow,
    solve_two_point: SolveRow,
    /// GMRES on the full matrix preconditioned by AMG of the full matrix (`--full both`).
    solve_full: Option<SolveRow>,
    /// GMRES on the full matrix preconditioned by AMG built on its spherical (two-point) part.
    solve_full_spherical_amg: Option<SolveRow>,
    /// The full scheme with its deviatoric part factored ([`anisph::assembly::FactoredSystem`]):
    /// assembly (the spherical part and the deviatoric part's Dirichlet columns), GMRES on the
    /// factored operator with the AMG of the spherical part, and one product.
    assembly_full_factored_seconds: Option<f64>,
    solve_full_factored: Option<SolveRow>,
    factored_product_seconds: Option<f64>,
    /// hypre's GMRES(50) + BoomerAMG (defaults, one MPI rank) on the same two systems, when
    /// built with the `hypre` feature.
    #[serde(skip_serializing_if = "Option::is_none")]
    hypre_two_point: Option<SolveRow>,
    #[serde(skip_serializing_if = "Option::is_none")]
    hypre_full: Option<SolveRow>,
    /// SpMV of the full matrix, or of the two-point one with `--full none`.
    spmv_matrix: &'static str,
    spmv_seconds: f64,
    spmv_gb_per_s: f64,
    /// The in-process STREAM triad of this run ([`triad_gb_per_s`]).
    triad_gb_per_s: f64,
    /// `spmv_gb_per_s` / `triad_gb_per_s`.
    spmv_bandwidth_fraction: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    locality: Option<LocalityRows>,
    output: OutputRow,
    peak_memory_bytes: Option<u64>,
}

/// The AMG hierarchy of the bench matrix and its costs in units of one SpMV of that matrix
/// (ratios measured in one run, comparable across machines).
#[derive(serde::Serialize)]
struct AmgRow {
    amg_matrix: &'static str,
    /// Unknowns per level, finest first.
    amg_levels: Vec<usize>,
    amg_operator_complexity: f64,
    amg_grid_complexity: f64,
    amg_setup_seconds: f64,
    /// The set-up in SpMVs of the finest matrix.
    amg_setup_spmvs: f64,
    /// One V-cycle (the preconditioner applied once).
    amg_cycle_seconds: f64,
    amg_cycle_spmvs: f64,
    /// The bytes a V-cycle moves at least ([`anisph::linalg::Amg::cycle_bytes`]) / its time /
    /// the triad bandwidth.
    amg_cycle_bandwidth_fraction: f64,
    /// The unit: one SpMV of the finest matrix.
    amg_spmv_seconds: f64,
}

/// Builds the AMG of `a` (median of `repeat` set-ups), times one V-cycle and one SpMV of `a`.
fn amg_row(
    a: &CsrMatrix,
    matrix: &'static str,
    repeat: usize,
    triad_gb_per_s: f64,
    progress: &Progress,
) -> Result<AmgRow> {
    progress.phase(&format!("AMG set-up ({matrix})"));
    let (amg, setup) = timed(repeat, || Ok(Amg::new(a, &Default::default())?))?;
    progress.phase("V-cycle");
    let cycle = product_time(&Cycle(&amg, a.nrows()), repeat)?;
    let spmv = product_time(a, repeat)?;
    Ok(AmgRow {
        amg_matrix: matrix,
        amg_levels: amg.sizes(),
        amg_operator_complexity: amg.operator_complexity(),
        amg_grid_complexity: amg.grid_complexity(),
        amg_setup_seconds: setup,
        amg_setup_spmvs: setup / spmv,
        amg_cycle_seconds: cycle,
        amg_cycle_spmvs: cycle / spmv,
        amg_cycle_bandwidth_fraction: amg.cycle_bytes() / cycle / 1e9 / triad_gb_per_s,
        amg_spmv_seconds: spmv,
    })
}

/// One V-cycle of an AMG as a product, for [`product_time`].
struct Cycle<'a>(&'a Amg<'a>, usize);

impl LinearOperator for Cycle<'_> {
    fn nrows(&self) -> usize {
        self.1
    }
    fn apply_into(&self, x: &[f64], y: &mut [f64]) {
        anisph::linalg::Preconditioner::apply(self.0, x, y);
    }
}

/// Elements per array of [`triad_gb_per_s`]: 128 MiB each, far beyond any cache.
const TRIAD_LEN: usize = 1 << 24;

/// The STREAM triad $a = b + s\,c$ over three arrays of [`TRIAD_LEN`] doubles on the bench's
/// threads (rayon), in GB/s counting 24 bytes per element (STREAM's convention): the bandwidth
/// bound the SpMV and the V-cycle are measured against, in the same run. Median of `repeat`
/// timed runs of five passes.
fn triad_gb_per_s(repeat: usize) -> Result<f64> {
    use rayon::prelude::*;
    let (b, c) = (vec![1.0_f64; TRIAD_LEN], vec![2.0_f64; TRIAD_LEN]);
    let mut a = vec![0.0_f64; TRIAD_LEN];
    let passes = 5;
    let (_, t) = timed(repeat, || {
        // one contiguous share per thread, as OpenMP's static schedule in bench/stream.c
        let share = TRIAD_LEN.div_ceil(rayon::current_num_threads());
        for k in 0..passes {
            let s = 0.5 + k as f64;
            let chunks = a.par_chunks_mut(share).zip(b.par_chunks(share));
            chunks.zip(c.par_chunks(share)).for_each(|((a, b), c)| {
                for (a, (b, c)) in a.iter_mut().zip(b.iter().zip(c)) {
                    *a = b + s * c;
                }
            });
        }
        Ok(std::hint::black_box(a[TRIAD_LEN / 2]))
    })?;
    Ok(24.0 * TRIAD_LEN as f64 * passes as f64 / t / 1e9)
}

/// GMRES on `a` preconditioned by the AMG of `spherical` (strategy (b)); the AMG's set-up,
/// a copy of `spherical` included, is the report's set-up time.
fn spherical_amg_gmres(
    a: &dyn LinearOperator,
    spherical: &CsrMatrix,
    b: &[f64],
    params: &KrylovParams,
) -> Result<anisph::linalg::SolveInfo> {
    let t = Instant::now();
    let amg = Amg::new(spherical, &Default::default())?;
    let setup = t.elapsed().as_secs_f64();
    Ok(anisph::linalg::krylov_solve(KrylovMethod::Gmres, a, b, params, &amg, setup)?.1)
}

/// Median seconds of one product with `a` (10 products per timed run).
fn product_time(a: &dyn LinearOperator, repeat: usize) -> Result<f64> {
    let x: Vec<f64> = (0..a.nrows()).map(|i| 1.0 + (i % 3) as f64).collect();
    let mut y = vec![0.0; a.nrows()];
    let reps = 10;
    let (_, t) = timed(repeat, || {
        for _ in 0..reps {
            a.apply_into(&x, &mut y);
        }
        Ok(())
    })?;
    Ok(t / reps as f64)
}

/// Neighbour search and two-point SpMV on `cloud`, numbered as it is.
fn locality<const D: usize>(
    cloud: &ParticleCloud<D>,
    kernel: &KernelKind,
    repeat: usize,
    progress: &Progress,
) -> Result<Locality> {
    let radius = kernel.support() * cloud.smoothing_length;
    let (nl, nb_s) = timed(repeat, || Ok(cell_grid(&cloud.positions, radius)))?;
    let ops = SphOperators::new(cloud, &nl, kernel)?;
    let m = "1 + 0.5*sin(2*x + y)";
    let iso: [[&str; D]; D] =
        std::array::from_fn(|i| std::array::from_fn(|j| if i == j { m } else { "0" }));
    let problem = Problem::<D>::manufactured("x", &iso)?.sample(cloud)?;
    let ctx = SchemeContext::new(&ops, &problem.mobility)?;
    let sys = assemble(&SchemeKind::ClearyMonaghan, &ctx, cloud, &problem, 1e-2)?;
    progress.phase("SpMV");
    let t = product_time(&sys.matrix, repeat)?;
    Ok(Locality {
        neighbours_seconds: nb_s,
        spmv_seconds: t,
        spmv_gb_per_s: sys.matrix.product_bytes() / t / 1e9,
    })
}

/// The two manufactured problems of the bench: a heterogeneous isotropic one for the two-point
/// scheme, the deck's tensor N for the full scheme.
fn bench_problems<const D: usize>(
    cloud: &ParticleCloud<D>,
) -> Result<(SampledProblem<D>, SampledProblem<D>)> {
    let tensor_text: Vec<Vec<String>> = match D {
        2 => deck::tensor("N")
            .iter()
            .map(|r| r.iter().map(|s| s.to_string()).collect())
            .collect(),
        _ => {
            let m = deck::tensor_3d("N");
            (0..D)
                .map(|i| (0..D).map(|j| format!("{:e}", m[i][j])).collect())
                .collect()
        }
    };
    let full_m: [[&str; D]; D] =
        std::array::from_fn(|i| std::array::from_fn(|j| tensor_text[i][j].as_str()));
    let het = "1 + 0.5*sin(2*x + y)";
    let iso: [[&str; D]; D] =
        std::array::from_fn(|i| std::array::from_fn(|j| if i == j { het } else { "0" }));
    let exact = if D == 2 { deck::EXACT } else { deck::EXACT_3D };
    let two = Problem::<D>::manufactured(exact, &iso)?.sample(cloud)?;
    let full = Problem::<D>::manufactured(exact, &full_m)?.sample(cloud)?;
    Ok((two, full))
}

/// The assembled systems and their times: the two-point scheme always, the full scheme (as a
/// matrix and factored) unless `--full none`.
struct Assembled<'a, const D: usize> {
    two_point: LinearSystem,
    two_point_seconds: f64,
    two_point_memory_ratio: Option<f64>,
    full: Option<(LinearSystem, f64)>,
    /// Taken (and dropped) by the solve phases, once solved and timed.
    factored: Option<anisph::assembly::FactoredSystem<'a, D>>,
    factored_seconds: Option<f64>,
}

fn assembly_phases<'a, const D: usize>(
    args: &BenchArgs,
    ctx_two: &SchemeContext<'_, D>,
    ctx_full: &'a SchemeContext<'a, D>,
    cloud: &ParticleCloud<D>,
    (two, full): (&SampledProblem<D>, &'a SampledProblem<D>),
    progress: &Progress,
) -> Result<Assembled<'a, D>> {
    let assemble_two = || {
        Ok(assemble(
            &SchemeKind::ClearyMonaghan,
            ctx_two,
            cloud,
            two,
            1e-2,
        )?)
    };
    // the resident-memory growth of one two-point assembly (the matrix included), measured alone
    progress.phase("assembly, two-point scheme");
    let (probe, growth) = memory_growth(assemble_two)?;
    let two_point_memory_ratio = growth.map(|g| g as f64 / matrix_bytes(&probe.matrix));
    drop(probe);
    let (two_point, two_point_seconds) = timed(args.repeat, assemble_two)?;
    let (full, factored) = if args.full == FullMode::None {
        (None, None)
    } else {
        progress.phase("assembly, full scheme");
        let full_sys = timed(args.repeat, || {
            Ok(assemble(
                &SchemeKind::LukyanovVuik,
                ctx_full,
                cloud,
                full,
                1e-2,
            )?)
        })?;
        // the deviatoric part factored: A_S assembled, Div M_D Grad applied
        progress.phase("assembly, full scheme, factored");
        let factored = timed(args.repeat, || {
            Ok(assemble_factored(
                SchemeKind::LukyanovVuik,
                ctx_full,
                cloud,
                full,
                1e-2,
            )?)
        })?;
        (Some(full_sys), Some(factored))
    };
    let factored_seconds = factored.as_ref().map(|(_, t)| *t);
    Ok(Assembled {
        two_point,
        two_point_seconds,
        two_point_memory_ratio,
        full,
        factored: factored.map(|(f, _)| f),
        factored_seconds,
    })
}

/// The solver rows: AMG set-up, GMRES + AMG on each system, the factored operator, hypre.
struct Solves {
    amg: AmgRow,
    two_point: SolveRow,
    full: Option<SolveRow>,
    full_spherical_amg: Option<SolveRow>,
    full_factored: Option<SolveRow>,
    factored_product_seconds: Option<f64>,
    hypre_two_point: Option<SolveRow>,
    hypre_full: Option<SolveRow>,
}

fn solve_phases<const D: usize>(
    args: &BenchArgs,
    triad_gb_per_s: f64,
    systems: &mut Assembled<'_, D>,
    spherical_part: impl FnOnce() -> Result<LinearSystem>,
    progress: &Progress,
) -> Result<Solves> {
    let sys_full = systems.full.as_ref().map(|(s, _)| s);
    let full_amg = args.full == FullMode::Both;
    let (amg_target, amg_matrix) = match (sys_full, full_amg) {
        (Some(f), true) => (&f.matrix, "full"),
        _ => (&systems.two_point.matrix, "two-point"),
    };
    let amg = amg_row(
        amg_target,
        amg_matrix,
        args.repeat,
        triad_gb_per_s,
        progress,
    )?;
    let params = KrylovParams {
        tolerance: args.tolerance,
        max_iterations: 500,
        restart: 50,
    };
    let solver = SolverKind::Krylov {
        method: KrylovMethod::Gmres,
        preconditioner: PrecondKind::Amg,
        params,
    };
    let solve = |sys: &LinearSystem| {
        median_solve(args.repeat, || Ok(solver.solve(&sys.matrix, &sys.rhs)?.1))
    };
    progress.phase("GMRES+AMG, two-point");
    let two_point = solve(&systems.two_point)?;
    let full = match (sys_full, full_amg) {
        (Some(f), true) => {
            progress.phase("GMRES+AMG, full");
            Some(solve(f)?)
        }
        _ => None,
    };
    // strategy (b): AMG on the spherical M-matrix-like part, Krylov on the full operator
    let full_spherical_amg = match sys_full {
        None => None,
        Some(sys_full) => {
            progress.phase("GMRES+AMG, full, AMG of spherical part");
            let sys_s = spherical_part()?;
            Some(median_solve(args.repeat, || {
                spherical_amg_gmres(&sys_full.matrix, &sys_s.matrix, &sys_full.rhs, &params)
            })?)
        }
    };
    // the same GMRES + AMG of the spherical part on the factored operator, and its product
    let (full_factored, factored_product_seconds) = match systems.factored.take() {
        None => (None, None),
        Some(f) => {
            progress.phase("GMRES+AMG, full, factored");
            let s = median_solve(args.repeat, || {
                spherical_amg_gmres(&f, &f.system.matrix, &f.system.rhs, &params)
            })?;
            progress.phase("product, factored");
            (Some(s), Some(product_time(&f, args.repeat)?))
        }
    };
    let (hypre_two_point, hypre_full) = if anisph::linalg::HYPRE_AVAILABLE {
        let hypre = SolverKind::Hypre {
            method: anisph::linalg::HypreMethod::Gmres,
            params,
        };
        progress.phase("hypre GMRES+BoomerAMG");
        let run = |sys: &LinearSystem| {
            median_solve(args.repeat, || Ok(hypre.solve(&sys.matrix, &sys.rhs)?.1))
        };
        let full = match (sys_full, full_amg) {
            (Some(f), true) => Some(run(f)?),
            _ => None,
        };
        (Some(run(&systems.two_point)?), full)
    } else {
        (None, None)
    };
    Ok(Solves {
        amg,
        two_point,
        full,
        full_spherical_amg,
        full_factored,
        factored_product_seconds,
        hypre_two_point,
        hypre_full,
    })
}

/// `--export-matrix DIR`: the particles, both systems and a meta JSON naming the files.
fn export_systems<const D: usize>(
    args: &BenchArgs,
    dir: &std::path::Path,
    cloud: &ParticleCloud<D>,
    systems: &Assembled<'_, D>,
    (cells_per_side, neighbours_seconds): (usize, f64),
) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let tag = format!("{D}d_{}", cloud.len());
    let binary = args.export_format == ExportFormat::Binary;
    let points = export_points(dir, &tag, cloud, binary)?;
    let a_name = |name: &str| match binary {
        true => format!("A_{name}_{tag}"),
        false => format!("A_{name}_{tag}.mtx"),
    };
    let b_name = |name: &str| match binary {
        true => format!("b_{name}_{tag}.f64"),
        false => format!("b_{name}_{tag}.mtx"),
    };
    let sys_full = systems.full.as_ref().map(|(s, _)| s);
    let meta = serde_json::json!({
        "dimension": D, "particles": cloud.len(),
        "cells_per_side": cells_per_side,
        "spacing": cloud.spacing, "smoothing_length": cloud.smoothing_length,
        "support_radius": KernelKind::CubicSpline.support() * cloud.smoothing_length,
        "unknowns": systems.two_point.matrix.nrows(),
        "format": if binary { "binary" } else { "mtx" },
        "points": points,
        "two_point": a_name("two_point"),
        "full": sys_full.map(|_| a_name("full")),
        "rhs_two_point": b_name("two_point"),
        "rhs_full": sys_full.map(|_| b_name("full")),
        "binary_layout": "points: n x 5 f64 (x, y, z, volume, kind); A: <A>.indptr u64, <A>.indices u32, <A>.data f64; b: f64; all little-endian",
        "anisph_neighbours_seconds": neighbours_seconds,
        "anisph_assembly_two_point_seconds": systems.two_point_seconds,
    });
    write_atomic(
        &dir.join(format!("meta_{tag}.json")),
        meta.to_string().as_bytes(),
    )?;
    let all =
        std::iter::once(("two_point", &systems.two_point)).chain(sys_full.map(|f| ("full", f)));
    for (name, sys) in all {
        let (a, b) = (dir.join(a_name(name)), dir.join(b_name(name)));
        if binary {
            anisph::io::mtx::write_system_binary(&a, &b, &sys.matrix, &sys.rhs)?;
        } else {
            let comment = format!("anisph bench {D}D {} particles, {name} system", cloud.len());
            anisph::io::mtx::write_system(&a, &b, &sys.matrix, &sys.rhs, &comment)?;
        }
    }
    Ok(())
}

/// The particles as `points_<tag>.csv` or `.f64` (n x 5: x, y, z, volume, kind); the file name.
fn export_points<const D: usize>(
    dir: &std::path::Path,
    tag: &str,
    cloud: &ParticleCloud<D>,
    binary: bool,
) -> Result<String> {
    if binary {
        let f = format!("points_{tag}.f64");
        anisph::io::write_atomic_with(&dir.join(&f), |w| {
            for (i, p) in cloud.positions.iter().enumerate() {
                for k in 0..3 {
                    w.write_all(&p.get(k).copied().unwrap_or(0.0).to_le_bytes())?;
                }
                w.write_all(&cloud.volumes[i].to_le_bytes())?;
                w.write_all(&(cloud.kinds[i].code() as f64).to_le_bytes())?;
            }
            Ok(())
        })?;
        return Ok(f);
    }
    let mut csv = String::from("x,y,z,volume,kind\n");
    for (i, p) in cloud.positions.iter().enumerate() {
        let c: Vec<String> = (0..3)
            .map(|k| p.get(k).map_or("0".into(), |v| format!("{v:.17e}")))
            .collect();
        csv.push_str(&format!(
            "{},{:.17e},{}\n",
            c.join(","),
            cloud.volumes[i],
            cloud.kinds[i].code()
        ));
    }
    let f = format!("points_{tag}.csv");
    write_atomic(&dir.join(&f), csv.as_bytes())?;
    Ok(f)
}

/// The locality rows: the same particles numbered at random (as a code that numbers them as
/// they arrive), then sorted along the Morton curve.
fn locality_rows<const D: usize>(
    cloud: ParticleCloud<D>,
    kernel: &KernelKind,
    repeat: usize,
    progress: &Progress,
) -> Result<LocalityRows> {
    let shuffled = cloud.permuted(&anisph::cloud::order::random_order(cloud.len(), 1));
    drop(cloud);
    progress.phase("random numbering");
    let before = locality(&shuffled, kernel, repeat, progress)?;
    progress.phase("Morton reordering");
    let (order, order_s) = timed(repeat, || {
        Ok(anisph::cloud::morton_order(&shuffled.positions))
    })?;
    let morton = shuffled.permuted(&order);
    drop(shuffled);
    progress.phase("after Morton reordering");
    Ok(LocalityRows {
        shuffled: before,
        morton: locality(&morton, kernel, repeat, progress)?,
        morton_order_seconds: order_s,
    })
}

/// Every phase at one size in dimension `D`.
fn run_dim<const D: usize>(args: &BenchArgs, size: f64, progress: &Progress) -> Result<BenchRow> {
    progress.size(D, size);
    progress.phase("triad bandwidth");
    let triad_gb_per_s = triad_gb_per_s(args.repeat)?;
    progress.phase("cloud generation");
    let n = (size.powf(1.0 / D as f64).round() as usize).max(2) - 1;
    let dist = Distribution::Jitter {
        amplitude: 0.1,
        seed: 7,
    };
    let kernel = KernelKind::CubicSpline;
    let (cloud, cloud_s): (ParticleCloud<D>, f64) = timed(args.repeat, || {
        Ok(lattice(&Aabb::<D>::unit(), n, 1.3, dist)?)
    })?;
    let radius = kernel.support() * cloud.smoothing_length;
    progress.phase("neighbour search");
    let (nl, nb_s) = timed(args.repeat, || Ok(cell_grid(&cloud.positions, radius)))?;
    progress.phase("operators");
    let (ops, ops_s) = timed(args.repeat, || Ok(SphOperators::new(&cloud, &nl, &kernel)?))?;
    let (two, full) = bench_problems(&cloud)?;
    let ctx_two = SchemeContext::new(&ops, &two.mobility)?;
    let ctx_full = SchemeContext::new(&ops, &full.mobility)?;
    let mut systems = assembly_phases(args, &ctx_two, &ctx_full, &cloud, (&two, &full), progress)?;
    let spherical_part = || {
        let part = anisph::scheme::SphericalPart(SchemeKind::LukyanovVuik);
        Ok(assemble(&part, &ctx_full, &cloud, &full, 1e-2)?)
    };
    let solves = solve_phases(args, triad_gb_per_s, &mut systems, spherical_part, progress)?;
    let sys_full = systems.full.as_ref().map(|(s, _)| s);
    let (spmv_a, spmv_matrix) = match sys_full {
        Some(f) => (&f.matrix, "full"),
        None => (&systems.two_point.matrix, "two-point"),
    };
    progress.phase("SpMV");
    let spmv_seconds = product_time(spmv_a, args.repeat)?;
    let spmv_gb_per_s = spmv_a.product_bytes() / spmv_seconds / 1e9;
    if let Some(dir) = &args.export_matrix {
        progress.phase(&format!("exporting to {}", dir.display()));
        export_systems(args, dir, &cloud, &systems, (n, nb_s))?;
    }
    let row = BenchRow {
        dimension: D,
        particles: cloud.len(),
        unknowns: systems.two_point.matrix.nrows(),
        nnz_two_point: systems.two_point.matrix.nnz(),
        nnz_full: sys_full.map(|f| f.matrix.nnz()),
        cloud_seconds: cloud_s,
        neighbours_seconds: nb_s,
        operators_seconds: ops_s,
        assembly_two_point_seconds: systems.two_point_seconds,
        assembly_two_point_memory_ratio: systems.two_point_memory_ratio,
        assembly_full_seconds: systems.full.as_ref().map(|(_, t)| *t),
        amg: solves.amg,
        solve_two_point: solves.two_point,
        solve_full: solves.full,
        solve_full_spherical_amg: solves.full_spherical_amg,
        assembly_full_factored_seconds: systems.factored_seconds,
        solve_full_factored: solves.full_factored,
        factored_product_seconds: solves.factored_product_seconds,
        hypre_two_point: solves.hypre_two_point,
        hypre_full: solves.hypre_full,
        spmv_matrix,
        spmv_seconds,
        spmv_gb_per_s,
        triad_gb_per_s,
        spmv_bandwidth_fraction: spmv_gb_per_s / triad_gb_per_s,
        locality: None,
        output: output_row(&cloud, args.repeat, progress)?,
        peak_memory_bytes: None,
    };
    drop(systems);
    drop((ctx_two, ctx_full, two, full));
    drop(ops);
    drop(nl);
    let locality = match args.no_locality {
        true => None,
        false => Some(locality_rows(cloud, &kernel, args.repeat, progress)?),
    };
    Ok(BenchRow {
        locality,
        peak_memory_bytes: peak_memory(),
        ..row
    })
}

/// The fields of a solve with an exact solution on `cloud` (smooth values in every mantissa
/// bit: `p`, `p_exact`, `p_error`, `u`, `u_exact`, the tensor's eigen-data, the cloud's fields,
/// `neighbours` and three flags), written in each format to a temporary folder (atomically,
/// as `solve` writes them).
fn output_row<const D: usize>(
    cloud: &ParticleCloud<D>,
    repeat: usize,
    progress: &Progress,
) -> Result<OutputRow> {
    use anisph::io::{csv, fields::PointData, output, vtk};
    progress.phase("writing outputs");
    let mut data: PointData = output::cloud_fields(cloud);
    let f = |i: usize, k: f64| (k * cloud.positions[i].iter().sum::<f64>()).sin();
    let n = cloud.len();
    let vector: Vec<[f64; D]> = (0..n)
        .map(|i| std::array::from_fn(|k| f(i, 1.0 + k as f64)))
        .collect();
    for (k, name) in ["p", "p_exact", "p_error"].into_iter().enumerate() {
        data.scalar(name, (0..n).map(|i| f(i, 2.0 + k as f64)).collect());
    }
    data.vector("u", &vector)
        .vector("u_exact", &vector)
        .vector("M_direction", &vector);
    data.components(
        "M_eigenvalues",
        D,
        (0..n * D).map(|i| 1.0 + (i % D) as f64).collect(),
    );
    for name in [
        "neighbours",
        "flag_positive_offdiagonal",
        "flag_infeasible_stencil",
        "flag_dmp_violation",
    ] {
        data.integer(name, (0..n).map(|i| (i % 2) as i64));
    }
    let dir = std::env::temp_dir().join(format!("anisph-bench-output-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|cause| anisph::Error::io(&dir, cause))?;
    let vtu = |encoding, compress| vtk::VtuFormat {
        encoding,
        compress,
        float32: false,
    };
    let formats = [
        (
            "vtu binary, compressed",
            Some(vtu(vtk::Encoding::Binary, true)),
        ),
        ("vtu binary", Some(vtu(vtk::Encoding::Binary, false))),
        (
            "vtu base64, compressed",
            Some(vtu(vtk::Encoding::Base64, true)),
        ),
        ("vtu ascii", Some(vtu(vtk::Encoding::Ascii, false))),
        ("csv", None),
    ];
    let mut files = Vec::new();
    for (name, format) in formats {
        let path = dir.join(if format.is_some() {
            "out.vtu"
        } else {
            "out.csv"
        });
        let ((), seconds) = timed(repeat, || {
            match format {
                Some(f) => vtk::write_vtu(&path, &data, f)?,
                None => csv::write_csv(&path, &data, D)?,
            }
            Ok(())
        })?;
        let bytes = std::fs::metadata(&path).map_or(0, |m| m.len());
        files.push((name.to_string(), seconds, bytes));
    }
    let _ = std::fs::remove_dir_all(&dir);
    Ok(OutputRow {
        fields: data.fields.len(),
        files,
    })
}

/// Runs the benchmark and prints the table.
pub fn run(args: &BenchArgs) -> Result<()> {
    if let Some(d) = args.dims.iter().find(|d| !(2..=3).contains(*d)) {
        anyhow::bail!(anisph::Error::InvalidParameter {
            name: "dims".into(),
            message: format!("dimensions 2 and 3 only, got {d}")
        });
    }
    if args.repeat == 0 {
        anyhow::bail!(anisph::Error::InvalidParameter {
            name: "repeat".into(),
            message: "need at least 1 run of every phase, got 0".into()
        });
    }
    if !(args.tolerance > 0.0 && args.tolerance < 1.0) {
        anyhow::bail!(anisph::Error::InvalidParameter {
            name: "tolerance".into(),
            message: format!(
                "the relative residual must be in (0, 1), got {}",
                args.tolerance
            )
        });
    }
    if let Some(path) = &args.json {
        super::check_output_file(path)?;
    }
    if let Some(dir) = &args.export_matrix {
        super::check_output_dir(dir)?;
    }
    if let Some(s) = args.sizes.iter().find(|s| !(s.is_finite() && **s >= 100.0)) {
        anyhow::bail!(anisph::Error::InvalidParameter {
            name: "sizes".into(),
            message: format!("sizes must be at least 100 particles, got {s}")
        });
    }
    println!(
        "anisph bench: jittered lattice (eps 0.1), kappa 1.3, cubic spline; two-point = cleary-monaghan with m = 1 + 0.5 sin(2x + y), full = lukyanov-vuik with the deck's N tensor"
    );
    println!(
        "  medians of {} runs; solves: GMRES(50) + smoothed-aggregation AMG to relative residual {:e}; {} rayon threads; neighbour search: {}",
        args.repeat,
        args.tolerance,
        rayon::current_num_threads(),
        anisph::neighbours::search_version()
    );
    let mut rows = Vec::new();
    let progress = Progress::new(args.quiet);
    for &d in &args.dims {
        for &s in &args.sizes {
            let row = if d == 2 {
                run_dim::<2>(args, s, &progress)?
            } else {
                run_dim::<3>(args, s, &progress)?
            };
            progress.bar.suspend(|| print_row(&row));
            rows.push(row);
        }
    }
    drop(progress);
    if let Some(path) = &args.json {
        let text = serde_json::to_string_pretty(&serde_json::json!({
            "threads": rayon::current_num_threads(),
            "neighbour_search": anisph::neighbours::search_version(),
            "repeat": args.repeat,
            "tolerance": args.tolerance,
            "rows": rows,
        }))
        .context("serialising the benchmark")?;
        write_atomic(path, text.as_bytes())?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

fn print_row(r: &BenchRow) {
    println!();
    let full_nnz = r
        .nnz_full
        .map_or("not assembled".to_string(), |n| n.to_string());
    println!(
        "{}D, {} particles ({} unknowns; non-zeros: two-point {}, full {full_nnz})",
        r.dimension, r.particles, r.unknowns, r.nnz_two_point
    );
    let mut lines = vec![
        ("cloud generation".to_string(), r.cloud_seconds),
        ("neighbour search".to_string(), r.neighbours_seconds),
        (
            "operators (kernel, renormalisation)".to_string(),
            r.operators_seconds,
        ),
        (
            "assembly, two-point scheme".to_string(),
            r.assembly_two_point_seconds,
        ),
    ];
    if let Some(t) = r.assembly_full_seconds {
        lines.push(("assembly, full scheme".to_string(), t));
    }
    if let Some(t) = r.assembly_full_factored_seconds {
        lines.push(("assembly, full scheme, factored".to_string(), t));
    }
    lines.push((
        format!("AMG set-up ({})", r.amg.amg_matrix),
        r.amg.amg_setup_seconds,
    ));
    for (name, t) in lines {
        println!("  {name:<40} {t:>9.3} s");
    }
    let mut solves = vec![("GMRES+AMG, two-point", &r.solve_two_point)];
    if let Some(s) = &r.solve_full {
        solves.push(("GMRES+AMG, full", s));
    }
    if let Some(s) = &r.solve_full_spherical_amg {
        solves.push(("GMRES+AMG, full, AMG of spherical part", s));
    }
    if let Some(s) = &r.solve_full_factored {
        solves.push(("GMRES+AMG, full, factored", s));
    }
    if let Some(t) = &r.hypre_two_point {
        solves.push(("hypre GMRES+BoomerAMG, two-point", t));
    }
    if let Some(f) = &r.hypre_full {
        solves.push(("hypre GMRES+BoomerAMG, full", f));
    }
    for (name, s) in solves {
        println!(
            "  {:<40} {:>9.3} s  ({} iterations, set-up {:.3} s, solve {:.3} s, residual {:.1e})",
            name,
            s.setup_seconds + s.solve_seconds,
            s.iterations,
            s.setup_seconds,
            s.solve_seconds,
            s.residual
        );
    }
    println!(
        "  {:<40} {:>9.4} s  ({:.1} GB/s, {:.0} % of the triad's {:.1} GB/s)",
        format!("SpMV ({})", r.spmv_matrix),
        r.spmv_seconds,
        r.spmv_gb_per_s,
        100.0 * r.spmv_bandwidth_fraction,
        r.triad_gb_per_s
    );
    let a = &r.amg;
    println!(
        "  AMG ({}) in SpMVs of its finest matrix ({:.4} s): set-up {:.1}, one V-cycle {:.2} ({:.4} s, {:.0} % of the triad bandwidth)",
        a.amg_matrix,
        a.amg_spmv_seconds,
        a.amg_setup_spmvs,
        a.amg_cycle_spmvs,
        a.amg_cycle_seconds,
        100.0 * a.amg_cycle_bandwidth_fraction
    );
    println!(
        "  AMG levels {:?}, operator complexity {:.3}, grid complexity {:.3}",
        a.amg_levels, a.amg_operator_complexity, a.amg_grid_complexity
    );
    if let Some(t) = r.factored_product_seconds {
        println!(
            "  {:<40} {t:>9.4} s  ({:.2} SpMVs of the {} matrix)",
            "product (full, factored)",
            t / r.spmv_seconds,
            r.spmv_matrix
        );
    }
    if let Some(l) = &r.locality {
        println!(
            "  random numbering: neighbour search {:.3} s, two-point SpMV {:.4} s ({:.1} GB/s)",
            l.shuffled.neighbours_seconds, l.shuffled.spmv_seconds, l.shuffled.spmv_gb_per_s
        );
        println!(
            "  after Morton reordering ({:.3} s): neighbour search {:.3} s, two-point SpMV {:.4} s ({:.1} GB/s)",
            l.morton_order_seconds,
            l.morton.neighbours_seconds,
            l.morton.spmv_seconds,
            l.morton.spmv_gb_per_s
        );
    }
    for (name, seconds, bytes) in &r.output.files {
        println!(
            "  {:<40} {seconds:>9.3} s  ({:.1} MB, {} fields)",
            format!("write {name}"),
            *bytes as f64 / 1e6,
            r.output.fields
        );
    }
    let ratio = r
        .assembly_two_point_memory_ratio
        .map_or("unknown".into(), |x| format!("{x:.2}x the matrix"));
    println!(
        "  two-point assembly memory {ratio}; peak memory {}",
        r.peak_memory_bytes
            .map_or("unknown".into(), |b| format!("{:.2} GB", b as f64 / 1e9))
    );
}
