//! `anisph-mpi`: anisph's solve over MPI ranks.
//!
//! `mpirun -n P anisph-mpi solve CASE.toml [--n N] [--out DIR] [--check-serial]`: every rank
//! holds its range of the Morton curve and the ghost particles within the reach of its rows
//! (`anisph::analysis::distributed`): on a box lattice it generates only those; on a shaped or
//! graded cloud it generates the whole cloud and keeps them. It assembles its rows, and
//! the ranks solve together with hypre's GMRES + BoomerAMG over `MPI_COMM_WORLD`. Rank 0
//! prints the summary (global errors, iterations, halo and memory per rank, load imbalance)
//! and, with `--out`, each rank writes its `.vtu` piece (and its `.csv`, by the case's
//! `[output] csv` rule) and rank 0 the `.pvtu` that joins them and `summary.json`.
//!
//! An error on any rank is printed by that rank and ends every rank (`MPI_Abort`): exit code
//! 2 for bad input, 1 otherwise.

mod comm;
mod run;

use anyhow::Result;
use clap::{Parser, Subcommand};
use mpi::traits::*;
use std::path::PathBuf;

#[derive(Parser)]
#[command(
    name = "anisph-mpi",
    version,
    about = "anisph over MPI ranks (hypre's distributed BoomerAMG)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Solve a case on every rank of `mpirun -n P`.
    Solve {
        /// The case file.
        case: PathBuf,
        /// Cells per side (default: the case's `n`, else its first level).
        #[arg(long)]
        n: Option<usize>,
        /// Scheme (default: the case's); `seibold` is not distributed.
        #[arg(long)]
        scheme: Option<anisph::scheme::SchemeKind>,
        /// Gradient of the velocity and the deviatoric part (default: the case's).
        #[arg(long)]
        gradient: Option<anisph::operators::GradientKind>,
        /// GMRES relative-residual tolerance.
        #[arg(long, default_value_t = 1e-10)]
        tol: f64,
        /// GMRES iteration limit.
        #[arg(long, default_value_t = 500)]
        max_iter: usize,
        /// GMRES restart.
        #[arg(long, default_value_t = 50)]
        restart: usize,
        /// Directory for the `.vtu` pieces, the `.pvtu`, `summary.json` and (by the case's
        /// `[output] csv` rule) the `.csv` pieces.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Also assemble and solve serially on rank 0 (sparse LU) and report the differences.
        #[arg(long)]
        check_serial: bool,
    },
}

fn main() {
    let Some((universe, _)) = mpi::initialize_with_threading(mpi::Threading::Serialized) else {
        eprintln!("anisph-mpi: MPI could not be initialised");
        std::process::exit(1);
    };
    let world = universe.world();
    let cli = Cli::parse();
    match solve(&world, cli.command) {
        Ok(()) => {}
        Err(e) => {
            let code = match e.downcast_ref::<anisph::Error>() {
                Some(err) if !err.is_input_error() => 1,
                Some(_) => 2,
                None => 1,
            };
            eprintln!("anisph-mpi (rank {}): error: {e:#}", world.rank());
            world.abort(code);
        }
    }
}

fn solve<C: Communicator>(world: &C, command: Command) -> Result<()> {
    let Command::Solve {
        case: path,
        n,
        scheme,
        gradient,
        tol,
        max_iter,
        restart,
        out,
        check_serial,
    } = command;
    let mut case = anisph::io::Case::from_path(&path)?;
    if case.solve_options.limiter != anisph::solve::Limiter::None {
        // refused rather than solved without it: the answer would not be the one asked for
        return Err(anisph::Error::parameter(
            "scheme.limiter",
            "the distributed solve has no flux limiter: solve the case with `anisph solve` on one machine, or drop the key",
        )
        .into());
    }
    case.scheme = scheme.unwrap_or(case.scheme);
    case.gradient = gradient.unwrap_or(case.gradient);
    let options = run::Options {
        n: n.unwrap_or(case.n),
        tol,
        max_iter,
        restart,
        out,
        check_serial,
        case_output: case.output.clone(),
    };
    let task = run::Task {
        world,
        options: &options,
        case: path.display().to_string(),
    };
    if let Some(summary) = case.in_dimension(task)?? {
        print_summary(&summary);
    }
    Ok(())
}

fn print_summary(s: &run::Summary) {
    println!(
        "anisph-mpi: {} ({}D, n = {}, {}), {} particles, {} unknowns on {} ranks; generated {}; halo reach {:.1} h",
        s.case, s.dimension, s.n, s.scheme, s.particles, s.unknowns, s.ranks, s.generation, s.reach_over_h
    );
    println!("  rank     owned    ghosts  unknowns   peak MB   seconds: generate halo discretise assemble solve exchange output");
    for (r, k) in s.rank.iter().enumerate() {
        let t: Vec<String> = k.seconds.iter().map(|t| format!("{t:.3}")).collect();
        println!(
            "  {r:4} {:9} {:9} {:9} {:9.1}   {}",
            k.owned,
            k.ghosts,
            k.unknowns,
            k.peak_mb,
            t.join(" ")
        );
    }
    println!(
        "  load imbalance {:.3} (largest owned / mean)",
        s.load_imbalance
    );
    println!(
        "  hypre GMRES + BoomerAMG: {} iterations, relative residual {:.2e}{}",
        s.iterations,
        s.relative_residual,
        if s.converged { "" } else { " (NOT converged)" }
    );
    let [ep, epm, eu, eum] = s.errors;
    println!("  e_p = {ep:.4e} (max {epm:.4e}), e_u = {eu:.4e} (max {eum:.4e})");
    if let Some(c) = &s.serial {
        let [sp, spm, su, sum] = c.serial_errors;
        println!(
            "  serial check: matrix difference {:.2e} (pattern {}), solution difference {:.2e}; serial e_p = {sp:.4e} (max {spm:.4e}), e_u = {su:.4e} (max {sum:.4e})",
            c.matrix_difference,
            if c.same_pattern { "same" } else { "DIFFERENT" },
            c.solution_difference
        );
    }
    for f in &s.files {
        println!("  wrote {f}");
    }
}
