//! `anisph monotone CASE.toml` and `anisph study monotone`: the monotonicity report and the
//! monotonicity studies (rotated anisotropy test, anisotropy sweep).

use anisph::analysis::monotone::{analyse, MonotoneParams, MonotoneReport};
use anisph::analysis::sweep::{rotated_test, sweep_point, RotatedRow, SweepChoices, SweepRow};
use anisph::analysis::with_discretisation;
use anisph::cloud::Distribution;
use anisph::io::{write_atomic, Case};
use anisph::scheme::SchemeKind;
use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;

/// Arguments of `anisph monotone`.
#[derive(clap::Args)]
pub struct MonotoneArgs {
    /// The case file (TOML); its `n`, else its first level, is analysed.
    case: PathBuf,
    #[command(flatten)]
    choices: super::Choices,
    /// Cells per side (default: the case's `n` or first level).
    #[arg(long)]
    n: Option<usize>,
    /// Write the report as JSON to FILE.
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
}

/// Prints a report in full.
pub fn print_report(r: &MonotoneReport) {
    let opt =
        |v: Option<usize>| v.map_or("not computed (too large)".to_string(), |n| n.to_string());
    println!("  unknowns                         {}", r.unknowns);
    println!("  max |row sum| / max |diagonal|   {:.2e}", r.max_row_sum);
    if let Some(l) = r.linear_residual {
        println!("  linear-field residual (relative) {l:.2e}");
    }
    println!(
        "  positive off-diagonals           {} in {} rows; worst A_IJ/A_II = {:.3e}{}",
        r.positive_offdiagonals,
        r.positive_offdiagonal_rows,
        r.worst_positive_ratio,
        r.worst_positive_particle
            .map_or(String::new(), |p| format!(" (particle {p})"))
    );
    println!(
        "  rows not diagonally dominant     {} (strictly dominant: {})",
        r.rows_not_diagonally_dominant, r.strictly_dominant_rows
    );
    println!(
        "  unknowns not connected to Γ_D    {}",
        r.unknowns_not_connected
    );
    println!("  Z-matrix                         {}", r.z_matrix);
    println!(
        "  M-matrix certificate (A u = 1)   {}",
        match r.m_matrix_certificate {
            Some(true) => "u > 0: nonsingular M-matrix",
            Some(false) => "FAILS",
            None => "n/a (not a Z-matrix)",
        }
    );
    println!(
        "  negative entries of A^-1         {}{}",
        opt(r.inverse_negative_entries),
        r.inverse_min_over_max
            .map_or(String::new(), |m| format!(" (min/max = {m:.2e})"))
    );
    if !r.solves.is_empty() {
        println!("  solves (items 5, 7)              {}", r.solves);
    }
    println!("  DMP test (g = 0, p_D in [0,1])   overshoot {:.2e}, undershoot {:.2e} (0: within the data range)", r.dmp_overshoot.max(0.0), r.dmp_undershoot.max(0.0));
    println!("  point source at the centre       undershoot {:.2e} of max p (p_D = 0; negative p violates g >= 0 => p >= 0)", r.source_undershoot);
    if let Some(l) = &r.limited {
        println!("  with the afc limiter             {} rows with negative couplings limited (the nonlinear scheme's maximum principle):", l.rows_with_negative_couplings);
        println!("    DMP test                       violation {:.2e} ({} Picard steps, {} rows limited at the solution)", l.dmp_max_violation, l.dmp_picard_iterations, l.dmp_limited_rows);
        println!("    point source                   undershoot {:.2e} ({} Picard steps, {} rows limited at the solution)", l.source_undershoot, l.source_picard_iterations, l.source_limited_rows);
    }
    println!(
        "  Dirichlet couplings < 0          {}",
        r.negative_boundary_couplings
    );
    if let Some(b) = &r.bouchon {
        println!(
            "  Bouchon: m(A_S) = {:.3e}, eta(A_S) = {:.3e} raw / {:.3e} (couplings < 1e-3 a_ii ignored), ||A~||_inf = {:.3e}, ||A~||/m = {:.3}",
            b.m_spherical, b.eta_raw, b.eta_thresholded, b.perturbation_norm, b.ratio
        );
        println!(
            "  spherical part A_S               {} positive off-diagonals; {}",
            b.spherical_positive_offdiagonals,
            match b.spherical_m_matrix {
                Some(true) => "M-matrix (certificate passes)",
                Some(false) => "Z-matrix, certificate FAILS",
                None => "not a Z-matrix",
            }
        );
    }
    if r.infeasible_rows + r.widened_rows > 0 || r.scheme == "seibold" {
        println!(
            "  seibold stencils                 {} widened, {} infeasible (least squares, flagged)",
            r.widened_rows, r.infeasible_rows
        );
    }
    println!(
        "  => {}",
        if r.is_monotone() {
            "monotone"
        } else {
            "NOT monotone"
        }
    );
}

/// `auto (relative residual 1e-13)`: the analysis's solver as the parameter line prints it.
fn solver_label(s: &anisph::linalg::SolverKind) -> String {
    use anisph::linalg::SolverKind;
    match s {
        SolverKind::Direct => s.label(),
        SolverKind::Krylov { params, .. }
        | SolverKind::Hypre { params, .. }
        | SolverKind::Auto { params } => {
            format!("{} (relative residual {:.0e})", s.label(), params.tolerance)
        }
    }
}

/// `anisph monotone CASE.toml`.
pub fn run(args: &MonotoneArgs) -> Result<()> {
    let mut case = Case::from_path(&args.case)?;
    // the analysis solves with its own solver (auto to 1e-13), so there is no --solver here
    args.choices.apply(&mut case, None)?;
    let n = super::cells_per_side(args.n, &case)?;
    if let Some(path) = &args.json {
        super::check_output_file(path)?;
    }
    println!(
        "anisph monotone {}: scheme {}, n = {n}, kappa {}, {}",
        case.source,
        case.scheme,
        case.kappa,
        case.particles_label()
    );
    let params = MonotoneParams {
        limiter: case.solve_options.limiter,
        ..MonotoneParams::default()
    };
    println!(
        "  (dense inverse up to {} unknowns; DMP seed {}; eta threshold {:.0e}; tolerance {:.0e}; solver {})",
        params.inverse_limit,
        params.dmp_seed,
        params.eta_threshold,
        params.tolerance,
        solver_label(&params.solver)
    );
    let report = case.in_dimension(AnalyseTask { n, params: &params })??;
    print_report(&report);
    if let Some(path) = &args.json {
        write_atomic(
            path,
            serde_json::to_string_pretty(&report)
                .context("serialising")?
                .as_bytes(),
        )?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

/// [`analyse`] of a case in its dimension.
struct AnalyseTask<'a> {
    n: usize,
    params: &'a MonotoneParams,
}

impl anisph::io::InDimension for AnalyseTask<'_> {
    type Output = anisph::Result<anisph::analysis::monotone::MonotoneReport>;
    fn run<const D: usize>(self, setup: anisph::analysis::Setup<D>) -> Self::Output {
        with_discretisation(&setup, self.n, |d| analyse(d, self.params))
    }
}

/// Arguments of `anisph study monotone`.
#[derive(clap::Args)]
pub struct StudyArgs {
    /// One scheme instead of all.
    #[arg(long)]
    scheme: Option<SchemeKind>,
    /// Convergence levels of the sweep, comma separated (default 20,40,80).
    #[arg(long, value_delimiter = ',', default_value = "20,40,80")]
    levels: Vec<usize>,
    /// Cells per side of the sweep's monotonicity checks.
    #[arg(long, default_value_t = 16)]
    n_check: usize,
    /// Cells per side of the rotated test.
    #[arg(long, default_value_t = 40)]
    n_rotated: usize,
    /// Anisotropy ratios of the sweep, comma separated.
    #[arg(long, value_delimiter = ',', default_value = "1,2,4,10,100,1000")]
    ratios: Vec<f64>,
    /// Rotation angles of the sweep in degrees, comma separated.
    #[arg(long, value_delimiter = ',', default_value = "0,30,45")]
    angles: Vec<f64>,
    /// Run the sweep on jittered particles (eps 0.3, seed 7) too, not only on the lattice.
    #[arg(long)]
    jitter: bool,
    /// Monotone fall-back of every run: none (default) or afc (flux-corrected; the DMP
    /// columns are then the nonlinear scheme's, with its Picard steps).
    #[arg(long, default_value = "none")]
    limiter: anisph::solve::Limiter,
    /// Gradient of the sweep's runs (velocity and deviatoric part): corrected (default) or
    /// quadratic.
    #[arg(long, default_value = "corrected")]
    gradient: anisph::operators::GradientKind,
    /// Write the results as JSON to FILE.
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// No progress bar.
    #[arg(long, short)]
    quiet: bool,
}

fn yes(b: bool) -> &'static str {
    if b {
        "yes"
    } else {
        "NO"
    }
}

/// `anisph study monotone`.
pub fn study(o: &StudyArgs) -> Result<()> {
    super::check_levels(&Some(o.levels.clone()))?;
    if let Some(path) = &o.json {
        super::check_output_file(path)?;
    }
    let schemes = o
        .scheme
        .map_or_else(|| SchemeKind::ALL.to_vec(), |s| vec![s]);
    check_sweep(o)?;
    let (ratios, angles) = (&o.ratios, &o.angles);
    let jitter = Distribution::Jitter {
        amplitude: 0.3,
        seed: 7,
    };
    let distributions: &[Distribution] = if o.jitter {
        &[Distribution::Uniform, jitter]
    } else {
        &[Distribution::Uniform]
    };
    let lv: Vec<String> = o.levels.iter().map(|n| n.to_string()).collect();
    println!("anisph study monotone");
    println!("  rotated test: unit square, M = R(30deg) diag(1, 1e-3) R^T, p = 0 on the boundary, g = 1 on |x-1/2|,|y-1/2| < 0.1; n = {}; uniform and jitter eps 0.3", o.n_rotated);
    let list = |v: &[f64]| {
        v.iter()
            .map(|x| x.to_string())
            .collect::<Vec<_>>()
            .join(" ")
    };
    let on = if o.jitter {
        "uniform and jitter eps 0.3"
    } else {
        "uniform"
    };
    println!(
        "  sweep: M = R(angle) diag(1, 1/ratio) R^T, ratios {}, angles {}; monotonicity on n = {} ({on});",
        list(ratios),
        list(angles),
        o.n_check
    );
    println!(
        "         convergence on the problem of docs/method.md §10, {on}, levels {}; kappa 1.3, cubic spline, gradient {}, limiter {}",
        lv.join(","),
        o.gradient,
        o.limiter
    );
    let total = schemes.len() * (2 + ratios.len() * angles.len() * distributions.len());
    let pb = if o.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(total as u64)
    };
    pb.set_style(
        ProgressStyle::with_template("{spinner} [{elapsed_precise}] {bar:30} {pos}/{len}  {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let mut rotated: Vec<RotatedRow> = Vec::new();
    for &s in &schemes {
        for dist in [Distribution::Uniform, jitter] {
            pb.set_message(format!("rotated test, {s}, {dist}"));
            rotated.push(rotated_test(s, dist, o.n_rotated, 1000.0, o.limiter)?);
            pb.inc(1);
        }
    }
    let mut sweep: Vec<SweepRow> = Vec::new();
    for &s in &schemes {
        for &dist in distributions {
            for &ratio in ratios {
                for &angle in angles {
                    pb.set_message(format!("sweep, {s}, {dist}, ratio {ratio} at {angle} deg"));
                    sweep.push(sweep_point(
                        s,
                        ratio,
                        angle,
                        o.n_check,
                        &o.levels,
                        SweepChoices {
                            distribution: dist,
                            limiter: o.limiter,
                            gradient: o.gradient,
                        },
                    )?);
                    pb.inc(1);
                }
            }
        }
    }
    pb.finish_and_clear();

    print_rotated(&rotated, o.n_rotated);
    print_sweep(&sweep, o.n_check, &lv, o.jitter);
    if let Some(path) = &o.json {
        let v = serde_json::json!({ "rotated": rotated, "sweep": sweep, "levels": o.levels, "n_check": o.n_check, "n_rotated": o.n_rotated });
        write_atomic(
            path,
            serde_json::to_string_pretty(&v)
                .context("serialising")?
                .as_bytes(),
        )?;
        println!("\nwrote {}", path.display());
    }
    Ok(())
}

/// Refuses ratios below 1 and angles that are not finite.
fn check_sweep(o: &StudyArgs) -> Result<()> {
    if let Some(r) = o.ratios.iter().find(|r| !(r.is_finite() && **r >= 1.0)) {
        anyhow::bail!(anisph::Error::parameter(
            "ratios",
            format!("{r} is not an anisotropy ratio (a finite number >= 1)")
        ));
    }
    if let Some(a) = o.angles.iter().find(|a| !a.is_finite()) {
        anyhow::bail!(anisph::Error::parameter(
            "angles",
            format!("{a} is not an angle in degrees")
        ));
    }
    Ok(())
}

/// The rotated test's table.
fn print_rotated(rotated: &[RotatedRow], n_rotated: usize) {
    println!(
        "\nRotated anisotropy test (1000:1 at 30 deg), n = {}:",
        n_rotated
    );
    println!(
        "{:<16} {:<24} {:>10} {:>10} {:>12} {:>9} {:>12} {:>10}",
        "scheme", "distribution", "min p", "max p", "undershoot", "p<0", "DMP over", "monotone"
    );
    for r in rotated {
        println!(
            "{:<16} {:<24} {:>10.3e} {:>10.3e} {:>11.2}% {:>9} {:>12.2e} {:>10}",
            r.scheme,
            r.distribution,
            r.min_p,
            r.max_p,
            100.0 * r.undershoot_relative,
            r.negative_particles,
            r.report.dmp_overshoot.max(0.0),
            yes(r.report.is_monotone())
        );
    }
}

/// The anisotropy sweep's table.
fn print_sweep(sweep: &[SweepRow], n_check: usize, lv: &[String], with_particles: bool) {
    // the particles' column only when the sweep runs on more than the lattice
    let particles = |label: &str| {
        if with_particles {
            format!(" {label:<7}")
        } else {
            String::new()
        }
    };
    println!(
        "\nAnisotropy sweep (monotonicity on n = {}, convergence over n = {}):",
        n_check,
        lv.join(",")
    );
    println!(
        "{:<16}{} {:>6} {:>5} {:>4} {:>6} {:>9} {:>9} {:>9} {:>7} {:>9} {:>8} {:>7} {:>7}",
        "scheme",
        particles("cloud"),
        "ratio",
        "angle",
        "Z",
        "M-cert",
        "A^-1 < 0",
        "DMP viol",
        "pt-src u",
        "A_S Z",
        "||A~||/m",
        "infeas.",
        "alpha_p",
        "alpha_u"
    );
    let limited = sweep.iter().any(|r| r.report.limited.is_some());
    if limited {
        println!("  afc: rows with negative couplings (limited); DMP violation and point-source undershoot of the flux-corrected solves on n = {n_check}; Picard steps of those two / the most of a convergence level");
    }
    for r in sweep {
        let m = &r.report;
        println!(
            "{:<16}{} {:>6} {:>5} {:>4} {:>6} {:>9} {:>9.1e} {:>9.1e} {:>7} {:>9} {:>8} {:>7} {:>7}",
            r.scheme,
            particles(r.convergence.distribution.split('(').next().unwrap_or("")),
            r.ratio,
            r.angle,
            yes(m.z_matrix),
            m.m_matrix_certificate.map_or("-", yes),
            m.inverse_negative_entries
                .map_or("-".to_string(), |n| n.to_string()),
            m.dmp_max_violation,
            m.source_undershoot,
            m.bouchon
                .map_or("-", |b| yes(b.spherical_positive_offdiagonals == 0)),
            m.bouchon
                .map_or("-".to_string(), |b| format!("{:.3}", b.ratio)),
            m.infeasible_rows,
            r.convergence
                .alpha_p
                .map_or("-".to_string(), |a| format!("{a:.2}")),
            r.convergence
                .alpha_u
                .map_or("-".to_string(), |a| format!("{a:.2}")),
        );
        if let Some(l) = &m.limited {
            let level_steps = (r.convergence.levels.iter())
                .filter_map(|l| l.limiter.as_ref().map(|x| x.picard_iterations))
                .max()
                .unwrap_or(0);
            println!(
                "{:<16}{}   afc: {:>4} rows, DMP viol {:.1e}, pt-src u {:.1e}, Picard {} {} / {}",
                "",
                particles(""),
                l.rows_with_negative_couplings,
                l.dmp_max_violation,
                l.source_undershoot,
                l.dmp_picard_iterations,
                l.source_picard_iterations,
                level_steps
            );
        }
    }
}
