//! `anisph`: meshless solver for $-\nabla\cdot(M\nabla p) = g$ on particle clouds.

mod commands;
mod plot;
mod report;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "anisph",
    version,
    about = "Meshless SPH solver for -div(M grad p) = g in anisotropic heterogeneous media"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    /// Do not refuse a run whose estimated memory exceeds what the machine has available.
    #[arg(long, global = true)]
    no_memory_check: bool,
    /// The memory in GB a run may count on (default: what the system has available); the
    /// memory checks of the run and of a sparse LU refuse what would not fit in it.
    #[arg(long, global = true, value_name = "GB", value_parser = positive_gigabytes)]
    memory: Option<f64>,
}

/// A `--memory` value: a positive, finite number of GB.
fn positive_gigabytes(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!("`{s}` is not a positive number of GB")),
    }
}

#[derive(Subcommand)]
enum Command {
    /// Studies: `deck` (the Lukyanov-Vuik table; --dim 3), `distortion`, `layered`, `monotone`, or a case file.
    Study(Box<commands::study::StudyArgs>),
    /// Solve a case at one level and print a summary (with the monotonicity line).
    Solve(commands::solve::SolveArgs),
    /// Monotonicity report (M-matrix, inverse sign, DMP, Bouchon) of a case's system.
    Monotone(commands::monotone::MonotoneArgs),
    /// Draw the particles of a result CSV coloured by a field (PNG or SVG).
    Plot(commands::plot::PlotArgs),
    /// Write a case's tensor at the cells of a grid (.npy or .vti), as `tensor = { grid }` reads it
    Grid(commands::grid::GridArgs),
    /// Time every phase (neighbours, assembly, AMG, solve, SpMV) at given sizes.
    Bench(commands::bench::BenchArgs),
    /// List the discretisation schemes.
    Schemes,
}

fn main() -> ExitCode {
    quiet_on_broken_pipe();
    let cli = Cli::parse();
    remove_outputs_on_interrupt();
    anisph::set_memory_check(!cli.no_memory_check);
    anisph::set_memory_limit(cli.memory.map(|gb| (gb * 1e9) as u64));
    let result = anisph::neighbours::check_environment()
        .map_err(anyhow::Error::from)
        .and_then(|()| run(cli.command));
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", message(&e));
            ExitCode::from(exit_code(&e))
        }
    }
}

/// Runs one subcommand.
fn run(command: Command) -> anyhow::Result<()> {
    match command {
        Command::Study(args) => commands::study::run(&args),
        Command::Monotone(args) => commands::monotone::run(&args),
        Command::Solve(args) => commands::solve::run(&args),
        Command::Plot(args) => commands::plot::run(&args),
        Command::Bench(args) => commands::bench::run(&args),
        Command::Grid(args) => commands::grid::run(&args),
        Command::Schemes => {
            commands::schemes::run();
            Ok(())
        }
    }
}

/// SIGINT/SIGTERM stop the run without leaving `.name.tmp-PID` files: the temporaries being
/// written are removed, and the exit code is 130 (the shell's for SIGINT).
fn remove_outputs_on_interrupt() {
    let installed = ctrlc::set_handler(|| {
        anisph::io::remove_pending_outputs();
        std::process::exit(130);
    });
    if let Err(e) = installed {
        eprintln!("warning: no handler for SIGINT/SIGTERM ({e}): an interrupted run may leave temporary files");
    }
}

/// Output piped into a reader that stops early (`anisph schemes | head -3`): `println!`
/// panics on the broken pipe. Exit quietly instead, with the shell's code for SIGPIPE (141),
/// as a C tool killed by the signal would report; any other panic keeps the default report.
/// Output files are unaffected: they are written to a temporary name and renamed when complete.
fn quiet_on_broken_pipe() {
    let default = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let message = info
            .payload()
            .downcast_ref::<String>()
            .map(String::as_str)
            .or_else(|| info.payload().downcast_ref::<&str>().copied())
            .unwrap_or("");
        if message.contains("Broken pipe") || message.contains("os error 32") {
            std::process::exit(141);
        }
        default(info);
    }));
}

/// The error and its causes on one line, `a: b: c`, leaving out a cause whose text the line
/// already ends with (an error that shows its cause in its own message and also gives it as
/// its source would print it twice; `anisph::Error::Io` no longer does).
fn message(e: &anyhow::Error) -> String {
    let mut line = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if line.is_empty() {
            line = text;
        } else if !line.ends_with(&text) {
            line = format!("{line}: {text}");
        }
    }
    line
}

/// 2 for bad input, 1 for numerical failures.
fn exit_code(e: &anyhow::Error) -> u8 {
    match e.downcast_ref::<anisph::Error>() {
        Some(err) if !err.is_input_error() => 1,
        _ => 2,
    }
}
