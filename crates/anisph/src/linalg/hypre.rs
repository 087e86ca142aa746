//! hypre's BoomerAMG, through the `hypre` cargo feature (crate `anisph-hypre`, bindgen over
//! Debian's `libhypre-dev` and OpenMPI, one rank). Without the feature the names still parse,
//! and using them is an error that says how to rebuild.

use super::base::{KrylovParams, Preconditioner, SolveInfo};
use super::CsrMatrix;
use crate::error::{Error, Result};

/// Whether this build has the `hypre` feature.
pub const AVAILABLE: bool = cfg!(feature = "hypre");

/// hypre's solvers around BoomerAMG.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum HypreMethod {
    /// hypre's GMRES(m) preconditioned by one BoomerAMG V-cycle (`hypre-gmres`).
    Gmres,
    /// hypre's BiCGStab preconditioned by one V-cycle (`hypre-bicgstab`).
    Bicgstab,
    /// BoomerAMG V-cycles alone (`hypre-amg`).
    Amg,
}

impl std::fmt::Display for HypreMethod {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl HypreMethod {
    /// The name used in case files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            HypreMethod::Gmres => "hypre-gmres",
            HypreMethod::Bicgstab => "hypre-bicgstab",
            HypreMethod::Amg => "hypre-amg",
        }
    }

    /// By name, `None` if it is not a hypre solver.
    pub fn from_name(name: &str) -> Option<Self> {
        [HypreMethod::Gmres, HypreMethod::Bicgstab, HypreMethod::Amg]
            .into_iter()
            .find(|m| m.name() == name)
    }
}

#[cfg(not(feature = "hypre"))]
fn unavailable(what: &str) -> Error {
    Error::parameter(
        "solver",
        format!(
            "`{what}` needs the `hypre` feature, and this anisph was built without it; rebuild \
             with `cargo build --release --features hypre` (needs Debian's libhypre-dev, \
             libopenmpi-dev and libclang-dev)"
        ),
    )
}

#[cfg(feature = "hypre")]
fn csr(a: &CsrMatrix) -> anisph_hypre::CsrRef<'_> {
    let (row_ptr, cols, vals) = a.parts();
    anisph_hypre::CsrRef {
        n: a.nrows(),
        row_ptr,
        cols,
        vals,
    }
}

#[cfg(feature = "hypre")]
fn failed(what: &str, e: anisph_hypre::HypreError) -> Error {
    Error::Solver {
        solver: what.into(),
        message: e.message,
    }
}

/// Solves with hypre's `method` (BoomerAMG with hypre's defaults) to `params.tolerance`; the
/// report's residual is the true one, computed here.
///
/// # Errors
/// [`Error::NoConvergence`] if hypre stops at the iteration limit or the true residual misses
/// the tolerance; [`Error::Solver`] if hypre fails or the feature is not built.
pub fn solve(
    method: HypreMethod,
    a: &CsrMatrix,
    b: &[f64],
    params: &KrylovParams,
) -> Result<(Vec<f64>, SolveInfo)> {
    #[cfg(feature = "hypre")]
    {
        let m = match method {
            HypreMethod::Gmres => anisph_hypre::Method::Gmres {
                restart: params.restart,
            },
            HypreMethod::Bicgstab => anisph_hypre::Method::Bicgstab,
            HypreMethod::Amg => anisph_hypre::Method::Amg,
        };
        let (x, rep) = anisph_hypre::solve(
            csr(a),
            b,
            m,
            &anisph_hypre::BoomerAmgParams::default(),
            params.tolerance,
            params.max_iterations,
        )
        .map_err(|e| failed(method.name(), e))?;
        let residual = super::base::relative_residual(a, &x, b);
        // hypre's GMRES and BiCGStab compute the true residual (with hypre's own product)
        // before they report convergence, and BoomerAMG iterates on it: `converged` means it
        // met the tolerance there. Ours is the same residual summed in another order, so a
        // factor 10 is allowed where hypre converged, none where it stopped at its limit.
        if !rep.converged || residual > 10.0 * params.tolerance {
            return Err(Error::NoConvergence {
                iterations: rep.iterations,
                residual,
            });
        }
        Ok((
            x,
            SolveInfo {
                solver: method.name().into(),
                iterations: rep.iterations,
                residual,
                setup_seconds: rep.copy_seconds + rep.setup_seconds,
                solve_seconds: rep.solve_seconds,
                history: Vec::new(),
            },
        ))
    }
    #[cfg(not(feature = "hypre"))]
    {
        let _ = (a, b, params);
        Err(unavailable(method.name()))
    }
}

/// BoomerAMG (hypre's defaults) as the preconditioner of anisph's Krylov methods: one V-cycle
/// per application. If hypre fails during an application the result is NaN, which the Krylov
/// methods report as an error at once.
///
/// # Errors
/// [`Error::Solver`] if hypre fails in set-up; [`Error::InvalidParameter`] if the feature is
/// not built.
pub fn boomeramg(a: &CsrMatrix) -> Result<Box<dyn Preconditioner>> {
    #[cfg(feature = "hypre")]
    {
        struct Boomer(anisph_hypre::BoomerAmg);
        impl Preconditioner for Boomer {
            fn apply(&self, r: &[f64], z: &mut [f64]) {
                if self.0.apply(r, z).is_err() {
                    z.fill(f64::NAN);
                }
            }
        }
        let amg = anisph_hypre::BoomerAmg::new(csr(a), &anisph_hypre::BoomerAmgParams::default())
            .map_err(|e| failed("boomeramg", e))?;
        Ok(Box::new(Boomer(amg)))
    }
    #[cfg(not(feature = "hypre"))]
    {
        let _ = a;
        Err(unavailable("boomeramg"))
    }
}
