//! The subcommands.

pub mod bench;
pub mod distortion;
pub mod layered;
pub mod monotone;
pub mod plot;
pub mod schemes;
pub mod solve;
pub mod study;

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
