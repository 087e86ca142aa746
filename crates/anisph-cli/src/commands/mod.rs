//! The subcommands.

pub mod bench;
pub mod distortion;
pub mod layered;
pub mod monotone;
pub mod plot;
pub mod schemes;
pub mod solve;
pub mod study;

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
