//! `anisph solve CASE.toml`: one solve at one level, with a summary and the monotonicity line.

use anisph::analysis::monotone::{analyse, MonotoneParams};
use anisph::analysis::{solve_discretisation, with_discretisation, LevelResult, Setup};
use anisph::io::Case;
use anisph::scheme::SchemeKind;
use anyhow::Result;
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `anisph solve`.
#[derive(clap::Args)]
pub struct SolveArgs {
    /// The case file (TOML).
    case: PathBuf,
    /// Cells per side (default: the case's `n`, else its first level).
    #[arg(long)]
    n: Option<usize>,
    /// Scheme (default: the case's).
    #[arg(long)]
    scheme: Option<SchemeKind>,
    /// Skip the monotonicity analysis (it costs two extra solves, and a dense inverse up to 3000 unknowns).
    #[arg(long)]
    no_monotone: bool,
}

fn solve<const D: usize>(
    setup: &Setup<D>,
    n: usize,
    monotone: bool,
) -> Result<(LevelResult, Option<String>, f64)> {
    let t0 = Instant::now();
    Ok(with_discretisation(setup, n, |d| {
        let setup_seconds = t0.elapsed().as_secs_f64();
        let (r, _) = solve_discretisation(d, setup.solver, n, t0)?;
        let m = if monotone {
            Some(analyse(d, &MonotoneParams::default())?.summary())
        } else {
            None
        };
        Ok((r, m, setup_seconds))
    })?)
}

/// Runs the solve and prints the summary.
pub fn run(args: &SolveArgs) -> Result<()> {
    let mut case = Case::from_path(&args.case)?;
    if let Some(s) = args.scheme {
        case.scheme = s;
    }
    let n = args.n.unwrap_or(case.n);
    let (r, mono, prep) = match case.dimension {
        1 => solve::<1>(&case.setup::<1>()?, n, !args.no_monotone)?,
        2 => solve::<2>(&case.setup::<2>()?, n, !args.no_monotone)?,
        _ => solve::<3>(&case.setup::<3>()?, n, !args.no_monotone)?,
    };
    println!("anisph solve {}", case.source);
    println!(
        "  {}D, tensor {}, particles {}, kappa {}, kernel {}",
        case.dimension,
        case.tensor_label(),
        case.distribution,
        case.kappa,
        case.kernel
    );
    println!(
        "  n = {n}: {} particles, {} unknowns, {:.1} neighbours per particle, {} non-zeros",
        r.particles, r.unknowns, r.neighbours, r.nnz
    );
    println!(
        "  scheme {}, solver {}: relative residual {:.2e}",
        case.scheme, r.solve.solver, r.solve.residual
    );
    println!(
        "  time: cloud + neighbours + operators {:.3} s, factorisation {:.3} s, solve {:.3} s, level total {:.3} s",
        prep, r.solve.setup_seconds, r.solve.solve_seconds, r.seconds
    );
    if r.err_p.is_finite() {
        println!(
            "  errors (relative, interior): p L2 {:.3e}, max {:.3e}; u L2 {:.3e}, max {:.3e}",
            r.err_p, r.err_p_max, r.err_u, r.err_u_max
        );
    }
    if let Some(m) = mono {
        println!("  {m}");
    }
    Ok(())
}
