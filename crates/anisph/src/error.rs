//! The library's one error type.

use std::fmt::Write as _;

/// Result alias used throughout anisph.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Formats a point as `[x, y, z]` with enough digits to find it.
pub(crate) fn fmt_point(p: &[f64]) -> String {
    let mut s = String::from("[");
    for (k, v) in p.iter().enumerate() {
        if k > 0 {
            s.push_str(", ");
        }
        let _ = write!(s, "{v:.6}");
    }
    s.push(']');
    s
}

fn fmt_values(v: &[f64]) -> String {
    let parts: Vec<String> = v.iter().map(|x| format!("{x:.6e}")).collect();
    parts.join(", ")
}

/// Everything that can go wrong in anisph.
///
/// Input errors (a bad case file, a bad formula, a tensor that is not SPD) and numerical
/// failures (a singular matrix, a particle without enough neighbours) are told apart by
/// [`Error::is_input_error`], which the CLI maps to exit codes 2 and 1.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A formula string does not parse.
    #[error("formula `{formula}`: {message} at character {}", position + 1)]
    Formula {
        /// The formula as given.
        formula: String,
        /// Byte offset of the problem (0-based).
        position: usize,
        /// What is wrong.
        message: String,
    },
    /// A case file (or other configuration) is invalid.
    #[error("{location}: {message}")]
    Config {
        /// Where: a file name with line and column, or a key path.
        location: String,
        /// What is wrong.
        message: String,
    },
    /// A parameter is out of its valid range.
    #[error("invalid parameter `{name}`: {message}")]
    InvalidParameter {
        /// Parameter name.
        name: String,
        /// What is wrong with it.
        message: String,
    },
    /// The mobility tensor is not symmetric at a particle.
    #[error(
        "mobility tensor at particle {particle} {} is not symmetric: M[{row}][{col}] = {upper} but M[{col}][{row}] = {lower}",
        fmt_point(position)
    )]
    TensorNotSymmetric {
        /// Particle index.
        particle: usize,
        /// Its position.
        position: Vec<f64>,
        /// Row of the offending entry.
        row: usize,
        /// Column of the offending entry.
        col: usize,
        /// `M[row][col]`.
        upper: f64,
        /// `M[col][row]`.
        lower: f64,
    },
    /// The mobility tensor is not positive definite (or not finite) at a particle.
    #[error(
        "mobility tensor at particle {particle} {} is not positive definite: eigenvalues {}",
        fmt_point(position),
        fmt_values(eigenvalues)
    )]
    TensorNotSpd {
        /// Particle index.
        particle: usize,
        /// Its position.
        position: Vec<f64>,
        /// Eigenvalues, ascending.
        eigenvalues: Vec<f64>,
    },
    /// A scalar field is not finite at a particle.
    #[error(
        "{field} is not finite at particle {particle} {}: {value}",
        fmt_point(position)
    )]
    NotFinite {
        /// Which field.
        field: String,
        /// Particle index.
        particle: usize,
        /// Its position.
        position: Vec<f64>,
        /// The value found.
        value: f64,
    },
    /// The renormalisation matrix $B_I$ of a particle is singular: its neighbours do not span
    /// $\mathbb{R}^D$.
    #[error(
        "renormalisation matrix of particle {particle} {} is singular ({neighbours} neighbours): its neighbours do not span the space (they lie on a line or a plane); check the cloud there, or increase kappa so that the support reaches particles off that line",
        fmt_point(position)
    )]
    SingularRenormalisation {
        /// Particle index.
        particle: usize,
        /// Its position.
        position: Vec<f64>,
        /// How many neighbours it has.
        neighbours: usize,
    },
    /// A particle has fewer neighbours than the corrected gradient needs ($D$).
    #[error(
        "particle {particle} {} has {neighbours} neighbours within the kernel support; the corrected gradient needs at least {needed}: increase kappa or fix the cloud",
        fmt_point(position)
    )]
    TooFewNeighbours {
        /// Particle index.
        particle: usize,
        /// Its position.
        position: Vec<f64>,
        /// How many neighbours it has.
        neighbours: usize,
        /// How many are needed.
        needed: usize,
    },
    /// Interior particles whose kernel support is cut: the cloud has a boundary its kinds do
    /// not mark (see [`crate::operators::check_support`]).
    #[error(
        "{count} particle(s) treated as interior have an incomplete kernel support, e.g. particle {particle} {} (its Shepard sum is {ratio:.2} of a full support's, a flat boundary gives about 0.5, and no neighbour lies on its empty side): the cloud's boundary is not its bounding box. Mark the boundary particles with a `kind` column (1 or dirichlet; docs/case-format.md), or set [particles] incomplete_support = \"allow\" if the cloud is what you mean",
        fmt_point(position)
    )]
    IncompleteSupport {
        /// How many interior particles fail the test.
        count: usize,
        /// The one with the smallest sum.
        particle: usize,
        /// Its position.
        position: Vec<f64>,
        /// Its Shepard sum over a full support's (the cloud's 90th percentile).
        ratio: f64,
    },
    /// A point file's `kind` disagrees with the boundary conditions
    /// ([`crate::problem::BoundaryConditions::check_kinds`]).
    #[error(
        "particle {particle} {} is kind {given} in the point file, but {reason}{}",
        fmt_point(position),
        if *count > 1 { format!(" ({count} particles disagree)") } else { String::new() }
    )]
    BoundaryKind {
        /// The first particle that disagrees.
        particle: usize,
        /// Its position.
        position: Vec<f64>,
        /// Its kind as the file gave it.
        given: String,
        /// Why it cannot be that kind, and what to do.
        reason: String,
        /// How many particles disagree.
        count: usize,
    },
    /// The neighbour graph has more than one component.
    #[error(
        "the cloud falls apart into {} clusters of {sizes:?} particles that no kernel support connects (particle {particle} {} is in the smallest): remove the stray particles, or give each part its own case",
        sizes.len(),
        fmt_point(position)
    )]
    DisconnectedCloud {
        /// Particles per cluster, largest first.
        sizes: Vec<usize>,
        /// A particle of the smallest cluster.
        particle: usize,
        /// Its position.
        position: Vec<f64>,
    },
    /// A run would need more memory than the machine has.
    #[error("{particles} particles need about {needed:.1} GB (the measured bytes per particle of a solve), but {available:.1} GB are available: use fewer particles, or pass --no-memory-check to try anyway")]
    InsufficientMemory {
        /// Particles of the run.
        particles: usize,
        /// Estimated need, GB.
        needed: f64,
        /// Available, GB.
        available: f64,
    },
    /// There is no Dirichlet particle: the problem has no unique solution.
    #[error("no Dirichlet particle: the pressure is fixed only up to a constant")]
    NoDirichlet,
    /// Pure-Neumann data that violate $\int g\,dV = \oint q\,dS$.
    #[error("pure-Neumann data are incompatible: the source integrates to {source_integral:.6e} but the boundary outflow is {outflow:.6e} (relative defect {relative:.3e} > tolerance {tolerance:.1e}); with only flux conditions they must balance")]
    IncompatibleNeumann {
        /// $\int g\,dV$.
        source_integral: f64,
        /// $\oint q\,dS$.
        outflow: f64,
        /// Relative defect.
        relative: f64,
        /// Tolerance.
        tolerance: f64,
    },
    /// The linear solver failed.
    #[error("linear solver `{solver}` failed: {message}")]
    Solver {
        /// Solver name.
        solver: String,
        /// What happened.
        message: String,
    },
    /// An iterative solver did not reach its tolerance.
    #[error(
        "solver did not converge: relative residual {residual:.3e} after {iterations} iterations"
    )]
    NoConvergence {
        /// Iterations done.
        iterations: usize,
        /// Relative residual reached.
        residual: f64,
    },
    /// The work was interrupted ([`request_interrupt`]: Ctrl-C in the Python module).
    #[error("interrupted")]
    Interrupted,
    /// Reading or writing a file failed. The message includes the cause, so the cause is not
    /// also given as [`std::error::Error::source`] (a reporter that walks the chain would
    /// print it twice).
    #[error("{path}: {cause}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        cause: std::io::Error,
    },
}

impl Error {
    /// The error with its particle index (if it names one) renumbered through `order`: a
    /// failure at particle `k` of a cloud renumbered by [`crate::cloud::order`] names the
    /// input's particle `order[k]`.
    #[must_use]
    pub fn renumber_particle(mut self, order: &[u32]) -> Self {
        match &mut self {
            Error::TensorNotSymmetric { particle, .. }
            | Error::TensorNotSpd { particle, .. }
            | Error::NotFinite { particle, .. }
            | Error::SingularRenormalisation { particle, .. }
            | Error::TooFewNeighbours { particle, .. }
            | Error::IncompleteSupport { particle, .. }
            | Error::DisconnectedCloud { particle, .. }
            | Error::BoundaryKind { particle, .. } => {
                if let Some(&i) = order.get(*particle) {
                    *particle = i as usize;
                }
            }
            _ => {}
        }
        self
    }

    /// True for errors caused by the input (case, formulas, tensors, parameters, files), false
    /// for numerical failures.
    pub fn is_input_error(&self) -> bool {
        !matches!(
            self,
            Error::SingularRenormalisation { .. }
                | Error::Solver { .. }
                | Error::NoConvergence { .. }
                | Error::Interrupted
        )
    }

    /// [`Error::Io`]: reading or writing `path` failed with `cause`.
    pub fn io(path: &std::path::Path, cause: std::io::Error) -> Self {
        Error::Io {
            path: path.display().to_string(),
            cause,
        }
    }

    /// A configuration error at `location`.
    pub(crate) fn config(location: impl Into<String>, message: impl Into<String>) -> Self {
        Error::Config {
            location: location.into(),
            message: message.into(),
        }
    }

    /// An invalid parameter.
    pub fn parameter(name: impl Into<String>, message: impl Into<String>) -> Self {
        Error::InvalidParameter {
            name: name.into(),
            message: message.into(),
        }
    }
}

static INTERRUPT: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Asks the work running in this process to stop at its next check ([`check_interrupt`]:
/// each Krylov iteration, and between the stages of a discretisation), with
/// [`Error::Interrupted`]. The Python module calls it on Ctrl-C; the command-line tool ends
/// on the signal instead.
pub fn request_interrupt() {
    INTERRUPT.store(true, std::sync::atomic::Ordering::Relaxed);
}

/// Withdraws a [`request_interrupt`] (before new work starts).
pub fn clear_interrupt() {
    INTERRUPT.store(false, std::sync::atomic::Ordering::Relaxed);
}

/// [`Error::Interrupted`] if an interrupt was requested.
///
/// # Errors
/// [`Error::Interrupted`].
pub fn check_interrupt() -> Result<()> {
    match INTERRUPT.load(std::sync::atomic::Ordering::Relaxed) {
        true => Err(Error::Interrupted),
        false => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_io_error_names_its_cause_once() {
        let e = Error::Io {
            path: "out/case.vtu".into(),
            cause: std::io::Error::new(std::io::ErrorKind::NotFound, "no such folder"),
        };
        assert_eq!(e.to_string(), "out/case.vtu: no such folder");
        assert!(std::error::Error::source(&e).is_none());
    }
}
