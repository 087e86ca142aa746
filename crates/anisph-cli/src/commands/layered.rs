//! `anisph study layered`: the two-layer test (a tensor jump across x = a) for every scheme.

use anisph::analysis::distortion::{DistortionParams, Variant};
use anisph::analysis::layered::{self, TwoLayer};
use anisph::cloud::Distribution;
use anisph::io::write_atomic;
use anyhow::{Context, Result};

/// Runs the test and prints the table.
pub fn run(
    interface: Option<f64>,
    ratio: Option<f64>,
    levels: Option<Vec<usize>>,
    scheme: Option<anisph::scheme::SchemeKind>,
    gradient: Option<anisph::operators::GradientKind>,
    seed: u64,
    json: Option<&std::path::Path>,
) -> Result<()> {
    let test = TwoLayer {
        ratio: ratio.unwrap_or(0.25),
        interface: interface.unwrap_or(TwoLayer::default().interface),
        ..TwoLayer::default()
    };
    let levels = levels.unwrap_or_else(|| vec![20, 60, 100]);
    let variants = match scheme {
        Some(s) => vec![Variant {
            scheme: s,
            gradient: gradient.unwrap_or_default(),
        }],
        None => DistortionParams::with_seed(seed).variants,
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
    println!("  levels n = {}, kappa 1.3; interface error: max |p_h - p| within 2h of x = {}, relative to max |p| (finest level)", lv.join(","), test.interface);
    println!();
    let rows = layered::run(&test, &variants, &distributions, &levels)?;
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
    if let Some(path) = json {
        let text = serde_json::to_string_pretty(&serde_json::json!({
            "study": "layered", "test": test, "exact": test.exact(), "levels": levels, "rows": rows,
        }))
        .context("serialising the study")?;
        write_atomic(path, text.as_bytes())?;
        println!("\nwrote {}", path.display());
    }
    Ok(())
}
