//! `anisph study layered`: the two-layer test (a tensor jump across x = a) for every scheme.

use anisph::analysis::distortion::{DistortionParams, Variant};
use anisph::analysis::layered::{self, TwoLayer};
use anisph::analysis::study::Discretising;
use anisph::cloud::Distribution;
use anisph::io::write_atomic;
use anyhow::{Context, Result};

/// Arguments of `anisph study layered`.
#[derive(clap::Args)]
pub struct LayeredArgs {
    #[command(flatten)]
    choices: super::Choices,
    #[arg(long, help = super::SOLVER_HELP)]
    solver: Option<anisph::linalg::SolverKind>,
    /// Levels n, comma separated (default 20,60,100).
    #[arg(long, value_delimiter = ',')]
    levels: Option<Vec<usize>>,
    /// Position x = a of the interface (default 0.525).
    #[arg(long)]
    interface: Option<f64>,
    /// M_yy/M_xx in both layers (default 0.25; 1 = isotropic layers).
    #[arg(long)]
    ratio: Option<f64>,
    /// Write the results as JSON to FILE.
    #[arg(long, value_name = "FILE")]
    json: Option<std::path::PathBuf>,
}

/// Runs the test and prints the table.
pub fn run(args: &LayeredArgs) -> Result<()> {
    let c = &args.choices;
    c.check()?;
    super::check_levels(&args.levels)?;
    if let Some(path) = &args.json {
        super::check_output_file(path)?;
    }
    let test = TwoLayer {
        ratio: args.ratio.unwrap_or(0.25),
        interface: args.interface.unwrap_or(TwoLayer::default().interface),
        ..TwoLayer::default()
    };
    let seed = c.seed.unwrap_or(7);
    let levels = args.levels.clone().unwrap_or_else(|| vec![20, 60, 100]);
    let variants = match c.scheme {
        Some(s) => vec![Variant {
            scheme: s,
            gradient: c.gradient.unwrap_or_default(),
        }],
        None => {
            let mut all = DistortionParams::with_seed(seed).variants;
            if let Some(g) = c.gradient {
                all.retain(|v| v.gradient == g);
            }
            all
        }
    };
    let defaults = Discretising::default();
    let choices = Discretising {
        kappa: c.kappa.unwrap_or(defaults.kappa),
        kernel: c.kernel.unwrap_or(defaults.kernel),
        solver: args.solver.unwrap_or(defaults.solver),
    };
    let distributions = [
        Distribution::Uniform,
        Distribution::Jitter {
            amplitude: 0.3,
            seed,
        },
    ];
    let lv: Vec<String> = levels.iter().map(|n| n.to_string()).collect();
    println!(
        "anisph study layered: two layers, M jumps by a factor {} across x = {}",
        test.contrast, test.interface
    );
    println!(
        "  M = diag(1, 1/4) for x < {a}, {c}*diag(1, 1/4) for x > {a}; Dirichlet on all faces",
        a = test.interface,
        c = test.contrast
    );
    println!("  p = {} (continuous p and normal flux)", test.exact());
    println!(
        "  levels n = {}, kappa {}, kernel {}, solver {}; interface error: max |p_h - p| within 2h of x = {}, relative to max |p| (finest level)",
        lv.join(","),
        choices.kappa,
        choices.kernel,
        choices.solver.label(),
        test.interface
    );
    println!();
    let rows = layered::run(&test, &variants, &distributions, &levels, &choices)?;
    let w = rows
        .iter()
        .map(|r| r.scheme.len())
        .max()
        .unwrap_or(8)
        .max(8);
    let wd = rows
        .iter()
        .map(|r| r.distribution.len())
        .max()
        .unwrap_or(12);
    println!(
        "  {:<w$}  {:<wd$}  {:>7} {:>7}  {:>10}  {:>10}  {:>10}",
        "scheme", "distribution", "alpha_p", "alpha_u", "e_p finest", "interface", "elsewhere"
    );
    let f = |v: Option<f64>| v.map_or_else(|| "-".into(), |x| format!("{x:.2}"));
    for r in &rows {
        if let Some(why) = &r.not_applicable {
            println!(
                "  {:<w$}  {:<wd$}  not applicable: {why}",
                r.scheme, r.distribution
            );
            continue;
        }
        println!(
            "  {:<w$}  {:<wd$}  {:>7} {:>7}  {:>10.2e}  {:>10.2e}  {:>10.2e}",
            r.scheme,
            r.distribution,
            f(r.alpha_p),
            f(r.alpha_u),
            r.err_p.last().copied().unwrap_or(f64::NAN),
            r.interface_error,
            r.elsewhere_error
        );
    }
    println!("\n  lv-spherical has no deviatoric part: it is inconsistent for anisotropic layers (a diagnostic scheme).");
    if let Some(path) = &args.json {
        let text = serde_json::to_string_pretty(&serde_json::json!({
            "study": "layered", "test": test, "exact": test.exact(), "levels": levels,
            "discretisation": choices.json(), "rows": rows,
        }))
        .context("serialising the study")?;
        write_atomic(path, text.as_bytes())?;
        println!("\nwrote {}", path.display());
    }
    Ok(())
}
