//! `anisph study deck|CASE.toml`: convergence studies with the deck's table beside ours.

use anisph::analysis::deck::{self, DeckParams};
use anisph::analysis::study::{run_levels, StudyReport, StudyRow};
use anisph::analysis::{LevelResult, Setup};
use anisph::io::{write_atomic, Case};
use anisph::kernel::KernelKind;
use anisph::scheme::SchemeKind;
use anyhow::{bail, Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;

/// Arguments of `anisph study`.
#[derive(clap::Args)]
pub struct StudyArgs {
    /// `deck` for the deck's table (SPEC §5.3 set-up; `--dim 3` for the cube), `distortion`
    /// for the irregularity sweep, `layered` for the two-layer jump test, `monotone` for the
    /// monotonicity studies, or a case file (TOML).
    target: String,
    /// Scheme (see `anisph schemes`); default lukyanov-vuik, or the case's.
    #[arg(long)]
    scheme: Option<SchemeKind>,
    /// Kernel: cubic-spline (default) or wendland-c2.
    #[arg(long)]
    kernel: Option<KernelKind>,
    /// Gradient of the velocity and the deviatoric part: corrected (default) or quadratic.
    #[arg(long)]
    gradient: Option<anisph::operators::GradientKind>,
    /// kappa = h/dx; default 1.3, or the case's.
    #[arg(long, allow_negative_numbers = true)]
    kappa: Option<f64>,
    /// Levels n (cells per side), comma separated; default 20,40,80,160 for deck.
    #[arg(long, value_delimiter = ',')]
    levels: Option<Vec<usize>>,
    /// monotone: cells per side of the sweep's monotonicity checks (default 16).
    #[arg(long, default_value_t = 16)]
    n_check: usize,
    /// monotone: cells per side of the rotated test (default 40).
    #[arg(long, default_value_t = 40)]
    n_rotated: usize,
    /// Linear solver: auto (default: LU for small systems, GMRES+AMG above), direct, gmres,
    /// bicgstab, cg, or METHOD+PRECONDITIONER (gmres+ilu0, bicgstab+jacobi, ...); with the
    /// `hypre` feature also hypre-gmres, hypre-bicgstab, hypre-amg and gmres+boomeramg.
    #[arg(long)]
    solver: Option<anisph::linalg::SolverKind>,
    /// deck: dimension 2 (the deck's table) or 3 (the unit cube, D = diag(1, 1/2, 1/4)).
    #[arg(long, default_value_t = 2)]
    dim: usize,
    /// layered: position x = a of the interface (default 0.53).
    #[arg(long)]
    interface: Option<f64>,
    /// layered: M_yy/M_xx in both layers (default 0.25; 1 = isotropic layers).
    #[arg(long)]
    ratio: Option<f64>,
    /// Seed of the jitter (deck study; default 7).
    #[arg(long)]
    seed: Option<u64>,
    /// distortion: several jitter seeds, comma separated (medians and spreads).
    #[arg(long, value_delimiter = ',', conflicts_with = "seed")]
    seeds: Option<Vec<u64>>,
    /// distortion: tensors, comma separated, among D, N, mI, mN (default all four).
    #[arg(long, value_delimiter = ',')]
    tensors: Option<Vec<String>>,
    /// Write the results as JSON to FILE.
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// Write an HTML report with convergence plots (PNG and SVG) to DIR.
    #[arg(long, value_name = "DIR")]
    report: Option<PathBuf>,
    /// No progress bar.
    #[arg(long, short)]
    quiet: bool,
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
    if let Some(k) = args.kappa {
        if !(k.is_finite() && k > 0.0) {
            bail!(anisph::Error::InvalidParameter {
                name: "kappa".into(),
                message: format!("must be positive, got {k}")
            });
        }
    }
    if let Some(l) = &args.levels {
        if l.is_empty() || l.iter().any(|&n| n < 2) {
            bail!(anisph::Error::InvalidParameter {
                name: "levels".into(),
                message: "need at least one level, each n >= 2".into()
            });
        }
    }
    // before hours of solves: the outputs must be writable
    if let Some(path) = &args.json {
        super::check_output_file(path)?;
    }
    if let Some(dir) = &args.report {
        super::check_output_dir(dir)?;
    }
    if args.target != "distortion" && (args.seeds.is_some() || args.tensors.is_some()) {
        bail!(anisph::Error::InvalidParameter {
            name: "seeds/tensors".into(),
            message: "--seeds and --tensors belong to `study distortion`".into()
        });
    }
    if args.target == "distortion" {
        return crate::commands::distortion::run(&crate::commands::distortion::Options {
            levels: args.levels.clone(),
            kappa: args.kappa,
            scheme: args.scheme,
            gradient: args.gradient,
            seed: args.seed.unwrap_or(7),
            seeds: args.seeds.clone(),
            tensors: args.tensors.clone(),
            json: args.json.clone(),
            plot: args.report.clone(),
            quiet: args.quiet,
        });
    }
    if args.target == "layered" {
        return crate::commands::layered::run(
            args.interface,
            args.ratio,
            args.levels.clone(),
            args.scheme,
            args.gradient,
            args.seed.unwrap_or(7),
            args.json.as_deref(),
        );
    }
    if args.target == "monotone" {
        return crate::commands::monotone::study(&crate::commands::monotone::StudyOptions {
            levels: args.levels.clone().unwrap_or_else(|| vec![20, 40, 80]),
            n_check: args.n_check,
            n_rotated: args.n_rotated,
            schemes: args
                .scheme
                .map_or_else(|| SchemeKind::ALL.to_vec(), |s| vec![s]),
            json: args.json.clone(),
            quiet: args.quiet,
        });
    }
    let (report, header, monotone) = if args.target == "deck" {
        run_deck(args)?
    } else {
        run_case(args)?
    };
    print_table(&report);
    if let Some(dir) = &args.report {
        crate::report::write(dir, &report, &header, &monotone)?;
        println!("\nwrote the report {}", dir.join("index.html").display());
    }
    if let Some(path) = &args.json {
        let text = serde_json::to_string_pretty(&report).context("serialising the report")?;
        write_atomic(path, text.as_bytes())?;
        println!("\nwrote {}", path.display());
    }
    Ok(())
}

type Summaries = Vec<(String, String)>;

fn run_rows<const D: usize>(
    rows: Vec<(String, String, Option<deck::DeckRow>, Setup<D>)>,
    levels: &[usize],
    quiet: bool,
    monotone: bool,
) -> Result<(Vec<StudyRow>, Summaries)> {
    let mut summaries = Vec::new();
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
        if monotone && setup.problem.boundary.is_pure_neumann() {
            summaries.push((
                format!("{tensor} {distribution}"),
                "monotonicity: not analysed (pure Neumann)".to_string(),
            ));
        } else if monotone {
            pb.set_message(format!(
                "{tensor} {distribution}: monotonicity at n={}",
                levels[0]
            ));
            let params = anisph::analysis::monotone::MonotoneParams::default();
            let m = anisph::analysis::with_discretisation(&setup, levels[0], |d| {
                anisph::analysis::monotone::analyse(d, &params)
            })?;
            summaries.push((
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

fn run_deck(args: &StudyArgs) -> Result<(StudyReport, Vec<String>, Summaries)> {
    let defaults = DeckParams::default();
    let params = DeckParams {
        kappa: args.kappa.unwrap_or(defaults.kappa),
        seed: args.seed.unwrap_or(defaults.seed),
        scheme: args.scheme.unwrap_or(defaults.scheme),
        kernel: args.kernel.unwrap_or(defaults.kernel),
        gradient: args.gradient.unwrap_or(defaults.gradient),
        solver: args.solver.unwrap_or(defaults.solver),
        ..defaults
    };
    if args.dim == 3 {
        return run_deck_3d(args, params);
    }
    if args.dim != 2 {
        bail!(anisph::Error::InvalidParameter {
            name: "dim".into(),
            message: format!("the deck study runs in 2 or 3 dimensions, got {}", args.dim)
        });
    }
    let levels = args.levels.clone().unwrap_or_else(|| vec![20, 40, 80, 160]);
    let lv: Vec<String> = levels.iter().map(|n| n.to_string()).collect();
    let mut header = Vec::new();
    header.push("anisph study deck: the Lukyanov-Vuik table on SPEC 5.3's set-up".to_string());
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
    let (rows, summaries) = run_rows::<2>(rows, &levels, args.quiet, args.report.is_some())?;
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
    args: &StudyArgs,
    params: DeckParams,
) -> Result<(StudyReport, Vec<String>, Summaries)> {
    let levels = args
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
    let (rows, summaries) = run_rows::<3>(rows, &levels, args.quiet, args.report.is_some())?;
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

fn run_case(args: &StudyArgs) -> Result<(StudyReport, Vec<String>, Summaries)> {
    let mut case = Case::from_path(&PathBuf::from(&args.target))?;
    if let Some(s) = args.scheme {
        case.scheme = s;
    }
    if let Some(k) = args.kernel {
        case.kernel = k;
    }
    if let Some(g) = args.gradient {
        case.gradient = g;
    }
    if let Some(k) = args.kappa {
        case.kappa = k;
    }
    if let Some(s) = args.solver {
        case.solver = s;
    }
    if let Some(l) = &args.levels {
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
        case.distribution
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
    let label = (case.tensor_label(), case.distribution.to_string());
    let mono = args.report.is_some();
    let (rows, summaries) = match case.dimension {
        1 => run_rows::<1>(
            vec![(label.0, label.1, None, case.setup::<1>()?)],
            &case.levels,
            args.quiet,
            mono,
        )?,
        2 => run_rows::<2>(
            vec![(label.0, label.1, None, case.setup::<2>()?)],
            &case.levels,
            args.quiet,
            mono,
        )?,
        _ => run_rows::<3>(
            vec![(label.0, label.1, None, case.setup::<3>()?)],
            &case.levels,
            args.quiet,
            mono,
        )?,
    };
    let report = StudyReport {
        scheme: case.scheme.to_string(),
        kernel: case.kernel.to_string(),
        kappa: case.kappa,
        h_definition: "smoothing length h = kappa * dx",
        parameters: serde_json::json!({ "case": case.source, "levels": case.levels, "solver": case.solver.label(), "boundary": case.boundary_label() }),
        rows,
    };
    Ok((report, header, summaries))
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
