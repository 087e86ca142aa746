//! `anisph plot RESULT.csv --field NAME`: a quick look at a field without ParaView.

use anyhow::{anyhow, Result};
use std::path::PathBuf;

/// Arguments of `anisph plot`.
#[derive(clap::Args)]
pub struct PlotArgs {
    /// A CSV written by `anisph solve` (columns x, y[, z] and the fields).
    result: PathBuf,
    /// The column to colour by (e.g. p, p_error, u_x, volume, flag_dmp_violation); `u` colours
    /// by log10 |u| and draws the direction of u as arrows.
    #[arg(long, default_value = "p")]
    field: String,
    /// The image to write, PNG or SVG by its extension (default: RESULT with `_<field>.png`).
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
}

/// Draws the field.
pub fn run(args: &PlotArgs) -> Result<()> {
    let mut rdr = csv::ReaderBuilder::new()
        .from_path(&args.result)
        .map_err(|e| anisph::Error::Config {
            location: args.result.display().to_string(),
            message: e.to_string(),
        })?;
    let headers = rdr
        .headers()
        .map_err(|e| anisph::Error::Config {
            location: args.result.display().to_string(),
            message: format!(
                "reading the header: {e} (a result CSV of `anisph solve` is expected)"
            ),
        })?
        .clone();
    let col = |c: &str| headers.iter().position(|h| h == c);
    let bad = |m: String| anisph::Error::Config {
        location: args.result.display().to_string(),
        message: m,
    };
    let (cx, cy) = (
        col("x").ok_or_else(|| bad("no column `x`".into()))?,
        col("y")
            .ok_or_else(|| bad("no column `y` (1D results cannot be drawn as a cloud)".into()))?,
    );
    let missing = |c: &str| {
        bad(format!(
            "no column `{c}` (columns: {})",
            headers.iter().collect::<Vec<_>>().join(", ")
        ))
    };
    // `u` (when no column is called so): log10 |u| and arrows from u_x, u_y
    let velocity = args.field == "u" && col("u").is_none();
    let fields: Vec<usize> = match velocity {
        true => ["u_x", "u_y"]
            .iter()
            .map(|c| col(c).ok_or_else(|| missing(c)))
            .collect::<Result<_, _>>()?,
        false => vec![col(&args.field).ok_or_else(|| missing(&args.field))?],
    };
    let (mut pts, mut vals, mut arrows) = (Vec::new(), Vec::new(), Vec::new());
    for (k, rec) in rdr.records().enumerate() {
        let rec = rec.map_err(|e| bad(format!("line {}: {e}", k + 2)))?;
        let num = |c: usize| -> Result<f64> {
            rec.get(c).unwrap_or("").parse::<f64>().map_err(|_| {
                anyhow!(bad(format!(
                    "line {}: `{}` is not a number",
                    k + 2,
                    rec.get(c).unwrap_or("")
                )))
            })
        };
        pts.push((num(cx)?, num(cy)?));
        match velocity {
            true => {
                let u = (num(fields[0])?, num(fields[1])?);
                vals.push(u.0.hypot(u.1).max(f64::MIN_POSITIVE).log10());
                arrows.push(u);
            }
            false => vals.push(num(fields[0])?),
        }
    }
    if pts.is_empty() {
        return Err(bad("no particles".into()).into());
    }
    let out = args.out.clone().unwrap_or_else(|| {
        let stem = args
            .result
            .file_stem()
            .map_or_else(|| "result".into(), |s| s.to_string_lossy().into_owned());
        args.result
            .with_file_name(format!("{stem}_{}.png", args.field))
    });
    let title = match velocity {
        true => format!(
            "log10 |u| and the direction of u, {}",
            args.result.display()
        ),
        false => format!("{} of {}", args.field, args.result.display()),
    };
    let arrows = velocity.then_some(arrows.as_slice());
    crate::plot::field_with_arrows(&out, &pts, &vals, arrows, &title, None)?;
    println!("wrote {}", out.display());
    Ok(())
}
