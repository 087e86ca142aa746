//! # anisph
//!
//! Meshless (SPH) discretisation of the generalised Laplace equation
//!
//! $$-\nabla\cdot\big(M(r)\nabla p\big) = g \quad\text{in } \Omega, \qquad p = p_D \text{ on } \partial\Omega,$$
//!
//! for anisotropic (full symmetric tensor $M$) and heterogeneous media, on particle clouds in
//! 1D, 2D and 3D, following Lukyanov & Vuik. The modules follow the pipeline:
//!
//! [`cloud`] → [`neighbours`] → [`operators`] → [`problem`] → [`scheme`] → [`assembly`] →
//! [`linalg`] → [`analysis`] → [`io`].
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

pub mod analysis;
pub mod assembly;
pub mod cloud;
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

pub use error::{Error, Result};
