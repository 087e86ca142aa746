//! `anisph bench`: times every phase of the pipeline at given sizes, medians of repeated runs.

use anisph::analysis::deck;
use anisph::assembly::assemble;
use anisph::cloud::{lattice, Distribution, ParticleCloud};
use anisph::geometry::Aabb;
use anisph::io::write_atomic;
use anisph::kernel::{Kernel, KernelKind};
use anisph::linalg::amg::Amg;
use anisph::linalg::{
    CsrMatrix, KrylovMethod, KrylovParams, LinearSolver, PrecondKind, SolverKind,
};
use anisph::neighbours::cell_grid;
use anisph::operators::SphOperators;
use anisph::problem::Problem;
use anisph::scheme::{SchemeContext, SchemeKind};
use anyhow::{Context, Result};
use std::path::PathBuf;
use std::time::Instant;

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
        let t = Instant::now();
        let out = f()?;
        times.push(t.elapsed().as_secs_f64());
        last = Some(out);
    }
    Ok((last.expect("at least one run"), median(times)))
}

/// Peak resident memory of the process so far (Linux `VmHWM`), bytes.
fn peak_memory() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// Bytes one SpMV moves at least: values and column indices, row pointers, x and y once.
fn spmv_bytes(a: &CsrMatrix) -> f64 {
    (a.nnz() * (8 + 4) + a.nrows() * (8 + 8 + 8)) as f64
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

#[derive(serde::Serialize)]
struct BenchRow {
    dimension: usize,
    particles: usize,
    unknowns: usize,
    nnz_two_point: usize,
    nnz_full: usize,
    cloud_seconds: f64,
    neighbours_seconds: f64,
    operators_seconds: f64,
    assembly_two_point_seconds: f64,
    assembly_full_seconds: f64,
    amg_setup_seconds: f64,
    amg_levels: Vec<usize>,
    amg_operator_complexity: f64,
    solve_two_point: SolveRow,
    solve_full: SolveRow,
    /// GMRES on the full matrix preconditioned by AMG built on its spherical (two-point) part.
    solve_full_spherical_amg: SolveRow,
    /// hypre's GMRES(50) + BoomerAMG (defaults, one MPI rank) on the same two systems, when
    /// built with the `hypre` feature.
    #[serde(skip_serializing_if = "Option::is_none")]
    hypre_two_point: Option<SolveRow>,
    #[serde(skip_serializing_if = "Option::is_none")]
    hypre_full: Option<SolveRow>,
    spmv_seconds: f64,
    spmv_gb_per_s: f64,
    peak_memory_bytes: Option<u64>,
}

fn run_dim<const D: usize>(args: &BenchArgs, size: f64) -> Result<BenchRow> {
    let n = (size.powf(1.0 / D as f64).round() as usize).max(2) - 1;
    let domain = Aabb::<D>::unit();
    let dist = Distribution::Jitter {
        amplitude: 0.1,
        seed: 7,
    };
    let kernel = KernelKind::CubicSpline;
    let (cloud, cloud_s): (ParticleCloud<D>, f64) =
        timed(args.repeat, || Ok(lattice(&domain, n, 1.3, dist)?))?;
    let radius = kernel.support() * cloud.smoothing_length;
    let (nl, nb_s) = timed(args.repeat, || Ok(cell_grid(&cloud.positions, radius)))?;
    let (ops, ops_s) = timed(args.repeat, || Ok(SphOperators::new(&cloud, &nl, &kernel)?))?;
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
    let two = Problem::<D>::manufactured(exact, &iso)?.sample(&cloud)?;
    let full = Problem::<D>::manufactured(exact, &full_m)?.sample(&cloud)?;
    let ctx_two = SchemeContext::new(&ops, &two.mobility)?;
    let ctx_full = SchemeContext::new(&ops, &full.mobility)?;
    let (sys_two, a2_s) = timed(args.repeat, || {
        Ok(assemble(
            &SchemeKind::ClearyMonaghan,
            &ctx_two,
            &cloud,
            &two,
            1e-2,
        )?)
    })?;
    let (sys_full, af_s) = timed(args.repeat, || {
        Ok(assemble(
            &SchemeKind::LukyanovVuik,
            &ctx_full,
            &cloud,
            &full,
            1e-2,
        )?)
    })?;
    let (amg, amg_s) = timed(args.repeat, || {
        Ok(Amg::new(&sys_full.matrix, &Default::default())?)
    })?;
    let params = KrylovParams {
        tolerance: args.tolerance,
        max_iterations: 500,
        restart: 50,
        ..KrylovParams::default()
    };
    let solver = SolverKind::Krylov {
        method: KrylovMethod::Gmres,
        preconditioner: PrecondKind::Amg,
        params,
    };
    let solve = |sys: &anisph::assembly::LinearSystem| {
        median_solve(args.repeat, || Ok(solver.solve(&sys.matrix, &sys.rhs)?.1))
    };
    let solve_two = solve(&sys_two)?;
    let solve_full = solve(&sys_full)?;
    // strategy (b): AMG on the spherical M-matrix-like part, Krylov on the full operator
    let sys_s = assemble(
        &anisph::scheme::SphericalPart(SchemeKind::LukyanovVuik),
        &ctx_full,
        &cloud,
        &full,
        1e-2,
    )?;
    let solve_full_spherical_amg = median_solve(args.repeat, || {
        let t = Instant::now();
        let amg_s = Amg::new(&sys_s.matrix, &Default::default())?;
        let setup = t.elapsed().as_secs_f64();
        Ok(anisph::linalg::krylov::solve(
            KrylovMethod::Gmres,
            &sys_full.matrix,
            &sys_full.rhs,
            &params,
            &amg_s,
            setup,
        )?
        .1)
    })?;
    let (hypre_two_point, hypre_full) = if anisph::linalg::hypre::AVAILABLE {
        let hypre = SolverKind::Hypre {
            method: anisph::linalg::HypreMethod::Gmres,
            params,
        };
        let run = |sys: &anisph::assembly::LinearSystem| {
            median_solve(args.repeat, || Ok(hypre.solve(&sys.matrix, &sys.rhs)?.1))
        };
        (Some(run(&sys_two)?), Some(run(&sys_full)?))
    } else {
        (None, None)
    };
    let x: Vec<f64> = (0..sys_full.matrix.ncols())
        .map(|i| 1.0 + (i % 3) as f64)
        .collect();
    let reps = 10;
    let (_, spmv_total) = timed(args.repeat, || {
        let mut y = Vec::new();
        for _ in 0..reps {
            y = sys_full.matrix.mul_vec(&x);
        }
        Ok(y)
    })?;
    let spmv_s = spmv_total / reps as f64;
    if let Some(dir) = &args.export_matrix {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let tag = format!("{D}d_{}", cloud.len());
        let binary = args.export_format == ExportFormat::Binary;
        let points = if binary {
            // n x 5 f64, row-major: x, y, z, volume, kind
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
            f
        } else {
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
            f
        };
        let a_name = |name: &str| match binary {
            true => format!("A_{name}_{tag}"),
            false => format!("A_{name}_{tag}.mtx"),
        };
        let b_name = |name: &str| match binary {
            true => format!("b_{name}_{tag}.f64"),
            false => format!("b_{name}_{tag}.mtx"),
        };
        let meta = serde_json::json!({
            "dimension": D, "particles": cloud.len(), "cells_per_side": n,
            "spacing": cloud.spacing, "smoothing_length": cloud.smoothing_length,
            "support_radius": radius, "unknowns": sys_full.matrix.nrows(),
            "format": if binary { "binary" } else { "mtx" },
            "points": points,
            "two_point": a_name("two_point"), "full": a_name("full"),
            "rhs_two_point": b_name("two_point"), "rhs_full": b_name("full"),
            "binary_layout": "points: n x 5 f64 (x, y, z, volume, kind); A: <A>.indptr u64, <A>.indices u32, <A>.data f64; b: f64; all little-endian",
            "anisph_neighbours_seconds": nb_s, "anisph_assembly_two_point_seconds": a2_s,
        });
        write_atomic(
            &dir.join(format!("meta_{tag}.json")),
            meta.to_string().as_bytes(),
        )?;
        for (name, sys) in [("two_point", &sys_two), ("full", &sys_full)] {
            let (a, b) = (dir.join(a_name(name)), dir.join(b_name(name)));
            if binary {
                anisph::io::mtx::write_system_binary(&a, &b, &sys.matrix, &sys.rhs)?;
            } else {
                let comment = format!("anisph bench {D}D {} particles, {name} system", cloud.len());
                anisph::io::mtx::write_system(&a, &b, &sys.matrix, &sys.rhs, &comment)?;
            }
        }
    }
    Ok(BenchRow {
        dimension: D,
        particles: cloud.len(),
        unknowns: sys_full.matrix.nrows(),
        nnz_two_point: sys_two.matrix.nnz(),
        nnz_full: sys_full.matrix.nnz(),
        cloud_seconds: cloud_s,
        neighbours_seconds: nb_s,
        operators_seconds: ops_s,
        assembly_two_point_seconds: a2_s,
        assembly_full_seconds: af_s,
        amg_setup_seconds: amg_s,
        amg_levels: amg.sizes(),
        amg_operator_complexity: amg.operator_complexity(),
        solve_two_point: solve_two,
        solve_full,
        solve_full_spherical_amg,
        hypre_two_point,
        hypre_full,
        spmv_seconds: spmv_s,
        spmv_gb_per_s: spmv_bytes(&sys_full.matrix) / spmv_s / 1e9,
        peak_memory_bytes: peak_memory(),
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
        "  medians of {} runs; solves: GMRES(50) + smoothed-aggregation AMG to relative residual {:e}; {} rayon threads",
        args.repeat,
        args.tolerance,
        rayon::current_num_threads()
    );
    let mut rows = Vec::new();
    for &d in &args.dims {
        for &s in &args.sizes {
            let row = if d == 2 {
                run_dim::<2>(args, s)?
            } else {
                run_dim::<3>(args, s)?
            };
            print_row(&row);
            rows.push(row);
        }
    }
    if let Some(path) = &args.json {
        let text = serde_json::to_string_pretty(&serde_json::json!({
            "threads": rayon::current_num_threads(),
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
    println!(
        "{}D, {} particles ({} unknowns; non-zeros: two-point {}, full {})",
        r.dimension, r.particles, r.unknowns, r.nnz_two_point, r.nnz_full
    );
    let lines = [
        ("cloud generation", r.cloud_seconds),
        ("neighbour search", r.neighbours_seconds),
        ("operators (kernel, renormalisation)", r.operators_seconds),
        ("assembly, two-point scheme", r.assembly_two_point_seconds),
        ("assembly, full scheme", r.assembly_full_seconds),
        ("AMG set-up (full)", r.amg_setup_seconds),
    ];
    for (name, t) in lines {
        println!("  {name:<40} {t:>9.3} s");
    }
    let mut solves = vec![
        ("GMRES+AMG, two-point", &r.solve_two_point),
        ("GMRES+AMG, full", &r.solve_full),
        (
            "GMRES+AMG, full, AMG of spherical part",
            &r.solve_full_spherical_amg,
        ),
    ];
    if let (Some(t), Some(f)) = (&r.hypre_two_point, &r.hypre_full) {
        solves.push(("hypre GMRES+BoomerAMG, two-point", t));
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
        "  {:<40} {:>9.4} s  ({:.1} GB/s)",
        "SpMV (full)", r.spmv_seconds, r.spmv_gb_per_s
    );
    println!(
        "  AMG levels {:?}, operator complexity {:.2}; peak memory {}",
        r.amg_levels,
        r.amg_operator_complexity,
        r.peak_memory_bytes
            .map_or("unknown".into(), |b| format!("{:.2} GB", b as f64 / 1e9))
    );
}
