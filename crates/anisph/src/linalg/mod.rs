//! Sparse matrices and linear solvers. The only module that names the sparse-matrix crate
//! (faer).

pub mod amg;
mod base;
mod csr;
pub mod dense;
mod direct;
pub mod hypre;
pub mod krylov;
pub mod precond;
mod prefetch;
mod solver;
mod stencil_row;

pub(crate) use base::relative_residual;
pub use base::{
    Identity, KrylovParams, LinearOperator, LinearSolver, Preconditioner, RankOneUpdate, SolveInfo,
};
pub use csr::CsrMatrix;
pub use direct::{DirectLu, LuFactors};
pub use hypre::HypreMethod;
pub use krylov::KrylovMethod;
pub use precond::PrecondKind;
pub(crate) use solver::auto_fallback_label;
pub use solver::{Method, PreparedSolver, SolverKind, AUTO_DIRECT_LIMIT};
pub use stencil_row::StencilRow;
