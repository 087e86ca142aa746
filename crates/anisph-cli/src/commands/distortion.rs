//! `anisph study distortion`: the irregularity sweep (jitter and smooth-map amplitudes, every
//! scheme, both deck tensors, two kappas), as tables, JSON and plots.

use anisph::analysis::distortion::{self, DistortionParams, DistortionRow, Variant};
use anisph::io::write_atomic;
use anisph::operators::GradientKind;
use anisph::scheme::SchemeKind;
use anyhow::{Context, Result};
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Arguments of `anisph study distortion`.
#[derive(clap::Args)]
pub struct DistortionArgs {
    /// One scheme (with `--gradient`) instead of all of them (each with the corrected gradient,
    /// and `lv-tensor` with the quadratic one too).
    #[arg(long)]
    scheme: Option<SchemeKind>,
    /// The gradient: of the one scheme, or keeps the schemes with this gradient.
    #[arg(long)]
    gradient: Option<GradientKind>,
    /// One kappa instead of 1.3 and 1.6.
    #[arg(long, allow_negative_numbers = true)]
    kappa: Option<f64>,
    /// Kernel: cubic-spline (default) or wendland-c2.
    #[arg(long)]
    kernel: Option<anisph::kernel::KernelKind>,
    #[arg(long, help = super::SOLVER_HELP)]
    solver: Option<anisph::linalg::SolverKind>,
    /// Levels n, comma separated (default 20,40,80).
    #[arg(long, value_delimiter = ',')]
    levels: Option<Vec<usize>>,
    /// Seed of the jitter (default 7).
    #[arg(long)]
    seed: Option<u64>,
    /// Several jitter seeds, comma separated: medians and spreads.
    #[arg(long, value_delimiter = ',', conflicts_with = "seed")]
    seeds: Option<Vec<u64>>,
    /// Tensors, comma separated, among D, N, mI, mN (default all four).
    #[arg(long, value_delimiter = ',')]
    tensors: Option<Vec<String>>,
    /// Write the results as JSON to FILE.
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// Write the plots (alpha_p against the amplitude, one PNG per tensor, kappa and family) to
    /// DIR.
    #[arg(long, value_name = "DIR")]
    report: Option<PathBuf>,
    /// No progress bar.
    #[arg(long, short)]
    quiet: bool,
}

impl DistortionArgs {
    /// The sweep these arguments choose.
    fn params(&self) -> Result<DistortionParams> {
        let mut p = DistortionParams::with_seed(self.seed.unwrap_or(7));
        if let Some(s) = &self.seeds {
            p.seeds = s.clone();
        }
        if let Some(t) = &self.tensors {
            for name in t {
                distortion::tensor_formulas(name)?;
            }
            p.tensors = t.clone();
        }
        if let Some(l) = &self.levels {
            p.levels = l.clone();
        }
        if let Some(k) = self.kappa {
            p.kappas = vec![k];
        }
        p.kernel = self.kernel.unwrap_or(p.kernel);
        p.solver = self.solver.unwrap_or(p.solver);
        if let Some(s) = self.scheme {
            p.variants = vec![Variant {
                scheme: s,
                gradient: self.gradient.unwrap_or_default(),
            }];
        } else if let Some(g) = self.gradient {
            p.variants.retain(|v| v.gradient == g);
        }
        Ok(p)
    }
}

fn cell(v: Option<f64>) -> String {
    v.map_or_else(|| "-".into(), |x| format!("{x:.2}"))
}

/// Runs the sweep and prints one table per (tensor, kappa).
pub fn run(o: &DistortionArgs) -> Result<()> {
    super::Choices {
        kappa: o.kappa,
        ..Default::default()
    }
    .check()?;
    super::check_levels(&o.levels)?;
    if let Some(path) = &o.json {
        super::check_output_file(path)?;
    }
    if let Some(dir) = &o.report {
        super::check_output_dir(dir)?;
    }
    let p = o.params()?;
    print_header(&p);
    let pb = crate::commands::study::progress(p.len(), o.quiet);
    let done = AtomicUsize::new(0);
    let rows = distortion::run(&p, |v, t, d, kappa| {
        done.fetch_add(1, Ordering::Relaxed);
        pb.inc(1);
        pb.set_message(format!("{v} {t} {d} kappa {kappa}"));
    })?;
    pb.finish_and_clear();
    print_tables(&p, &rows);
    if let Some(dir) = &o.report {
        write_plots(dir, &p, &rows)?;
    }
    if let Some(path) = &o.json {
        let text = serde_json::to_string_pretty(&serde_json::json!({
            "study": "distortion",
            "exact": anisph::analysis::deck::EXACT,
            "parameters": p,
            "rows": rows,
        }))
        .context("serialising the study")?;
        write_atomic(path, text.as_bytes())?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

/// The study's set-up, before the tables.
fn print_header(p: &DistortionParams) {
    let lv: Vec<String> = p.levels.iter().map(|n| n.to_string()).collect();
    println!("anisph study distortion: how particle irregularity affects each scheme");
    println!(
        "  domain (0,1)^2, Dirichlet on all faces, p = {}",
        anisph::analysis::deck::EXACT
    );
    println!(
        "  D = diag(1, 1/4); N = R(30deg) D R(30deg)^T; mI = m(r) I, mN = m(r) N with m = {}",
        distortion::HETEROGENEITY
    );
    let seeds: Vec<String> = p.seeds.iter().map(|s| s.to_string()).collect();
    println!(
        "  jitter: interior particles moved by eps*dx*U[-1,1]^2 (seed {}); smooth: x = xi + delta sin(2 pi xi) sin(2 pi eta) (both coordinates)",
        seeds.join(", ")
    );
    if p.seeds.len() > 1 {
        println!("  jitter cells: the median over the seeds; the spread (lowest-highest alpha_p) follows each table");
    }
    println!(
        "  levels n = {}, kappa {}, kernel {}, solver {}, {} studies; cells: alpha_p / alpha_u (least-squares fit over the levels)",
        lv.join(","),
        p.kappas.iter().map(|k| k.to_string()).collect::<Vec<_>>().join(" and "),
        p.kernel,
        p.solver.label(),
        p.len()
    );
    println!();
}

/// One table per (tensor, kappa): the orders, the finest-level errors and the spread over seeds.
fn print_tables(p: &DistortionParams, rows: &[DistortionRow]) {
    let labels: Vec<String> = p
        .distributions
        .iter()
        .map(|d| match *d {
            anisph::cloud::Distribution::Uniform => "uniform".to_string(),
            anisph::cloud::Distribution::Jitter { amplitude, .. } => format!("eps {amplitude}"),
            anisph::cloud::Distribution::Smooth { amplitude } => format!("delta {amplitude}"),
        })
        .collect();
    let width = p
        .variants
        .iter()
        .map(|v| v.to_string().len())
        .max()
        .unwrap_or(8)
        .max(8);
    for &kappa in &p.kappas {
        for t in &p.tensors {
            println!("Tensor {t}, kappa {kappa}");
            print!("  {:<width$}", "scheme");
            for l in &labels {
                print!(" {l:>11}");
            }
            println!();
            for v in &p.variants {
                print!("  {:<width$}", v.to_string());
                for d in &p.distributions {
                    let r = find(rows, v, t, d, kappa);
                    print!(
                        " {:>11}",
                        format!("{}/{}", cell(r.alpha_p), cell(r.alpha_u))
                    );
                }
                println!();
            }
            println!(
                "  finest-level e_p (n = {}):",
                p.levels.last().copied().unwrap_or(0)
            );
            for v in &p.variants {
                print!("  {:<width$}", v.to_string());
                for d in &p.distributions {
                    print!(" {:>11.2e}", find(rows, v, t, d, kappa).err_p_finest);
                }
                println!();
            }
            if p.seeds.len() > 1 {
                println!("  spread of alpha_p over the seeds (lowest-highest):");
                for v in &p.variants {
                    print!("  {:<width$}", v.to_string());
                    for d in &p.distributions {
                        let r = find(rows, v, t, d, kappa);
                        let c = match (r.family, r.amplitude, r.alpha_p_range) {
                            ("jitter", a, Some((lo, hi))) if a > 0.0 => format!("{lo:.2}-{hi:.2}"),
                            _ => "".into(),
                        };
                        print!(" {c:>11}");
                    }
                    println!();
                }
            }
            println!();
        }
    }
}

/// `--report DIR`: alpha_p against the distortion, one plot per family, tensor and kappa.
fn write_plots(dir: &std::path::Path, p: &DistortionParams, rows: &[DistortionRow]) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    for &kappa in &p.kappas {
        for t in &p.tensors {
            for family in ["jitter", "smooth"] {
                let series: Vec<(String, Vec<(f64, f64)>)> = p
                    .variants
                    .iter()
                    .map(|v| {
                        let pts = rows
                            .iter()
                            .filter(|r| {
                                r.scheme == v.to_string()
                                    && &r.tensor == t
                                    && r.kappa == kappa
                                    && (r.family == family || r.amplitude == 0.0)
                            })
                            .filter_map(|r| r.alpha_p.map(|a| (r.amplitude, a)))
                            .collect();
                        (v.to_string(), pts)
                    })
                    .collect();
                let path = dir.join(format!("distortion_{family}_{t}_kappa{kappa}.png"));
                crate::plot::lines(
                    &path,
                    &series,
                    if family == "jitter" {
                        "jitter amplitude eps"
                    } else {
                        "smooth-map amplitude delta"
                    },
                    "alpha_p",
                    &format!("alpha_p against {family} distortion, tensor {t}, kappa {kappa}"),
                )?;
                println!("wrote {}", path.display());
            }
        }
    }
    Ok(())
}

fn find<'a>(
    rows: &'a [DistortionRow],
    v: &Variant,
    t: &str,
    d: &anisph::cloud::Distribution,
    kappa: f64,
) -> &'a DistortionRow {
    let label = v.to_string();
    let (family, amplitude) = match *d {
        anisph::cloud::Distribution::Uniform => ("jitter", 0.0),
        anisph::cloud::Distribution::Jitter { amplitude, .. } => ("jitter", amplitude),
        anisph::cloud::Distribution::Smooth { amplitude } => ("smooth", amplitude),
    };
    rows.iter()
        .find(|r| {
            r.scheme == label
                && r.tensor == t
                && r.family == family
                && r.amplitude == amplitude
                && r.kappa == kappa
        })
        .expect("every combination has a row")
}
