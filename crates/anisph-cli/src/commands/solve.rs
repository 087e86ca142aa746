//! `anisph solve CASE.toml`: one solve at one level, a summary, the monotonicity line, and the
//! outputs (`.vtu`, `.csv`, MatrixMarket).

use anisph::analysis::monotone::{analyse, MonotoneParams};
use anisph::analysis::{solve_discretisation, with_discretisation, Setup};
use anisph::io::case::OutputOptions;
use anisph::io::{csv, mtx, output, vtk, Case};
use anisph::solve::DeviatoricForm;
use anyhow::{bail, Context, Result};
use indicatif::ProgressBar;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Arguments of `anisph solve`.
#[derive(clap::Args)]
pub struct SolveArgs {
    /// The case file (TOML).
    case: PathBuf,
    /// Write outputs to DIR (default: the case's [output] directory; with neither, no files are
    /// written).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Write no solution files (.vtu, .csv, matrix), not even to the case's [output] directory
    /// (`--json` is still written).
    #[arg(long, conflicts_with_all = ["out", "export_matrix"])]
    no_output: bool,
    /// Also write the assembled system: <case>_A.mtx, <case>_b.mtx and the solution <case>_x.mtx.
    #[arg(long)]
    export_matrix: bool,
    /// Cells per side (default: the case's `n`, else its first level).
    #[arg(long)]
    n: Option<usize>,
    #[command(flatten)]
    choices: super::Choices,
    #[arg(long, help = super::SOLVER_HELP)]
    solver: Option<anisph::linalg::SolverKind>,
    /// How GMRES/BiCGStab + AMG of the spherical part apply a full scheme's deviatoric part:
    /// `factored` (Div M_D Grad as a product, not multiplied out) or `assembled` (default: the
    /// case's `[solver] deviatoric`, else factored). Writing the matrix out takes `assembled`.
    #[arg(long, value_name = "FORM", value_parser = parse_deviatoric)]
    deviatoric: Option<anisph::solve::DeviatoricForm>,
    /// Write the level's results as JSON to FILE: errors, sizes, the solve, the wells, the
    /// outflow per boundary part and the mass balance.
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// Skip the monotonicity analysis (two extra solves, and a dense inverse up to 3000 unknowns).
    #[arg(long)]
    no_monotone: bool,
    /// Only errors.
    #[arg(long, short, conflicts_with = "verbose")]
    quiet: bool,
    /// More detail (the full monotonicity report).
    #[arg(long, short)]
    verbose: bool,
}

struct Phases {
    bar: ProgressBar,
    start: Instant,
    lines: Vec<(String, f64)>,
}

impl Phases {
    fn new(quiet: bool) -> Self {
        Self {
            bar: super::spinner(quiet, "{msg}", Duration::from_millis(200)),
            start: Instant::now(),
            lines: Vec::new(),
        }
    }
    fn phase(&mut self, name: &str) {
        let t = self.start.elapsed().as_secs_f64();
        self.lines.push((name.to_string(), t));
        self.bar.set_message(name.to_string());
    }
    /// Splits the phase under way into the named parts that took the given seconds, from its
    /// start; the last part takes whatever time is left until the next phase.
    fn split_current(&mut self, parts: &[(&str, f64)], last: &str) {
        let Some((_, mut t)) = self.lines.pop() else {
            return;
        };
        for &(name, seconds) in parts {
            self.lines.push((name.to_string(), t));
            t += seconds;
        }
        self.lines.push((last.to_string(), t));
    }
    /// `(name, seconds)` for every phase.
    fn finish(self) -> Vec<(String, f64)> {
        self.bar.finish_and_clear();
        let end = self.start.elapsed().as_secs_f64();
        let mut out = Vec::new();
        for (k, (name, t)) in self.lines.iter().enumerate() {
            let next = self.lines.get(k + 1).map_or(end, |l| l.1);
            out.push((name.clone(), next - t));
        }
        out
    }
}

/// The files a solve wrote, and the particles of a CSV left out by the size rule.
struct Written {
    files: Vec<PathBuf>,
    csv_skipped: Option<usize>,
}

/// The monotonicity analysis of a solve: not run (`None`: `--no-monotone`, pure Neumann), its
/// report, or why it could not be made (the solution stands; its outputs are written).
type Analysis =
    Option<std::result::Result<anisph::analysis::monotone::MonotoneReport, anisph::Error>>;

fn parse_deviatoric(s: &str) -> anisph::Result<anisph::solve::DeviatoricForm> {
    s.parse::<anisph::solve::DeviatoricForm>()
}

fn stem(case: &Path) -> String {
    case.file_stem()
        .map_or_else(|| "case".to_string(), |s| s.to_string_lossy().into_owned())
}

#[allow(clippy::too_many_arguments)]
fn solve<const D: usize>(
    setup: &Setup<D>,
    n: usize,
    args: &SolveArgs,
    out: Option<&Path>,
    opts: &OutputOptions,
    name: &str,
    phases: &mut Phases,
) -> Result<(anisph::analysis::LevelResult, Analysis, Written)> {
    phases.phase("cloud, neighbours, operators");
    let t0 = Instant::now();
    Ok(with_discretisation(setup, n, |d| {
        let t = d.times;
        let parts = [
            ("cloud", t.cloud),
            ("sampling", t.sampling),
            ("neighbours", t.neighbours),
        ];
        phases.split_current(&parts, "operators");
        phases.phase("assembly and solve");
        // the matrix written out must be the whole one
        let mut options = setup.solve_options;
        if out.is_some() && (opts.matrix || args.export_matrix) {
            options.deviatoric = DeviatoricForm::Assembled;
        }
        let (r, sol) = solve_discretisation(d, setup.solver, options, n, t0)?;
        let report = if args.no_monotone || sol.system.neumann.is_some() {
            None
        } else {
            phases.phase("monotonicity analysis");
            let params = MonotoneParams {
                limiter: setup.solve_options.limiter,
                ..MonotoneParams::default()
            };
            Some(analyse(d, &params).map(|mut m| {
                if let Some(order) = &setup.input_order {
                    // the particle as numbered in the point file
                    m.worst_positive_particle =
                        m.worst_positive_particle.map(|k| order[k] as usize);
                }
                m
            }))
        };
        let mut written = Vec::new();
        let mut csv_skipped = None;
        if let Some(dir) = out {
            phases.phase("writing outputs");
            std::fs::create_dir_all(dir).map_err(|cause| anisph::Error::io(dir, cause))?;
            let mut data = output::solution_fields(d, &sol, analysed(&report).map(|m| &m.flags));
            if let Some(order) = &setup.input_order {
                data.restore_order(order);
            }
            // the run's files appear together or not at all
            let mut files = anisph::io::OutputSet::new();
            if let Some(format) = opts.vtu {
                files.write_with(&dir.join(format!("{name}.vtu")), |w| {
                    vtk::write_vtu_to(w, &data, format)
                })?;
            }
            if opts.writes_csv(data.points.len()) {
                files.write_with(&dir.join(format!("{name}.csv")), |w| {
                    csv::write_csv_to(w, &data, D)
                })?;
            } else if opts.csv.is_none() {
                csv_skipped = Some(data.points.len());
            }
            if opts.matrix || args.export_matrix {
                let comment = format!(
                    "anisph {}: A p = b on the {} unknowns (interior and flux particles, ascending index{}{}), scheme {}",
                    name,
                    sol.system.unknowns.len(),
                    if setup.input_order.is_some() { " in Morton order, not the point file's" } else { "" },
                    if sol.system.neumann.is_some() { "; pure Neumann: last row/column are the zero-mean constraint and the multiplier" } else { "" },
                    setup.scheme
                );
                let (pa, pb, px) = (
                    dir.join(format!("{name}_A.mtx")),
                    dir.join(format!("{name}_b.mtx")),
                    dir.join(format!("{name}_x.mtx")),
                );
                files.write(
                    &pa,
                    mtx::matrix_to_mtx(&sol.system.matrix, &comment).as_bytes(),
                )?;
                files.write(
                    &pb,
                    mtx::vector_to_mtx(&sol.system.rhs, &comment).as_bytes(),
                )?;
                let mut x: Vec<f64> = sol
                    .system
                    .unknowns
                    .iter()
                    .map(|&i| sol.pressure[i])
                    .collect();
                if let Some(c) = &r.neumann {
                    x.push(c.multiplier);
                }
                files.write(&px, mtx::vector_to_mtx(&x, &comment).as_bytes())?;
            }
            written = files.commit()?;
        }
        // what follows is the discretisation's memory handed back (a large run's last second)
        phases.phase("releasing memory");
        Ok((
            r,
            report,
            Written {
                files: written,
                csv_skipped,
            },
        ))
    })?)
}

/// [`solve`] in the case's dimension.
struct SolveTask<'a> {
    n: usize,
    args: &'a SolveArgs,
    out: Option<&'a Path>,
    opts: &'a OutputOptions,
    name: &'a str,
    phases: &'a mut Phases,
}

impl anisph::io::InDimension for SolveTask<'_> {
    type Output = Result<(anisph::analysis::LevelResult, Analysis, Written)>;
    fn run<const D: usize>(self, setup: Setup<D>) -> Self::Output {
        let t = self;
        solve(&setup, t.n, t.args, t.out, t.opts, t.name, t.phases)
    }
}

/// Runs the solve and prints the summary.
pub fn run(args: &SolveArgs) -> Result<()> {
    let mut case = Case::from_path(&args.case)?;
    args.choices.apply(&mut case, args.solver)?;
    if let Some(f) = args.deviatoric {
        case.set_deviatoric(f)?;
    }
    let n = super::cells_per_side(args.n, &case)?;
    let out = if args.no_output {
        None
    } else {
        args.out.clone().or_else(|| case.output.directory.clone())
    };
    let exporting = out.is_some() && (args.export_matrix || case.output.matrix);
    if exporting && case.deviatoric_given() == Some(anisph::solve::DeviatoricForm::Factored) {
        bail!(anisph::Error::parameter(
            if args.deviatoric.is_some() { "--deviatoric" } else { "solver.deviatoric" },
            "`factored` keeps the deviatoric part as a product, but writing the matrix out needs it multiplied out: drop one of the two (or say `assembled`)",
        ));
    }
    if let Some(dir) = &out {
        super::check_output_dir(dir)?;
    }
    if let Some(path) = &args.json {
        super::check_output_file(path)?;
    }
    let name = stem(&args.case);
    let mut phases = Phases::new(args.quiet);
    let task = SolveTask {
        n,
        args,
        out: out.as_deref(),
        opts: &case.output,
        name: &name,
        phases: &mut phases,
    };
    let (r, mono, written) = case.in_dimension(task)??;
    let times = phases.finish();
    if let Some(path) = &args.json {
        let report = serde_json::json!({
            "case": case.source,
            "dimension": case.dimension,
            "scheme": case.scheme.to_string(),
            "level": r,
        });
        let text = serde_json::to_string_pretty(&report).context("serialising the results")?;
        anisph::io::write_atomic(path, text.as_bytes())?;
    }
    if let Some(j) = (r.interfaces.as_ref()).filter(|j| j.has_unresolved_steep_stretches()) {
        eprintln!("warning: {}", steep_warning(j));
    }
    if args.quiet {
        if let Some(Err(e)) = &mono {
            eprintln!("warning: {}", not_analysed(e));
        }
        return Ok(());
    }
    println!("anisph solve {}", case.source);
    let particles = match &case.points {
        Some(p) => format!(
            "read from {} (numbered in {} order for the solve; outputs in the file's order)",
            p.display(),
            case.order
        ),
        None => format!("{}, n = {n}", case.particles_label()),
    };
    println!(
        "  {}D, tensor {}, particles {particles}, kappa {}, kernel {}",
        case.dimension,
        case.tensor_label(),
        case.kappa,
        case.kernel
    );
    println!("  boundary: {}", case.boundary_label());
    if let Some(c) = &r.neumann {
        println!(
            "  pure Neumann: integral of g {:.6e}, outflow {:.6e}, defect {:.3e} (relative {:.2e}, tolerance {:.0e}); multiplier {:.3e}; p has zero volume-weighted mean",
            c.compatibility.source_integral,
            c.compatibility.outflow,
            c.compatibility.defect,
            c.compatibility.relative,
            c.compatibility.tolerance,
            c.multiplier
        );
    }
    for w in &r.wells {
        println!(
            "  well {}: rate {:.6e}, pressure {:.6e} (weighted mean over its {} particles)",
            w.name, w.rate, w.pressure, w.particles
        );
    }
    print_flow(&r);
    if let Some(m) = &r.medium {
        println!(
            "  medium at the particles: log10(tr M/D) mean {:.3}, std {:.3}, range [{:.3}, {:.3}]; anisotropy (largest/smallest eigenvalue) up to {:.3}",
            m.log10_mean, m.log10_std, m.log10_min, m.log10_max, m.anisotropy_max
        );
    }
    if let Some(j) = &r.interfaces {
        print_interfaces(j);
    }
    println!(
        "  {} particles, {} unknowns, {:.1} neighbours per particle, {} non-zeros{}",
        r.particles,
        r.unknowns,
        r.neighbours,
        r.nnz,
        if r.factored {
            " in the spherical part (deviatoric part factored, not multiplied out)"
        } else {
            ""
        }
    );
    println!(
        "  scheme {}, solver {}: {} iteration(s), relative residual {:.2e}",
        case.scheme,
        r.solve.solver,
        r.solve.iterations,
        r.solve.residual.abs()
    );
    if let Some(l) = &r.limiter {
        println!(
            "  limiter afc: {} Picard steps to a relative residual {:.2e}; {} rows with negative couplings, {} limited at the solution",
            l.picard_iterations, l.residual, l.rows_with_negative_couplings, l.limited_rows
        );
    }
    let t: Vec<String> = times.iter().map(|(n, s)| format!("{n} {s:.3} s")).collect();
    println!(
        "  time: {} (solver set-up {:.3} s, solve {:.3} s)",
        t.join(", "),
        r.solve.setup_seconds,
        r.solve.solve_seconds
    );
    if r.err_p.is_finite() {
        println!(
            "  errors (relative, interior): p L2 {:.3e}, max {:.3e}; u L2 {:.3e}, max {:.3e}",
            r.err_p, r.err_p_max, r.err_u, r.err_u_max
        );
    }
    if r.neumann.is_some() && !args.no_monotone {
        println!("  monotonicity: not analysed (pure Neumann: singular without the zero-mean constraint)");
    }
    match &mono {
        Some(Ok(m)) => {
            println!("  {}", m.summary());
            if args.verbose {
                crate::commands::monotone::print_report(m);
            }
        }
        Some(Err(e)) => println!("  {}", not_analysed(e)),
        None => {}
    }
    if written.files.is_empty() {
        if args.no_output {
            println!("  (no outputs: --no-output)");
        } else if out.is_none() {
            println!("  (no outputs: give --out DIR or [output] directory)");
        }
    } else {
        for p in &written.files {
            println!("  wrote {}", p.display());
        }
    }
    if let Some(path) = &args.json {
        println!("  wrote {}", path.display());
    }
    if let Some(n) = written.csv_skipped {
        println!(
            "  (no CSV: {n} particles, more than {}; [output] csv = true writes it)",
            anisph::io::case::OutputOptions::CSV_AUTO_LIMIT
        );
    }
    Ok(())
}

/// What a smooth medium's unresolved steep stretches mean for the answer.
pub fn steep_warning(j: &anisph::scheme::InterfaceReport) -> String {
    format!(
        "the tensor, a smooth formula, changes by more than {:.0} % within a tenth of a smoothing length next to {} particles: the cloud does not resolve it, so it is treated as a jump there (line-harmonic means, one-sided gradients), but the error is not controlled (measured: a tanh layer of width 0.003 across an anisotropic box, e_p 1.3 at spacing 0.0125); refine until the change spans several spacings, or write it as a jump with step()",
        100.0 * anisph::scheme::STEEP_CHANGE,
        j.near
    )
}

/// The report of an analysis that was made.
fn analysed(a: &Analysis) -> Option<&anisph::analysis::monotone::MonotoneReport> {
    a.as_ref().and_then(|r| r.as_ref().ok())
}

/// The line saying why the monotonicity analysis is missing.
fn not_analysed(e: &anisph::Error) -> String {
    format!(
        "monotonicity: not analysed: {e} (the solution is not affected; --no-monotone \
         skips the analysis, `anisph monotone` runs it alone)"
    )
}

/// The outflow through each boundary part and the mass balance.
fn print_flow(r: &anisph::analysis::LevelResult) {
    let parts: Vec<String> = (r.boundary_flow.iter())
        .map(|p| {
            let mut notes = vec![p.condition.to_string()];
            notes.extend(p.prescribed.map(|q| format!("prescribed {q:.4e}")));
            notes.extend(p.exact.map(|q| format!("exact {q:.4e}")));
            format!("{} {:.4e} ({})", p.name, p.outflow, notes.join(", "))
        })
        .collect();
    println!(
        "  outflow through the boundary (integral of u.n of the solution): {}",
        parts.join(", ")
    );
    let b = &r.balance;
    println!(
        "  balance: sources {:.6e}, outflow {:.6e}; |sources - outflow| / {:.6e} (the larger of the integral of |g| and the through-flow) = {:.3e}",
        b.sources, b.outflow, b.scale, b.relative
    );
    if b.relative > BALANCE_WARNING {
        println!(
            "  warning: the mass balance is off by {:.0} % (more than {:.0} %): at this spacing the velocity at the boundary does not carry what the sources put in (a coarse cloud, or a well, hole or face under-resolved): refine with --n",
            100.0 * b.relative,
            100.0 * BALANCE_WARNING
        );
    }
}

/// The mass balance above which `solve` warns (anisph's choice: the shipped cases' balances
/// at their default levels are at most 0.2, an under-resolved well's 0.5–0.95).
const BALANCE_WARNING: f64 = 0.25;

/// The summary's line on the particles next to a jump of the medium.
fn print_interfaces(j: &anisph::scheme::InterfaceReport) {
    if j.one_sided {
        println!(
            "  jumps of the medium: {} particles next to one, gradients fitted on their own side (median share of the support there {:.2}; {} kept the full row)",
            j.near, j.median_side_share, j.fallbacks
        );
    } else if j.near > 0 {
        println!(
            "  jumps of the medium: {} particles next to one; the medium jumps on the scale of the support (median share on a particle's side {:.2} < {}), so gradients straddle the jumps: resolve the medium's cells with more particles (about 5 spacings per cell) or sample the grid with `sample = \"linear\"`",
            j.near, j.median_side_share, anisph::scheme::MIN_SIDE_SHARE
        );
    }
}
