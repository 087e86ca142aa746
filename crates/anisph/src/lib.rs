//! # anisph
//!
//! Meshless (SPH) discretisation of the generalised Laplace equation
//!
//! $$-\nabla\cdot\big(M(r)\nabla p\big) = g \quad\text{in } \Omega, \qquad p = p_D \text{ on } \partial\Omega,$$
//!
//! for anisotropic (full symmetric tensor $M$) and heterogeneous media, on particle clouds in
//! 1D, 2D and 3D, following Lukyanov & Vuik (the method: `docs/method.md`). The modules
//! follow the pipeline's three stages, each calling only those before it:
//!
//! * discretise: [`cloud`] → [`neighbours`] → [`operators`] → [`problem`] → [`scheme`] →
//!   [`assembly`] (an [`assembly::Discretisation`]);
//! * solve: [`solve`] (the plan: direct, Krylov with AMG of a named matrix, the factored
//!   operator), on top of [`linalg`] (sparse matrices, LU, Krylov methods, AMG);
//! * analyse: [`analysis`] (errors, rates, studies, monotonicity) and [`io`] (case files,
//!   point files, VTU/CSV/MatrixMarket).
//!
//! # Examples
//!
//! Solve the deck's problem with the N tensor on a 20×20 lattice and check the error:
//!
//! ```
//! use anisph::analysis::{run_level, Setup};
//! # #[allow(unused_imports)]
//! use anisph::cloud::Distribution;
//! use anisph::problem::Problem;
//!
//! let problem = Problem::<2>::manufactured(
//!     "sin(pi*x)*cosh(y) + x*y^2",
//!     &[["13/16", "3*sqrt(3)/16"], ["3*sqrt(3)/16", "7/16"]],
//! )?;
//! // unit square, uniform lattice, kappa 1.3, cubic spline, lukyanov-vuik, solver auto
//! let setup = Setup::new(problem);
//! // or, e.g.: Setup { distribution: Distribution::Jitter { amplitude: 0.1, seed: 7 }, ..Setup::new(problem) }
//! let (level, solution) = run_level(&setup, 20)?;
//! assert!(level.err_p < 5e-3);
//! assert_eq!(solution.pressure.len(), 21 * 21);
//! # Ok::<(), anisph::Error>(())
//! ```
//!
//! A case file in any dimension: [`io::Case::in_dimension`] hands its set-up to a task that
//! is generic over the dimension `D`:
//!
//! ```
//! use anisph::analysis::{run_level, LevelResult, Setup};
//! use anisph::io::{Case, InDimension};
//!
//! let case = Case::from_toml(r#"
//!     dimension = 3
//!     [domain]
//!     min = [0.0, 0.0, 0.0]
//!     max = [1.0, 1.0, 1.0]
//!     [particles]
//!     n = 8
//!     [problem]
//!     exact = "x*y + z^2"
//!     tensor = [["1 + x", "0", "0"], ["0", "1", "0"], ["0", "0", "2"]]
//!     [scheme]
//!     name = "lv-tensor"
//!     gradient = "quadratic"
//! "#, "example.toml")?;
//!
//! struct OneLevel(usize);
//! impl InDimension for OneLevel {
//!     type Output = anisph::Result<LevelResult>;
//!     fn run<const D: usize>(self, setup: Setup<D>) -> Self::Output {
//!         Ok(run_level(&setup, self.0)?.0)
//!     }
//! }
//! let level = case.in_dimension(OneLevel(case.n))??;
//! assert_eq!(level.particles, 9 * 9 * 9);
//! assert!(level.err_p < 1e-2);
//! # Ok::<(), anisph::Error>(())
//! ```

pub mod analysis;
pub mod assembly;
pub mod cloud;
pub mod domain;
mod error;
pub mod geometry;
pub mod io;
pub mod kernel;
pub mod linalg;
mod memory;
pub mod neighbours;
pub mod operators;
pub mod problem;
pub mod scheme;
pub mod solve;

pub use error::{check_interrupt, clear_interrupt, request_interrupt, Error, Result};
pub use memory::{set_memory_check, set_memory_limit};
