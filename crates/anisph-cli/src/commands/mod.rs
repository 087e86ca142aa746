//! The subcommands, and the choices they share ([`Choices`], applied to a case in one place).

pub mod bench;
pub mod distortion;
pub mod grid;
pub mod layered;
pub mod monotone;
pub mod plot;
pub mod schemes;
pub mod solve;
pub mod study;

/// The discretisation choices a command can override: each applies to what the command runs
/// (a case: [`Choices::apply`]), and a flag that would change nothing is an input error.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct Choices {
    /// Scheme (see `anisph schemes`); default: the case's, else lukyanov-vuik.
    #[arg(long)]
    pub scheme: Option<anisph::scheme::SchemeKind>,
    /// Kernel: cubic-spline (default) or wendland-c2.
    #[arg(long)]
    pub kernel: Option<anisph::kernel::KernelKind>,
    /// Gradient of the velocity and the deviatoric part: corrected (default) or quadratic.
    #[arg(long)]
    pub gradient: Option<anisph::operators::GradientKind>,
    /// Monotone fall-back: none (default, or the case's) or afc (flux-corrected, nonlinear:
    /// a discrete maximum principle for every scheme).
    #[arg(long)]
    pub limiter: Option<anisph::solve::Limiter>,
    /// kappa = h/dx; default 1.3, or the case's.
    #[arg(long, allow_negative_numbers = true)]
    pub kappa: Option<f64>,
    /// Seed of the jitter (default 7, or the case's).
    #[arg(long)]
    pub seed: Option<u64>,
}

impl Choices {
    /// The checks no run needs to start for: kappa positive.
    ///
    /// # Errors
    /// An input error naming the flag.
    pub fn check(&self) -> anyhow::Result<()> {
        if let Some(k) = self.kappa {
            if !(k.is_finite() && k > 0.0) {
                anyhow::bail!(anisph::Error::parameter(
                    "kappa",
                    format!("must be positive, got {k}")
                ));
            }
            warn_kappa(k);
        }
        Ok(())
    }

    /// Applies the choices to `case`, and `solver` if given (through [`anisph::io::Case::set_solver`], which
    /// refuses a `[solver]` key it would leave without effect).
    ///
    /// # Errors
    /// [`Choices::check`]'s, `--seed` for a case whose particles are neither jittered nor graded, and
    /// [`anisph::io::Case::set_solver`]'s.
    pub fn apply(
        &self,
        case: &mut anisph::io::Case,
        solver: Option<anisph::linalg::SolverKind>,
    ) -> anyhow::Result<()> {
        self.check()?;
        case.scheme = self.scheme.unwrap_or(case.scheme);
        case.kernel = self.kernel.unwrap_or(case.kernel);
        case.gradient = self.gradient.unwrap_or(case.gradient);
        if let Some(l) = self.limiter {
            case.solve_options.limiter = l;
        }
        if self.kappa.is_none() {
            warn_kappa(case.kappa);
        }
        case.kappa = self.kappa.unwrap_or(case.kappa);
        if let (Some(seed), Some(g)) = (self.seed, case.grading.as_mut()) {
            *g = std::sync::Arc::new(g.with_seed(seed));
        } else if let Some(seed) = self.seed {
            match &mut case.distribution {
                anisph::cloud::Distribution::Jitter { seed: s, .. } if case.points.is_none() => {
                    *s = seed;
                }
                _ => anyhow::bail!(anisph::Error::parameter(
                    "seed",
                    format!(
                        "--seed has no effect: the particles of {} are neither jittered nor graded",
                        case.source
                    )
                )),
            }
        }
        if let Some(s) = solver {
            case.set_solver(s)?;
        }
        Ok(())
    }
}

/// A warning on stderr for a kappa outside the range the schemes were measured on.
fn warn_kappa(kappa: f64) {
    if let Some(w) = anisph::kernel::kappa_warning(kappa) {
        eprintln!("warning: {w}");
    }
}

/// `--solver`'s help: every command that solves has it.
pub const SOLVER_HELP: &str = "Linear solver: auto (default: LU for small systems, GMRES+AMG above), direct, gmres, bicgstab, cg, or METHOD+PRECONDITIONER (gmres+ilu0, bicgstab+jacobi, ...); with the `hypre` feature also hypre-gmres, hypre-bicgstab, hypre-amg and gmres+boomeramg";

/// `--levels N,N,...`, checked: at least one level, each at least 2.
///
/// # Errors
/// An input error naming `levels`.
pub fn check_levels(levels: &Option<Vec<usize>>) -> anyhow::Result<()> {
    match levels {
        Some(l) if l.is_empty() || l.iter().any(|&n| n < 2) => {
            anyhow::bail!(anisph::Error::parameter(
                "levels",
                "need at least one level, each n >= 2"
            ))
        }
        _ => Ok(()),
    }
}

/// A spinner line on stderr with the elapsed time and `template`'s fields after it (indicatif
/// draws it only when stderr is a terminal), or a hidden one when `quiet`.
pub fn spinner(quiet: bool, template: &str, tick: std::time::Duration) -> indicatif::ProgressBar {
    let bar = if quiet {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new_spinner()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(&format!(
            "{{spinner}} [{{elapsed_precise}}] {template}"
        ))
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_spinner()),
    );
    bar.enable_steady_tick(tick);
    bar
}

/// The cells per side of a one-level command (`solve`, `monotone`): `--n`, else the case's `n`
/// or first level. A point-file case does not use it.
///
/// # Errors
/// An input error that says which of the two is missing or too small.
pub fn cells_per_side(given: Option<usize>, case: &anisph::io::Case) -> anyhow::Result<usize> {
    if let (Some(file), Some(n)) = (&case.points, given) {
        anyhow::bail!(anisph::Error::parameter(
            "--n",
            format!(
                "{n} cells per side, but {} reads its particles from {}: a point file is one cloud",
                case.source,
                file.display()
            ),
        ));
    }
    let n = given.unwrap_or(case.n);
    if case.points.is_some() || n >= 2 {
        return Ok(n);
    }
    let message = match given {
        Some(n) => format!("--n {n}: need at least 2 cells per side"),
        None => format!("{} has no `n` or `levels`; give --n", case.source),
    };
    anyhow::bail!(anisph::Error::InvalidParameter {
        name: "n".into(),
        message
    })
}

/// Checks, before any work, that the folder `dir` can be made and written: the nearest part of
/// it that exists must be a folder that takes a new file. So a long run does not fail at its
/// end for an output path it was given. Creates nothing (a probe file is removed at once).
///
/// # Errors
/// [`anisph::Error::Io`] naming `dir`.
pub fn check_output_dir(dir: &std::path::Path) -> anyhow::Result<()> {
    let mut existing = dir;
    while !existing.as_os_str().is_empty() && !existing.exists() {
        existing = existing.parent().unwrap_or(std::path::Path::new(""));
    }
    if existing.as_os_str().is_empty() {
        existing = std::path::Path::new(".");
    }
    if !existing.is_dir() {
        return Err(output_error(
            dir,
            std::io::ErrorKind::NotADirectory,
            format!("{} is not a folder", existing.display()),
        ));
    }
    probe(existing, dir)
}

/// As [`check_output_dir`] for a file: its folder must exist already.
///
/// # Errors
/// [`anisph::Error::Io`] naming `path`.
pub fn check_output_file(path: &std::path::Path) -> anyhow::Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => std::path::Path::new("."),
    };
    if !dir.is_dir() {
        return Err(output_error(
            path,
            std::io::ErrorKind::NotFound,
            format!("the folder {} does not exist", dir.display()),
        ));
    }
    probe(dir, path)
}

/// Creates and removes a probe file in the folder `dir`; an error names `output`.
fn probe(dir: &std::path::Path, output: &std::path::Path) -> anyhow::Result<()> {
    let probe = dir.join(format!(".anisph-probe-{}", std::process::id()));
    std::fs::File::create(&probe).map_err(|e| {
        output_error(
            output,
            e.kind(),
            format!("cannot write in {}: {e}", dir.display()),
        )
    })?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

fn output_error(
    output: &std::path::Path,
    kind: std::io::ErrorKind,
    message: String,
) -> anyhow::Error {
    anisph::Error::io(output, std::io::Error::new(kind, message)).into()
}
