//! Plots (plotters): log-log convergence plots of studies, and particles coloured by a field.

use anisph::analysis::study::StudyRow;
use anyhow::{anyhow, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// Which error a convergence plot shows.
#[derive(Clone, Copy)]
pub enum Quantity {
    /// $e_p$.
    Pressure,
    /// $e_u$.
    Velocity,
}

fn err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow!("plotting failed: {e:?}")
}

fn draw_convergence<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    rows: &[StudyRow],
    q: Quantity,
    title: &str,
) -> Result<()> {
    root.fill(&WHITE).map_err(err)?;
    let series: Vec<(String, Vec<(f64, f64)>)> = rows
        .iter()
        .map(|r| {
            let pts: Vec<(f64, f64)> = r
                .levels
                .iter()
                .map(|l| {
                    (
                        l.h,
                        match q {
                            Quantity::Pressure => l.err_p,
                            Quantity::Velocity => l.err_u,
                        },
                    )
                })
                .filter(|(h, e)| *h > 0.0 && *e > 0.0 && e.is_finite())
                .collect();
            let (c, a) = match q {
                Quantity::Pressure => (r.c_p, r.alpha_p),
                Quantity::Velocity => (r.c_u, r.alpha_u),
            };
            let fit = match (c, a) {
                (Some(c), Some(a)) => format!(" (C = {c:.3}, alpha = {a:.2})"),
                _ => String::new(),
            };
            (format!("{} {}{fit}", r.tensor, r.distribution), pts)
        })
        .collect();
    let all: Vec<(f64, f64)> = series.iter().flat_map(|s| s.1.iter().copied()).collect();
    if all.is_empty() {
        return Err(anyhow!("nothing to plot: no finite errors"));
    }
    let (mut x0, mut x1) = (f64::INFINITY, 0.0_f64);
    let (mut y0, mut y1) = (f64::INFINITY, 0.0_f64);
    for (x, y) in &all {
        x0 = x0.min(*x);
        x1 = x1.max(*x);
        y0 = y0.min(*y);
        y1 = y1.max(*y);
    }
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(
            (x0 / 1.3..x1 * 1.3).log_scale(),
            (y0 / 2.0..y1 * 2.0).log_scale(),
        )
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("h (smoothing length)")
        .y_desc(match q {
            Quantity::Pressure => "relative L2 error of p",
            Quantity::Velocity => "relative L2 error of u",
        })
        .x_label_formatter(&|v| format!("{v:.1e}"))
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .draw()
        .map_err(err)?;
    for (i, (label, pts)) in series.iter().enumerate() {
        let color = Palette99::pick(i).to_rgba();
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), color.stroke_width(2)))
            .map_err(err)?
            .label(label.as_str())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
        chart
            .draw_series(pts.iter().map(|p| Circle::new(*p, 4, color.filled())))
            .map_err(err)?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()
        .map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
}

/// A linear-axes line plot of named series, written as PNG or SVG by the extension of `path`
/// (atomically, as [`field`]).
///
/// # Errors
/// If there is nothing finite to plot, or drawing or writing fails.
pub fn lines(
    path: &Path,
    series: &[(String, Vec<(f64, f64)>)],
    x_desc: &str,
    y_desc: &str,
    title: &str,
) -> Result<()> {
    write_image(
        path,
        (1000, 700),
        |root| draw_lines(root, series, x_desc, y_desc, title),
        |root| draw_lines(root, series, x_desc, y_desc, title),
    )
}

fn draw_lines<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    series: &[(String, Vec<(f64, f64)>)],
    x_desc: &str,
    y_desc: &str,
    title: &str,
) -> Result<()> {
    root.fill(&WHITE).map_err(err)?;
    let all: Vec<(f64, f64)> = series
        .iter()
        .flat_map(|s| s.1.iter().copied())
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .collect();
    if all.is_empty() {
        return Err(anyhow!("nothing to plot: no finite values"));
    }
    let (x0, x1) = all
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
            (a.min(p.0), b.max(p.0))
        });
    let (y0, y1) = all
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
            (a.min(p.1), b.max(p.1))
        });
    let (px, py) = (0.05 * (x1 - x0).max(1e-9), 0.08 * (y1 - y0).max(0.1));
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(x0 - px..x1 + px, (y0 - py).min(0.0)..y1 + py)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .draw()
        .map_err(err)?;
    for (i, (label, pts)) in series.iter().enumerate() {
        let color = Palette99::pick(i).to_rgba();
        let pts: Vec<(f64, f64)> = pts
            .iter()
            .copied()
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .collect();
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), color.stroke_width(2)))
            .map_err(err)?
            .label(label.as_str())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
        chart
            .draw_series(pts.iter().map(|p| Circle::new(*p, 4, color.filled())))
            .map_err(err)?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()
        .map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
}

/// Writes `stem.png` and `stem.svg` with the errors of every row against h (each atomically,
/// as [`field`]).
///
/// # Errors
/// If drawing or writing fails.
pub fn convergence(
    dir: &Path,
    stem: &str,
    rows: &[StudyRow],
    q: Quantity,
    title: &str,
) -> Result<()> {
    for ext in ["png", "svg"] {
        write_image(
            &dir.join(format!("{stem}.{ext}")),
            (1000, 700),
            |root| draw_convergence(root, rows, q, title),
            |root| draw_convergence(root, rows, q, title),
        )?;
    }
    Ok(())
}

/// Particles of a 2D (or the x–y projection of a 3D) result coloured by `values` (blue = low,
/// red = high; over `range`, else over the values' own), written as PNG or SVG by the
/// extension of `path`. Written atomically: drawn to
/// a temporary file beside `path` and renamed, so a failure leaves no partial file.
///
/// # Errors
/// An input error for another extension; [`anisph::Error::Io`] naming `path` if it cannot be
/// written; a drawing failure.
pub fn field(
    path: &Path,
    points: &[(f64, f64)],
    values: &[f64],
    title: &str,
    range: Option<(f64, f64)>,
) -> Result<()> {
    field_with_arrows(path, points, values, None, title, range)
}

/// As [`field`], with the direction of `arrows` (one vector per point) drawn as arrows of one
/// length on a regular grid of about [`ARROWS_PER_SIDE`]² of the particles.
///
/// # Errors
/// As [`field`].
pub fn field_with_arrows(
    path: &Path,
    points: &[(f64, f64)],
    values: &[f64],
    arrows: Option<&[(f64, f64)]>,
    title: &str,
    range: Option<(f64, f64)>,
) -> Result<()> {
    let glyphs = arrows.map_or_else(Vec::new, |v| arrow_glyphs(points, v));
    write_image(
        path,
        (900, 800),
        |root: DrawingArea<BitMapBackend<'_>, Shift>| {
            draw_field(root, points, values, title, range, &glyphs)
        },
        |root: DrawingArea<SVGBackend<'_>, Shift>| {
            draw_field(root, points, values, title, range, &glyphs)
        },
    )
}

/// Arrows per side of the plot's bounding box in [`field_with_arrows`].
pub const ARROWS_PER_SIDE: usize = 24;

/// One arrow: a shaft from tail to tip and the two strokes of its head.
type Glyph = [[(f64, f64); 2]; 3];

/// The arrows of [`field_with_arrows`]: in each cell of an [`ARROWS_PER_SIDE`]-wide grid over
/// the points, at the point nearest the cell's centre, the unit direction of its vector scaled
/// to 0.8 cells (points with a zero or non-finite vector get none).
fn arrow_glyphs(points: &[(f64, f64)], vectors: &[(f64, f64)]) -> Vec<Glyph> {
    let (lo, hi) = extent(points);
    let cell = (hi.0 - lo.0).max(hi.1 - lo.1).max(1e-300) / ARROWS_PER_SIDE as f64;
    let cells = |a: f64, b: f64| ((b - a) / cell).floor() as usize + 1;
    let (nx, ny) = (cells(lo.0, hi.0), cells(lo.1, hi.1));
    let mut nearest: Vec<Option<(f64, usize)>> = vec![None; nx * ny];
    for (k, &(x, y)) in points.iter().enumerate() {
        let (i, j) = (
            (((x - lo.0) / cell) as usize).min(nx - 1),
            (((y - lo.1) / cell) as usize).min(ny - 1),
        );
        let centre = (
            lo.0 + (i as f64 + 0.5) * cell,
            lo.1 + (j as f64 + 0.5) * cell,
        );
        let d = (x - centre.0).hypot(y - centre.1);
        let slot = &mut nearest[j * nx + i];
        if slot.is_none_or(|(best, _)| d < best) {
            *slot = Some((d, k));
        }
    }
    nearest
        .into_iter()
        .flatten()
        .filter_map(|(_, k)| {
            let (u, v) = vectors[k];
            let len = u.hypot(v);
            (len > 0.0 && len.is_finite()).then(|| {
                let (dx, dy) = (0.8 * cell * u / len, 0.8 * cell * v / len);
                let tail = (points[k].0 - 0.5 * dx, points[k].1 - 0.5 * dy);
                let tip = (tail.0 + dx, tail.1 + dy);
                let head = |turn: f64| {
                    let (c, s) = (turn.cos(), turn.sin());
                    (
                        tip.0 - 0.3 * (c * dx - s * dy),
                        tip.1 - 0.3 * (s * dx + c * dy),
                    )
                };
                [[tail, tip], [tip, head(0.45)], [tip, head(-0.45)]]
            })
        })
        .collect()
}

/// The smallest and largest coordinates of `points`.
fn extent(points: &[(f64, f64)]) -> ((f64, f64), (f64, f64)) {
    points.iter().fold(
        (
            (f64::INFINITY, f64::INFINITY),
            (f64::NEG_INFINITY, f64::NEG_INFINITY),
        ),
        |(lo, hi), &(x, y)| ((lo.0.min(x), lo.1.min(y)), (hi.0.max(x), hi.1.max(y))),
    )
}

/// Draws an image of `size` pixels to `path`, with `png` or `svg` by the extension `.png` or
/// `.svg`. Atomically: drawn to a temporary file beside `path` (the image encoder picks the
/// format by the extension, so the temporary name keeps it) and renamed, so a failure leaves no
/// partial file.
///
/// # Errors
/// An input error for another extension; [`anisph::Error::Io`] naming `path` if it cannot be
/// written; a drawing failure.
fn write_image(
    path: &Path,
    size: (u32, u32),
    png: impl FnOnce(DrawingArea<BitMapBackend<'_>, Shift>) -> Result<()>,
    svg: impl FnOnce(DrawingArea<SVGBackend<'_>, Shift>) -> Result<()>,
) -> Result<()> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let is_svg = match ext.as_deref() {
        Some("png") => false,
        Some("svg") => true,
        _ => {
            return Err(anisph::Error::InvalidParameter {
                name: "out".into(),
                message: format!(
                    "{}: a plot is written as PNG or SVG, chosen by the extension .png or .svg",
                    path.display()
                ),
            }
            .into())
        }
    };
    if is_svg {
        let mut text = String::new();
        svg(SVGBackend::with_string(&mut text, size).into_drawing_area())?;
        return Ok(anisph::io::write_atomic(path, text.as_bytes())?);
    }
    let io_err = |cause| anisph::Error::io(path, cause);
    let stem = path
        .file_stem()
        .map_or_else(|| "plot".into(), |s| s.to_string_lossy().into_owned());
    let tmp = path.with_file_name(format!(".{stem}.tmp-{}.png", std::process::id()));
    std::fs::File::create(&tmp).map_err(io_err)?;
    let result = png(BitMapBackend::new(&tmp, size).into_drawing_area())
        .and_then(|()| std::fs::rename(&tmp, path).map_err(|e| io_err(e).into()));
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// The coloured particles, then `glyphs` over them in black.
fn draw_field<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    points: &[(f64, f64)],
    values: &[f64],
    title: &str,
    range: Option<(f64, f64)>,
    glyphs: &[Glyph],
) -> Result<()> {
    root.fill(&WHITE).map_err(err)?;
    let ((x0, y0), (x1, y1)) = extent(points);
    let (v0, v1) = range.unwrap_or_else(|| {
        values
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
                (a.min(v), b.max(v))
            })
    });
    let caption = match range {
        Some(_) => title.to_string(),
        None => format!("{title}   [min {v0:.3e}, max {v1:.3e}]"),
    };
    let pad = 0.03 * (x1 - x0).max(y1 - y0).max(1e-300);
    let mut chart = ChartBuilder::on(&root)
        .caption(caption, ("sans-serif", 20))
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(x0 - pad..x1 + pad, y0 - pad..y1 + pad)
        .map_err(err)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("x")
        .y_desc("y")
        .draw()
        .map_err(err)?;
    let span = (v1 - v0).max(1e-300);
    let size = ((600.0 / (points.len() as f64).sqrt()) * 0.35).clamp(1.0, 8.0) as i32;
    chart
        .draw_series(points.iter().zip(values).map(|(p, v)| {
            let t = ((v - v0) / span).clamp(0.0, 1.0);
            Circle::new(*p, size, HSLColor(0.66 * (1.0 - t), 0.85, 0.5).filled())
        }))
        .map_err(err)?;
    chart
        .draw_series(
            (glyphs.iter().flatten()).map(|s| PathElement::new(s.to_vec(), BLACK.stroke_width(2))),
        )
        .map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
}
