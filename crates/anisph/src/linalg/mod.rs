//! Sparse matrices and linear solvers. The only module that names the sparse-matrix crate
//! (faer).

mod amg;
mod base;
mod csr;
mod dense;
mod direct;
mod hypre;
mod krylov;
mod precond;
mod prefetch;
mod solver;
mod stencil_row;

pub(crate) use amg::transpose;
pub use amg::{Amg, AmgParams};
pub(crate) use base::relative_residual;
pub use base::{
    Identity, KrylovParams, LinearOperator, LinearSolver, Preconditioner, RankOneUpdate, SolveInfo,
};
pub use csr::CsrMatrix;
pub(crate) use dense::{dense_inverse, solve_small};
pub use direct::{estimated_lu_bytes, DirectLu, LuFactors};
pub use hypre::{HypreMethod, AVAILABLE as HYPRE_AVAILABLE};
pub use krylov::{solve as krylov_solve, KrylovMethod};
pub use precond::{Ilu0, Jacobi, PrecondKind};
pub(crate) use solver::auto_fallback_label;
pub use solver::{Method, PreparedSolver, SolverKind, AUTO_DIRECT_LIMIT};
pub use stencil_row::StencilRow;
