//! One distributed solve: each rank generates the cloud, keeps its Morton range and halo,
//! discretises that, assembles its owned rows, and the ranks solve together with hypre.

use crate::comm;
use anisph::analysis::convergence::{with_cloud_discretisation, SupportCheck};
use anisph::analysis::distributed::{
    difference_from_serial, face_probe, generated_local_cloud, generates_in_parts, ghost_unknowns,
    local_cloud, local_pressure, owned_errors, owned_rows_of, reach, LatticePartition, LocalCloud,
    OwnedErrors, OwnedRows, Partition,
};
use anisph::analysis::{particles, velocity_of, with_discretisation, Setup};
use anisph::cloud::LatticeNodes;
use anisph::io::csv::write_csv;
use anisph::io::fields::PointData;
use anisph::io::vtk::{to_pvtu, write_vtu, VtuFormat};
use anisph::io::InDimension;
use anisph::linalg::{CsrMatrix, SolverKind};
use anyhow::{Context, Result};
use mpi::traits::*;
use serde::Serialize;
use std::path::PathBuf;
use std::time::Instant;

/// What the command line chose.
#[derive(Clone, Debug)]
pub struct Options {
    /// Cells per side.
    pub n: usize,
    /// hypre GMRES tolerance (relative residual).
    pub tol: f64,
    /// hypre GMRES iteration limit.
    pub max_iter: usize,
    /// GMRES restart.
    pub restart: usize,
    /// Where the pieces, the `.pvtu` and `summary.json` go.
    pub out: Option<PathBuf>,
    /// The case's `[output]`: whether each rank also writes its piece as CSV (the serial
    /// rule, over all particles).
    pub case_output: anisph::io::case::OutputOptions,
    /// Compare with the serial run on rank 0 (matrix, solution, errors).
    pub check_serial: bool,
}

/// One rank's figures.
#[derive(Clone, Debug, Default, Serialize)]
pub struct RankReport {
    /// Particles owned.
    pub owned: usize,
    /// Ghost particles held.
    pub ghosts: usize,
    /// Unknowns (rows) owned.
    pub unknowns: usize,
    /// Peak resident memory of the process, MB (`VmHWM`).
    pub peak_mb: f64,
    /// Seconds per phase: generate, partition and halo, discretise, assemble, solve, exchange
    /// and errors, output.
    pub seconds: [f64; 7],
}

/// The comparison with the serial run (rank 0, `--check-serial`).
#[derive(Clone, Debug, Serialize)]
pub struct SerialCheck {
    /// Largest difference of the gathered rows from the serial matrix, relative to each row's
    /// largest entry (right-hand sides relative to theirs).
    pub matrix_difference: f64,
    /// True if every row has the serial pattern.
    pub same_pattern: bool,
    /// $\max |p - p_{\rm serial}| / \max |p_{\rm serial}|$ over the unknowns (serial: sparse LU).
    pub solution_difference: f64,
    /// The serial run's $(e_p, e_{p,\max}, e_u, e_{u,\max})$.
    pub serial_errors: [f64; 4],
}

/// What rank 0 reports.
#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    /// Case file.
    pub case: String,
    /// Dimension.
    pub dimension: usize,
    /// Cells per side.
    pub n: usize,
    /// Scheme.
    pub scheme: String,
    /// Ranks.
    pub ranks: usize,
    /// Particles.
    pub particles: usize,
    /// Unknowns.
    pub unknowns: usize,
    /// How the ranks got their particles: `per rank` (each generates its part of a box
    /// lattice) or `replicated` (each generates the whole cloud and keeps its part: shaped and
    /// graded clouds).
    pub generation: String,
    /// The halo's reach in units of the smoothing length.
    pub reach_over_h: f64,
    /// hypre GMRES iterations.
    pub iterations: usize,
    /// hypre's final relative residual.
    pub relative_residual: f64,
    /// Converged to the tolerance.
    pub converged: bool,
    /// $(e_p, e_{p,\max}, e_u, e_{u,\max})$ over all ranks (`NaN` without an exact solution).
    pub errors: [f64; 4],
    /// Largest owned count over the mean.
    pub load_imbalance: f64,
    /// Per rank.
    pub rank: Vec<RankReport>,
    /// The serial comparison, if asked for.
    pub serial: Option<SerialCheck>,
    /// Files written.
    pub files: Vec<String>,
}

/// The task [`anisph::io::Case::in_dimension`] runs on every rank.
pub struct Task<'a, C: Communicator> {
    /// The communicator.
    pub world: &'a C,
    /// The options.
    pub options: &'a Options,
    /// The case file's name.
    pub case: String,
}

impl<C: Communicator> InDimension for Task<'_, C> {
    type Output = Result<Option<Summary>>;

    fn run<const D: usize>(self, setup: Setup<D>) -> Self::Output {
        let (world, o) = (self.world, self.options);
        let (rank, size) = (world.rank() as usize, world.size() as usize);
        let mut seconds = [0.0; 7];
        let mut clock = Instant::now();
        let mut lap = |k: usize| {
            seconds[k] = clock.elapsed().as_secs_f64();
            clock = Instant::now();
        };
        let held = hold(world, &setup, o.n)?;
        lap(0);
        let Held {
            local,
            starts,
            step,
            particles,
            generation,
        } = held;
        lap(1);
        let solved = with_cloud_discretisation(
            &setup,
            &local.cloud,
            SupportCheck::Among(&local.owned),
            |d| {
                lap(2);
                let rows = owned_rows_of(d, &local, step)?;
                lap(3);
                let (x, report) = solve(world, &rows, o).map_err(|e| anisph::Error::Solver {
                    solver: "hypre GMRES + BoomerAMG (distributed)".into(),
                    message: e.message,
                })?;
                lap(4);
                let ghosts = ghost_unknowns(&local);
                let ids: Vec<u32> = ghosts.iter().map(|g| g.1).collect();
                let owner = |id: u32| starts.partition_point(|&s| s <= id as usize) - 1;
                let values = comm::fetch(world, &ids, owner, |id| x[id as usize - local.first_id]);
                let pressure = local_pressure(d, &local, &x, &ghosts, &values);
                let velocity = velocity_of(d, &pressure);
                let errors = owned_errors(d, &local, &pressure, &velocity);
                lap(5);
                let piece = piece(d, &local, &pressure, &velocity, rank);
                Ok((rows, x, report, errors, piece))
            },
        )?;
        let (rows, x, report, errors, piece) = solved;
        let files = write_outputs(world, o, &piece, D, particles)?;
        lap(6);
        let mine = RankReport {
            owned: local.owned.len(),
            ghosts: local.ghosts(),
            unknowns: rows.matrix.nrows(),
            peak_mb: peak_mb(),
            seconds,
        };
        let errors = combine_errors(world, errors);
        let serial = check_serial(world, &setup, o, &rows, &x)?;
        let reports = gather_reports(world, &mine);
        let Some(reports) = reports else {
            return Ok(None);
        };
        let mean = particles as f64 / size as f64;
        let largest = reports.iter().map(|r| r.owned).max().unwrap_or(0);
        let summary = Summary {
            case: self.case,
            dimension: D,
            n: o.n,
            scheme: setup.scheme.to_string(),
            ranks: size,
            particles,
            unknowns: local.total_unknowns,
            generation: generation.into(),
            reach_over_h: local.reach / local.cloud.smoothing_length,
            iterations: report.iterations,
            relative_residual: report.relative_residual,
            converged: report.converged,
            errors,
            load_imbalance: largest as f64 / mean,
            rank: reports,
            serial,
            files,
        };
        if let Some(dir) = &o.out {
            let text = serde_json::to_string_pretty(&summary)?;
            anisph::io::write_atomic(&dir.join("summary.json"), text.as_bytes())?;
        }
        Ok(Some(summary))
    }
}

/// A rank's particles, before the discretisation.
struct Held<const D: usize> {
    local: LocalCloud<D>,
    /// `ranks + 1` offsets of the ranks' unknown ids.
    starts: Vec<usize>,
    /// The operator step the reach was built from.
    step: f64,
    /// Particles over all ranks.
    particles: usize,
    generation: &'static str,
}

/// This rank's particles and their ids: generated alone on a box lattice, else cut from the
/// whole cloud.
fn hold<C: Communicator, const D: usize>(world: &C, setup: &Setup<D>, n: usize) -> Result<Held<D>> {
    let (rank, size) = (world.rank() as usize, world.size() as usize);
    if !generates_in_parts(setup) {
        // every rank generates the whole cloud (the same one: generation is deterministic)
        let cloud = particles(setup, n)?;
        let partition = Partition::new(&cloud, size)?;
        let (reach, step) = reach(setup, &cloud)?;
        return Ok(Held {
            local: local_cloud(&cloud, &partition, rank, reach),
            starts: partition.unknown_starts,
            step,
            particles: cloud.len(),
            generation: "replicated",
        });
    }
    let nodes = LatticeNodes::new(&setup.domain, n)?;
    let (reach, step) = reach(setup, &face_probe(setup, &nodes, n)?)?;
    let partition = LatticePartition::new(nodes, size)?;
    let mut local = generated_local_cloud(setup, n, &partition, rank, reach)?;
    // the ids: a prefix sum of the owned unknowns, then each ghost's from its owner
    let counts = comm::all_gather(world, local.owned_unknown_count() as u64);
    let starts: Vec<usize> = std::iter::once(0)
        .chain(counts.iter().scan(0, |at, &c| {
            *at += c as usize;
            Some(*at)
        }))
        .collect();
    local.number_owned(starts[rank], starts[size]);
    let wanted: Vec<u32> = ghost_unknowns(&local)
        .iter()
        .map(|&(i, _)| local.global[i])
        .collect();
    let ids = comm::fetch(
        world,
        &wanted,
        |g| partition.owner(g as usize),
        |g| local.owned_id_of(g),
    );
    let of: std::collections::HashMap<u32, u32> = wanted.into_iter().zip(ids).collect();
    local.number_ghosts(|g| of[&g]);
    Ok(Held {
        local,
        starts,
        step,
        particles: nodes.total,
        generation: "per rank",
    })
}

/// hypre GMRES + BoomerAMG on the ranks' rows together.
fn solve<C: Communicator>(
    world: &C,
    rows: &OwnedRows,
    o: &Options,
) -> std::result::Result<(Vec<f64>, anisph_hypre::Report), anisph_hypre::HypreError> {
    let (row_ptr, cols, vals) = rows.matrix.parts();
    let a = anisph_hypre::CsrRef {
        n: rows.matrix.nrows(),
        row_ptr,
        cols,
        vals,
    };
    anisph_hypre::solve_distributed(
        world,
        anisph_hypre::RankRows {
            first: rows.first,
            rows: a,
        },
        &rows.rhs,
        anisph_hypre::Method::Gmres { restart: o.restart },
        &anisph_hypre::BoomerAmgParams::default(),
        o.tol,
        o.max_iter,
    )
}

/// This rank's owned particles and their fields.
fn piece<const D: usize>(
    d: &anisph::assembly::Discretisation<'_, D>,
    local: &LocalCloud<D>,
    pressure: &[f64],
    velocity: &[[f64; D]],
    rank: usize,
) -> PointData {
    let own = &local.owned;
    let positions: Vec<[f64; D]> = own.iter().map(|&i| d.cloud.positions[i]).collect();
    let mut data = PointData::new(&positions);
    data.scalar("pressure", own.iter().map(|&i| pressure[i]).collect());
    if let Some(pe) = &d.problem.exact_pressure {
        data.scalar("exact_pressure", own.iter().map(|&i| pe[i]).collect());
    }
    let u: Vec<[f64; D]> = own.iter().map(|&i| velocity[i]).collect();
    data.vector("velocity", &u);
    data.integer("kind", own.iter().map(|&i| d.cloud.kinds[i].code()));
    data.integer("rank", own.iter().map(|_| rank as i64));
    data
}

/// Each rank's piece (`.vtu`, and `.csv` where the case's `[output] csv` rule says so for
/// `particles`), and rank 0's `.pvtu`; the file names (rank 0).
fn write_outputs<C: Communicator>(
    world: &C,
    o: &Options,
    piece: &PointData,
    dimension: usize,
    particles: usize,
) -> Result<Vec<String>> {
    let Some(dir) = &o.out else {
        return Ok(Vec::new());
    };
    if world.rank() == 0 {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    world.barrier();
    let format = VtuFormat::default();
    let name = |r: usize, ext: &str| format!("solution_{r:04}.{ext}");
    let rank = world.rank() as usize;
    write_vtu(&dir.join(name(rank, "vtu")), piece, format)?;
    let csv = o.case_output.writes_csv(particles);
    if csv {
        write_csv(&dir.join(name(rank, "csv")), piece, dimension)?;
    }
    world.barrier();
    if rank != 0 {
        return Ok(Vec::new());
    }
    let ranks = 0..world.size() as usize;
    let pieces: Vec<String> = ranks.clone().map(|r| name(r, "vtu")).collect();
    let pvtu = dir.join("solution.pvtu");
    anisph::io::write_atomic(&pvtu, to_pvtu(piece, &pieces, format).as_bytes())?;
    let mut files = pieces;
    files.push("solution.pvtu".into());
    if csv {
        files.extend(ranks.map(|r| name(r, "csv")));
    }
    Ok(files)
}

/// The errors over every rank's owned unknowns (`NaN` without an exact solution).
fn combine_errors<C: Communicator>(world: &C, errors: Option<OwnedErrors>) -> [f64; 4] {
    let parts = errors.unwrap_or_default().to_array();
    let (l2, mx) = (comm::sum(world, parts), comm::max(world, parts));
    // sums for the L2 parts (0, 1, 4, 5), maxima for the max parts (2, 3, 6, 7)
    let pick: [f64; 8] = std::array::from_fn(|k| if k % 4 < 2 { l2[k] } else { mx[k] });
    match errors {
        Some(_) => OwnedErrors::from_array(pick).errors(),
        None => [f64::NAN; 4],
    }
}

/// Every rank's report on rank 0.
fn gather_reports<C: Communicator>(world: &C, mine: &RankReport) -> Option<Vec<RankReport>> {
    let counts = [mine.owned, mine.ghosts, mine.unknowns].map(|c| c as f64);
    let mut flat = counts.to_vec();
    flat.push(mine.peak_mb);
    flat.extend_from_slice(&mine.seconds);
    let all = comm::gather(world, &flat)?;
    Some(
        all.chunks(flat.len())
            .map(|c| RankReport {
                owned: c[0] as usize,
                ghosts: c[1] as usize,
                unknowns: c[2] as usize,
                peak_mb: c[3],
                seconds: std::array::from_fn(|k| c[4 + k]),
            })
            .collect(),
    )
}

/// The serial comparison (`--check-serial`): the rows and the solution gathered on rank 0
/// against the serial assembly and a sparse LU solve of it (rank 0 generates the whole cloud).
fn check_serial<C: Communicator, const D: usize>(
    world: &C,
    setup: &Setup<D>,
    o: &Options,
    rows: &OwnedRows,
    x: &[f64],
) -> Result<Option<SerialCheck>> {
    if !o.check_serial {
        return Ok(None);
    }
    let (row_ptr, cols, vals) = rows.matrix.parts();
    let lengths: Vec<u32> = row_ptr.windows(2).map(|w| (w[1] - w[0]) as u32).collect();
    let gathered = (
        comm::gather(world, &lengths),
        comm::gather(world, cols),
        comm::gather(world, vals),
        comm::gather(world, &rows.rhs),
        comm::gather(world, x),
        comm::gather(world, &rows.particles),
    );
    let (Some(lengths), Some(cols), Some(vals), Some(rhs), Some(x), Some(particles)) = gathered
    else {
        return Ok(None);
    };
    let mut row_ptr = vec![0usize];
    for l in &lengths {
        row_ptr.push(row_ptr.last().unwrap() + *l as usize);
    }
    let n = lengths.len();
    // the ranks' rows in rank order are the ids 0..n
    let all = OwnedRows {
        first: 0,
        matrix: CsrMatrix::from_parts(n, n, row_ptr, cols, vals),
        rhs,
        particles: particles.clone(),
        owned: 0,
        ghosts: 0,
    };
    let (a, b) = anisph::analysis::distributed::gather_serial(&[all]);
    let serial = with_discretisation(setup, o.n, |d| {
        anisph::assembly::assemble(
            &d.scheme,
            d.ctx,
            d.cloud,
            d.problem,
            d.compatibility_tolerance,
        )
    })?;
    let (matrix_difference, same_pattern) =
        difference_from_serial(&serial.matrix, &serial.rhs, &a, &b);
    let lu = Setup {
        solver: SolverKind::Direct,
        ..setup.clone()
    };
    let (level, solution) = anisph::analysis::run_level(&lu, o.n)?;
    let (mut diff, mut scale) = (0.0_f64, 0.0_f64);
    for (&g, &xi) in particles.iter().zip(&x) {
        let p = solution.pressure[g as usize];
        diff = diff.max((xi - p).abs());
        scale = scale.max(p.abs());
    }
    Ok(Some(SerialCheck {
        matrix_difference,
        same_pattern,
        solution_difference: diff / scale,
        serial_errors: [level.err_p, level.err_p_max, level.err_u, level.err_u_max],
    }))
}

/// The process's peak resident memory in MB (`VmHWM` of /proc/self/status; 0 elsewhere).
fn peak_mb() -> f64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
        .map_or(0.0, |kb| kb / 1024.0)
}
