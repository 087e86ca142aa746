//! The HTML report of a study (`anisph study ... --report DIR`): parameters, the table (with
//! the deck's values where the rows are the deck's), errors per level, convergence plots (PNG
//! and SVG), the particles of the first row at its coarsest level, and the monotonicity summary
//! of each row there.

use crate::plot::{convergence, Quantity};
use anisph::analysis::study::StudyReport;
use anisph::io::write_atomic;
use anyhow::Result;
use std::fmt::Write as _;
use std::path::Path;

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

fn f3(v: Option<f64>) -> String {
    v.map_or_else(|| "–".into(), |x| format!("{x:.3}"))
}

/// Draws the plots to temporary names, then renames them, so no half-written image is left.
fn plots(dir: &Path, report: &StudyReport) -> Result<()> {
    for (stem, q, title) in [
        (
            "convergence_p",
            Quantity::Pressure,
            "pressure: relative L2 error against h",
        ),
        (
            "convergence_u",
            Quantity::Velocity,
            "velocity: relative L2 error against h",
        ),
    ] {
        // each file drawn beside its name and renamed (plot::convergence)
        convergence(dir, stem, &report.rows, q, title)?;
    }
    Ok(())
}

/// What a report shows beside the table.
#[derive(Debug, Default)]
pub struct Extras {
    /// Per row: its label and the monotonicity summary at its coarsest level.
    pub monotone: Vec<(String, String)>,
    /// The particles of the first row at its coarsest level.
    pub cloud: Option<CloudPicture>,
}

/// A cloud drawn by kind (seen along z in 3D).
#[derive(Debug)]
pub struct CloudPicture {
    points: Vec<(f64, f64)>,
    kinds: Vec<f64>,
    title: String,
}

impl CloudPicture {
    /// The picture of `cloud`: its x and y, coloured 0 interior, 1 Dirichlet, 2 flux.
    pub fn new<const D: usize>(cloud: &anisph::cloud::ParticleCloud<D>, label: String) -> Self {
        use anisph::cloud::ParticleKind;
        let y = |p: &[f64; D]| if D > 1 { p[1] } else { 0.0 };
        let mut order: Vec<usize> = (0..cloud.len()).collect();
        // boundary particles drawn last, over the interior ones seen through them in 3D
        order.sort_by_key(|&i| cloud.kinds[i] != ParticleKind::Interior);
        let kind = |k: ParticleKind| match k {
            ParticleKind::Interior => 0.0,
            ParticleKind::Dirichlet => 1.0,
            ParticleKind::Flux => 2.0,
        };
        let along_z = if D == 3 { ", seen along z" } else { "" };
        Self {
            points: order
                .iter()
                .map(|&i| (cloud.positions[i][0], y(&cloud.positions[i])))
                .collect(),
            kinds: order.iter().map(|&i| kind(cloud.kinds[i])).collect(),
            title: format!(
                "{label}, {} particles{along_z}: 0 interior, 1 Dirichlet, 2 flux",
                cloud.len()
            ),
        }
    }
}

/// Writes `index.html`, the plots and `study.json` into `dir`.
///
/// # Errors
/// If the folder cannot be created or a file cannot be written.
pub fn write(dir: &Path, report: &StudyReport, header: &[String], extras: &Extras) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|cause| anisph::Error::io(dir, cause))?;
    plots(dir, report)?;
    if let Some(c) = &extras.cloud {
        // kinds 0, 1, 2 in blue, green, red whichever occur
        let range = Some((0.0, 2.0));
        crate::plot::field(&dir.join("cloud.png"), &c.points, &c.kinds, &c.title, range)?;
    }
    let monotone = &extras.monotone;
    write_atomic(
        &dir.join("study.json"),
        serde_json::to_string_pretty(report)?.as_bytes(),
    )?;
    let mut h = String::new();
    h.push_str("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>anisph study</title>\n<style>body{font-family:sans-serif;margin:2em;max-width:1100px}table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #bbb;padding:4px 8px;text-align:right}th{background:#eee}td.l{text-align:left}img{max-width:100%;border:1px solid #ddd}pre{background:#f6f6f6;padding:1em}</style></head>\n<body>\n<h1>anisph convergence study</h1>\n");
    let _ = writeln!(
        h,
        "<p>scheme <b>{}</b>, kernel {}, &kappa; = {}, {}</p>",
        esc(&report.scheme),
        esc(&report.kernel),
        report.kappa,
        esc(report.h_definition)
    );
    h.push_str("<h2>Parameters</h2>\n<pre>");
    for l in header {
        h.push_str(&esc(l));
        h.push('\n');
    }
    h.push_str("</pre>\n<h2>Fitted orders: e &asymp; C h<sup>&alpha;</sup></h2>\n<table id=\"rates\"><tr><th>Tensor</th><th>Distribution</th><th>C<sub>p</sub></th><th>&alpha;<sub>p</sub></th><th>C<sub>u</sub></th><th>&alpha;<sub>u</sub></th>");
    let has_deck = report.rows.iter().any(|r| r.deck.is_some());
    if has_deck {
        h.push_str("<th>deck C<sub>p</sub></th><th>deck &alpha;<sub>p</sub></th><th>deck C<sub>u</sub></th><th>deck &alpha;<sub>u</sub></th>");
    }
    h.push_str("</tr>\n");
    for r in &report.rows {
        let _ = write!(h, "<tr><td class=\"l\">{}</td><td class=\"l\">{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td>", esc(&r.tensor), esc(&r.distribution), f3(r.c_p), f3(r.alpha_p), f3(r.c_u), f3(r.alpha_u));
        if let Some(d) = &r.deck {
            let _ = write!(
                h,
                "<td>{:.3}</td><td>{:.3}</td><td>{:.3}</td><td>{:.3}</td>",
                d.c_p, d.alpha_p, d.c_u, d.alpha_u
            );
        }
        h.push_str("</tr>\n");
    }
    h.push_str("</table>\n<h2>Errors per level</h2>\n<table><tr><th>Tensor</th><th>Distribution</th><th>n</th><th>particles</th><th>h</th><th>e<sub>p</sub></th><th>e<sub>u</sub></th><th>max e<sub>p</sub></th><th>max e<sub>u</sub></th><th>seconds</th></tr>\n");
    for r in &report.rows {
        for l in &r.levels {
            let _ = writeln!(
                h,
                "<tr><td class=\"l\">{}</td><td class=\"l\">{}</td><td>{}</td><td>{}</td><td>{:.4}</td><td>{:.3e}</td><td>{:.3e}</td><td>{:.3e}</td><td>{:.3e}</td><td>{:.2}</td></tr>",
                esc(&r.tensor), esc(&r.distribution), l.n, l.particles, l.h, l.err_p, l.err_u, l.err_p_max, l.err_u_max, l.seconds
            );
        }
    }
    h.push_str("</table>\n");
    if extras.cloud.is_some() {
        h.push_str("<h2>Particles (coarsest level)</h2>\n<p><img src=\"cloud.png\" alt=\"the particles by kind\"></p>\n");
    }
    h.push_str("<h2>Convergence plots</h2>\n<p><img src=\"convergence_p.png\" alt=\"pressure convergence\"> <a href=\"convergence_p.svg\">SVG</a></p>\n<p><img src=\"convergence_u.png\" alt=\"velocity convergence\"> <a href=\"convergence_u.svg\">SVG</a></p>\n");
    if !monotone.is_empty() {
        h.push_str("<h2>Monotonicity (coarsest level of each row)</h2>\n<table>");
        for (label, line) in monotone {
            let _ = writeln!(
                h,
                "<tr><td class=\"l\">{}</td><td class=\"l\">{}</td></tr>",
                esc(label),
                esc(line)
            );
        }
        h.push_str("</table>\n");
    }
    h.push_str("<p>Data: <a href=\"study.json\">study.json</a>. Written by anisph.</p>\n<script>window.addEventListener('load',function(){var n=0;document.querySelectorAll('img').forEach(function(i){if(i.complete&&i.naturalWidth>0)n++;});document.body.setAttribute('data-images-loaded',String(n));});</script>\n</body></html>\n");
    write_atomic(&dir.join("index.html"), h.as_bytes())?;
    Ok(())
}
