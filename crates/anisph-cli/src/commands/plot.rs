//! `anisph plot RESULT.csv --field NAME`: a quick look at a field without ParaView.

use anyhow::{anyhow, Result};
use std::path::PathBuf;

/// Arguments of `anisph plot`.
#[derive(clap::Args)]
pub struct PlotArgs {
    /// A CSV written by `anisph solve` (columns x, y[, z] and the fields).
    result: PathBuf,
    /// The column to colour by (e.g. p, p_error, u_x, volume, flag_dmp_violation).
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
    let cf = col(&args.field).ok_or_else(|| {
        bad(format!(
            "no column `{}` (columns: {})",
            args.field,
            headers.iter().collect::<Vec<_>>().join(", ")
        ))
    })?;
    let (mut pts, mut vals) = (Vec::new(), Vec::new());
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
        vals.push(num(cf)?);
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
    crate::plot::field(
        &out,
        &pts,
        &vals,
        &format!("{} of {}", args.field, args.result.display()),
        None,
    )?;
    println!("wrote {}", out.display());
    Ok(())
}
