//! `anisph study`: convergence studies. `study CASE.toml` runs a case over its levels;
//! `study deck | distortion | layered | monotone` are subcommands, each with the flags it uses.

use super::{check_levels, Choices, SOLVER_HELP};
use anisph::analysis::deck::{self, DeckParams};
use anisph::analysis::study::{run_levels, StudyReport, StudyRow};
use anisph::analysis::{LevelResult, Setup};
use anisph::io::{write_atomic, Case};
use anisph::linalg::SolverKind;
use anyhow::{bail, Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;

/// Arguments of `anisph study`.
#[derive(clap::Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct StudyArgs {
    #[command(subcommand)]
    study: Option<Study>,
    /// A case file (TOML): its convergence study over its `levels`.
    #[arg(required = true)]
    case: Option<PathBuf>,
    #[command(flatten)]
    run: RunArgs,
    #[command(flatten)]
    out: Outputs,
}

/// The studies with their own set-up.
#[derive(clap::Subcommand)]
enum Study {
    /// The deck's convergence table (docs/method.md §10 set-up); --dim 3 for the unit cube.
    Deck(DeckArgs),
    /// How particle irregularity affects each scheme (jitter, smooth map, four tensors).
    Distortion(super::distortion::DistortionArgs),
    /// The two-layer test: a tensor jump across x = a, for every scheme.
    Layered(super::layered::LayeredArgs),
    /// The monotonicity studies: the rotated test and the anisotropy sweep.
    Monotone(super::monotone::StudyArgs),
}

/// What a convergence study runs: the choices, the solver, the levels.
#[derive(clap::Args)]
struct RunArgs {
    #[command(flatten)]
    choices: Choices,
    #[arg(long, help = SOLVER_HELP)]
    solver: Option<SolverKind>,
    /// Levels n (cells per side), comma separated; default: the case's, or 20,40,80,160 for
    /// the deck (12,16,24,32,48 in 3D).
    #[arg(long, value_delimiter = ',')]
    levels: Option<Vec<usize>>,
}

/// Where a convergence study writes.
#[derive(clap::Args)]
struct Outputs {
    /// Write the results as JSON to FILE.
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// Write an HTML report with convergence plots (PNG and SVG) and the monotonicity of each
    /// row to DIR.
    #[arg(long, value_name = "DIR")]
    report: Option<PathBuf>,
    /// No progress bar.
    #[arg(long, short)]
    quiet: bool,
}

impl Outputs {
    /// Before hours of solves: the outputs must be writable.
    fn check(&self) -> Result<()> {
        if let Some(path) = &self.json {
            super::check_output_file(path)?;
        }
        if let Some(dir) = &self.report {
            super::check_output_dir(dir)?;
        }
        Ok(())
    }
}

/// Arguments of `anisph study deck`.
#[derive(clap::Args)]
struct DeckArgs {
    /// Dimension: 2 (the deck's table) or 3 (the unit cube, D = diag(1, 1/2, 1/4)).
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u8).range(2..=3))]
    dim: u8,
    #[command(flatten)]
    run: RunArgs,
    #[command(flatten)]
    out: Outputs,
}

pub(crate) fn progress(total: usize, quiet: bool) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(total as u64);
    pb.set_style(
        ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} solves  {msg}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    pb
}

/// Runs the study.
pub fn run(args: &StudyArgs) -> Result<()> {
    match &args.study {
        Some(Study::Deck(deck)) => convergence(&deck.run, &deck.out, |run, quiet, monotone| {
            run_deck(run, deck.dim, quiet, monotone)
        }),
        Some(Study::Distortion(d)) => super::distortion::run(d),
        Some(Study::Layered(l)) => super::layered::run(l),
        Some(Study::Monotone(m)) => super::monotone::study(m),
        None => {
            let case = args.case.as_ref().expect("clap requires the case");
            convergence(&args.run, &args.out, |run, quiet, monotone| {
                run_case(case, run, quiet, monotone)
            })
        }
    }
}

/// A convergence study: checks, runs `study` (with the progress bar unless quiet, and the
/// monotonicity of each row where a report is written), prints the table, writes the outputs.
fn convergence(
    run: &RunArgs,
    out: &Outputs,
    study: impl FnOnce(&RunArgs, bool, bool) -> Result<(StudyReport, Vec<String>, Summaries)>,
) -> Result<()> {
    run.choices.check()?;
    check_levels(&run.levels)?;
    out.check()?;
    let (report, header, extras) = study(run, out.quiet, out.report.is_some())?;
    print_table(&report);
    if let Some(dir) = &out.report {
        crate::report::write(dir, &report, &header, &extras)?;
        println!("\nwrote the report {}", dir.join("index.html").display());
    }
    if let Some(path) = &out.json {
        let text = serde_json::to_string_pretty(&report).context("serialising the report")?;
        write_atomic(path, text.as_bytes())?;
        println!("\nwrote {}", path.display());
    }
    Ok(())
}

/// What a report shows beside the table: the monotonicity of each row at its coarsest level,
/// and the particles of the first row there.
pub type Summaries = crate::report::Extras;

/// A case file's one row of a study, in its dimension.
struct CaseRows<'a> {
    label: String,
    distribution: String,
    levels: &'a [usize],
    quiet: bool,
    monotone: bool,
}

impl anisph::io::InDimension for CaseRows<'_> {
    type Output = Result<(Vec<StudyRow>, Summaries)>;
    fn run<const D: usize>(self, setup: Setup<D>) -> Self::Output {
        let rows = vec![(self.label, self.distribution, None, setup)];
        run_rows::<D>(rows, self.levels, self.quiet, self.monotone)
    }
}

fn run_rows<const D: usize>(
    rows: Vec<(String, String, Option<deck::DeckRow>, Setup<D>)>,
    levels: &[usize],
    quiet: bool,
    monotone: bool,
) -> Result<(Vec<StudyRow>, Summaries)> {
    let mut summaries = Summaries::default();
    let pb = progress(rows.len() * levels.len(), quiet);
    let mut out = Vec::new();
    for (tensor, distribution, deck_row, setup) in rows {
        pb.set_message(format!("{tensor} {distribution}"));
        let results: Vec<LevelResult> = run_levels(&setup, levels, |r| {
            pb.inc(1);
            pb.set_message(format!(
                "{tensor} {distribution}: n={} e_p={:.2e} ({:.1}s)",
                r.n, r.err_p, r.seconds
            ));
        })?;
        let steep = results.iter().find_map(|r| {
            (r.interfaces.as_ref())
                .filter(|j| j.has_unresolved_steep_stretches())
                .map(|j| (r.n, super::solve::steep_warning(j)))
        });
        if let Some((n, w)) = steep {
            pb.suspend(|| eprintln!("warning: {tensor} {distribution}, n = {n}: {w}"));
        }
        if monotone && summaries.cloud.is_none() {
            let title = format!("{distribution}, n = {}", levels[0]);
            summaries.cloud = Some(anisph::analysis::with_discretisation(
                &setup,
                levels[0],
                |d| Ok(crate::report::CloudPicture::new(d.cloud, title)),
            )?);
        }
        if monotone && setup.problem.boundary.is_pure_neumann() {
            summaries.monotone.push((
                format!("{tensor} {distribution}"),
                "monotonicity: not analysed (pure Neumann)".to_string(),
            ));
        } else if monotone {
            pb.set_message(format!(
                "{tensor} {distribution}: monotonicity at n={}",
                levels[0]
            ));
            let params = anisph::analysis::monotone::MonotoneParams {
                limiter: setup.solve_options.limiter,
                ..Default::default()
            };
            let m = anisph::analysis::with_discretisation(&setup, levels[0], |d| {
                anisph::analysis::monotone::analyse(d, &params)
            })?;
            summaries.monotone.push((
                format!("{tensor} {distribution}, n = {}", levels[0]),
                m.summary(),
            ));
        }
        let mut row = StudyRow::new(tensor, distribution, results);
        row.deck = deck_row;
        out.push(row);
    }
    pb.finish_and_clear();
    Ok((out, summaries))
}

fn run_deck(
    run: &RunArgs,
    dim: u8,
    quiet: bool,
    monotone: bool,
) -> Result<(StudyReport, Vec<String>, Summaries)> {
    let defaults = DeckParams::default();
    let c = &run.choices;
    let params = DeckParams {
        kappa: c.kappa.unwrap_or(defaults.kappa),
        seed: c.seed.unwrap_or(defaults.seed),
        scheme: c.scheme.unwrap_or(defaults.scheme),
        kernel: c.kernel.unwrap_or(defaults.kernel),
        gradient: c.gradient.unwrap_or(defaults.gradient),
        solver: run.solver.unwrap_or(defaults.solver),
        ..defaults
    };
    if dim == 3 {
        return run_deck_3d(run, params, quiet, monotone);
    }
    let levels = run.levels.clone().unwrap_or_else(|| vec![20, 40, 80, 160]);
    let lv: Vec<String> = levels.iter().map(|n| n.to_string()).collect();
    let mut header = Vec::new();
    header.push(
        "anisph study deck: the Lukyanov-Vuik table on the set-up of docs/method.md §10"
            .to_string(),
    );
    header.push(format!(
        "  domain (0,1)^2, Dirichlet on all faces, p = {}",
        deck::EXACT
    ));
    header.push("  D = diag(1, 1/4); N = R(30deg) D R(30deg)^T = [[13/16, 3*sqrt(3)/16], [3*sqrt(3)/16, 7/16]]".to_string());
    header.extend(deck_parameter_lines(&params, &lv));
    print_header(&header);
    let rows = deck::setups(&params)?
        .into_iter()
        .map(|(row, setup)| {
            (
                row.tensor.to_string(),
                row.distribution.to_string(),
                Some(row),
                setup,
            )
        })
        .collect();
    let report = StudyReport {
        scheme: params.scheme.to_string(),
        kernel: params.kernel.to_string(),
        kappa: params.kappa,
        h_definition: "smoothing length h = kappa * dx",
        parameters: serde_json::json!({
            "study": "deck", "exact": deck::EXACT, "levels": levels,
            "weak_jitter": params.weak, "high_jitter": params.high, "seed": params.seed,
            "solver": params.solver.label(),
        }),
        rows: Vec::new(),
    };
    let (rows, summaries) = run_rows::<2>(rows, &levels, quiet, monotone)?;
    Ok((StudyReport { rows, ..report }, header, summaries))
}

/// The header lines shared by the 2D and 3D deck studies: distortion, scheme, error model.
fn deck_parameter_lines(params: &DeckParams, levels: &[String]) -> [String; 3] {
    [
        format!("  weakly distorted = jitter eps {}, highly distorted = jitter eps {} (times dx, interior particles, seed {})", params.weak, params.high, params.seed),
        format!(
            "  scheme {}, kernel {}, gradient {}, kappa {} (h = kappa*dx), solver {}, levels n = {}",
            params.scheme,
            params.kernel,
            params.gradient.name(),
            params.kappa,
            params.solver.label(),
            levels.join(",")
        ),
        "  errors: relative discrete L2 over interior particles; fit e = C h^alpha by least squares in log-log".to_string(),
    ]
}

fn run_deck_3d(
    run: &RunArgs,
    params: DeckParams,
    quiet: bool,
    monotone: bool,
) -> Result<(StudyReport, Vec<String>, Summaries)> {
    let levels = run
        .levels
        .clone()
        .unwrap_or_else(|| vec![12, 16, 24, 32, 48]);
    let lv: Vec<String> = levels.iter().map(|n| n.to_string()).collect();
    let fmt_m = |m: [[f64; 3]; 3]| {
        let rows: Vec<String> = m
            .iter()
            .map(|r| {
                let c: Vec<String> = r.iter().map(|v| format!("{v:.4}")).collect();
                format!("[{}]", c.join(", "))
            })
            .collect();
        format!("[{}]", rows.join(", "))
    };
    let mut header = vec![
        "anisph study deck --dim 3: the deck's rows on the unit cube (no 3D table in the deck)"
            .to_string(),
        format!(
            "  domain (0,1)^3, Dirichlet on all faces, p = {}",
            deck::EXACT_3D
        ),
        format!(
            "  D = diag(1, 1/2, 1/4); N = R D R^T, R = Rz(30deg) Rx(30deg) = {}",
            fmt_m(deck::tensor_3d("N"))
        ),
    ];
    header.extend(deck_parameter_lines(&params, &lv));
    print_header(&header);
    let rows = deck::setups_3d(&params)?
        .into_iter()
        .map(|(t, d, setup)| (t.to_string(), d.to_string(), None, setup))
        .collect();
    let (rows, summaries) = run_rows::<3>(rows, &levels, quiet, monotone)?;
    Ok((
        StudyReport {
            scheme: params.scheme.to_string(),
            kernel: params.kernel.to_string(),
            kappa: params.kappa,
            h_definition: "smoothing length h = kappa * dx",
            parameters: serde_json::json!({
                "study": "deck", "dimension": 3, "exact": deck::EXACT_3D, "levels": levels,
                "tensor_D": deck::tensor_3d("D"), "tensor_N": deck::tensor_3d("N"),
                "weak_jitter": params.weak, "high_jitter": params.high, "seed": params.seed,
                "solver": params.solver.label(),
            }),
            rows,
        },
        header,
        summaries,
    ))
}

fn run_case(
    path: &std::path::Path,
    run: &RunArgs,
    quiet: bool,
    monotone: bool,
) -> Result<(StudyReport, Vec<String>, Summaries)> {
    let mut case = Case::from_path(path)?;
    if let Some(file) = &case.points {
        bail!(anisph::Error::parameter(
            "particles.file",
            format!("{} reads its particles from {}: a study refines generated clouds level by level, and a point file is one cloud; use `anisph solve {}`", case.source, file.display(), path.display()),
        ));
    }
    run.choices.apply(&mut case, run.solver)?;
    if let Some(l) = &run.levels {
        case.levels = l.clone();
    }
    if case.levels.is_empty() {
        bail!(anisph::Error::InvalidParameter {
            name: "levels".into(),
            message: format!("{} has no `levels`; give --levels", case.source)
        });
    }
    let lv: Vec<String> = case.levels.iter().map(|n| n.to_string()).collect();
    let mut header = Vec::new();
    header.push(format!("anisph study {}", case.source));
    header.push(format!(
        "  {}D, tensor {}, particles {}",
        case.dimension,
        case.tensor_label(),
        case.particles_label()
    ));
    header.push(format!(
        "  scheme {}, kernel {}, gradient {}, kappa {} (h = kappa*dx), solver {}, levels n = {}",
        case.scheme,
        case.kernel,
        case.gradient.name(),
        case.kappa,
        case.solver.label(),
        lv.join(",")
    ));
    header.push(format!("  boundary: {}", case.boundary_label()));
    header.push("  errors: relative discrete L2 over interior particles; fit e = C h^alpha by least squares in log-log".to_string());
    print_header(&header);
    let task = CaseRows {
        label: case.tensor_label(),
        distribution: case.distribution.to_string(),
        levels: &case.levels,
        quiet,
        monotone,
    };
    let (mut rows, summaries) = case.in_dimension(task)??;
    let row = rows.pop().expect("a case study has one row");
    Ok((case.study_report(row.levels), header, summaries))
}

fn print_header(header: &[String]) {
    for l in header {
        println!("{l}");
    }
    println!();
}

fn fmt(v: Option<f64>) -> String {
    v.map_or_else(|| "-".to_string(), |x| format!("{x:.3}"))
}

fn print_table(report: &StudyReport) {
    let has_deck = report.rows.iter().any(|r| r.deck.is_some());
    let w = report
        .rows
        .iter()
        .map(|r| r.tensor.len())
        .max()
        .unwrap_or(6)
        .max(6);
    let wd = report
        .rows
        .iter()
        .map(|r| r.distribution.len())
        .max()
        .unwrap_or(12)
        .max(12);
    print!(
        "{:<w$}  {:<wd$}  {:>7} {:>7} {:>7} {:>7}",
        "Tensor", "Distribution", "C_p", "alpha_p", "C_u", "alpha_u"
    );
    if has_deck {
        print!(
            "   | deck: {:>6} {:>7} {:>6} {:>7}",
            "C_p", "alpha_p", "C_u", "alpha_u"
        );
    }
    println!();
    for r in &report.rows {
        print!(
            "{:<w$}  {:<wd$}  {:>7} {:>7} {:>7} {:>7}",
            r.tensor,
            r.distribution,
            fmt(r.c_p),
            fmt(r.alpha_p),
            fmt(r.c_u),
            fmt(r.alpha_u)
        );
        if let Some(d) = &r.deck {
            print!(
                "   |       {:>6.3} {:>7.3} {:>6.3} {:>7.3}",
                d.c_p, d.alpha_p, d.c_u, d.alpha_u
            );
        }
        println!();
    }
    println!("\nErrors per level (e_p / e_u, relative discrete L2; time per level):");
    for r in &report.rows {
        let cells: Vec<String> = r
            .levels
            .iter()
            .map(|l| {
                format!(
                    "n={}: {:.2e} / {:.2e} ({:.1}s)",
                    l.n, l.err_p, l.err_u, l.seconds
                )
            })
            .collect();
        println!(
            "  {:<w$} {:<wd$}  {}",
            r.tensor,
            r.distribution,
            cells.join("  ")
        );
    }
}
