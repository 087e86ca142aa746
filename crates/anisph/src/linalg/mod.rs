//! Sparse matrices and linear solvers. The only module that names the sparse-matrix crate
//! (faer).

pub mod amg;
mod csr;
pub mod dense;
mod direct;
pub mod hypre;
pub mod krylov;
mod operator;
mod populate;
pub mod precond;
pub(crate) use populate::populate;
mod prefetch;
mod solver;

pub(crate) use csr::par_concat;
pub use csr::CsrMatrix;
pub use direct::{DirectLu, LuFactors};
pub use hypre::HypreMethod;
pub use krylov::{AmgMatrix, DeviatoricForm, KrylovMethod, KrylovParams};
pub use operator::{LinearOperator, RankOneUpdate};
pub use precond::{PrecondKind, Preconditioner};
pub(crate) use solver::{auto_fallback_label, relative_residual};
pub use solver::{LinearSolver, PreparedSolver, SolveInfo, SolverKind, AUTO_DIRECT_LIMIT};
