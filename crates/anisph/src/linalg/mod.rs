//! Sparse matrices and linear solvers. The only module that names the sparse-matrix crate
//! (faer).

mod csr;
pub mod dense;
mod direct;
pub mod krylov;
mod solver;

pub use csr::CsrMatrix;
pub use direct::DirectLu;
pub use solver::{LinearSolver, SolveInfo, SolverKind};
