//! Sparse direct LU (faer, partial pivoting, fill-reducing ordering).

use super::base::relative_residual;
use super::{CsrMatrix, LinearSolver, SolveInfo};
use crate::error::{Error, Result};
use faer::prelude::Solve;
use faer::sparse::{SparseColMat, Triplet};
use std::time::Instant;

/// Sparse LU; the reference solver for verification.
#[derive(Clone, Copy, Debug, Default)]
pub struct DirectLu;

impl LinearSolver for DirectLu {
    fn solve(&self, a: &CsrMatrix, b: &[f64]) -> Result<(Vec<f64>, SolveInfo)> {
        LuFactors::new(a)?.solve(a, b, true)
    }
}

/// The memory the LU factors of `a` are estimated to take, in bytes:
/// $200 \cdot \mathrm{nnz}(A) \cdot (n/1000)^{1/3}$. Fitted to the peak memory of `anisph solve
/// --solver direct --no-monotone` (which holds the factors and the run around them):
/// 170–187 bytes per non-zero times $(n/1000)^{1/3}$ for the 2D five-spot and deck cases at
/// 6.5·10³–1.0·10⁵ unknowns and 129–154 for `cases/cube_3d.toml` at 1.3·10³–2.0·10⁴
/// (docs/performance.md); the fill of a fill-reducing ordering grows faster than the matrix.
/// An estimate, not a bound.
pub fn estimated_lu_bytes(a: &CsrMatrix) -> f64 {
    200.0 * a.nnz() as f64 * (a.nrows() as f64 / 1000.0).max(1.0).cbrt()
}

/// Refuses a factorisation whose [`estimated_lu_bytes`] exceed the memory available (the
/// check `anisph --no-memory-check` turns off), before anything is allocated: without it,
/// an LU too large for the machine is killed by the system with no message.
fn check_lu_memory(a: &CsrMatrix) -> Result<()> {
    let needed = estimated_lu_bytes(a);
    match crate::memory::short_of(needed) {
        Some(available) => Err(fail(format!(
            "the LU of {} unknowns ({} non-zeros) would need about {} for its factors \
             (estimated from measured factorisations), but {} are available: use an \
             iterative solver, or pass --no-memory-check to try anyway",
            a.nrows(),
            a.nnz(),
            crate::memory::describe_bytes(needed),
            crate::memory::describe_bytes(available as f64)
        ))),
        None => Ok(()),
    }
}

/// The LU factors of one matrix, for any number of right-hand sides.
#[derive(Debug)]
pub struct LuFactors {
    lu: faer::sparse::linalg::solvers::Lu<usize, f64>,
    setup_seconds: f64,
}

fn fail(message: String) -> Error {
    Error::Solver {
        solver: "direct".into(),
        message,
    }
}

impl LuFactors {
    /// Factorises `a`.
    ///
    /// # Errors
    /// [`Error::Solver`] if `a` is not square, its factors would not fit in the memory
    /// available ([`estimated_lu_bytes`]) or the factorisation fails.
    pub fn new(a: &CsrMatrix) -> Result<Self> {
        if a.nrows() != a.ncols() {
            return Err(fail(format!(
                "matrix is {}x{}, not square",
                a.nrows(),
                a.ncols()
            )));
        }
        check_lu_memory(a)?;
        let t0 = Instant::now();
        let triplets: Vec<Triplet<usize, usize, f64>> = a
            .triplets()
            .map(|(i, j, v)| Triplet::new(i, j, v))
            .collect();
        let m = SparseColMat::<usize, f64>::try_new_from_triplets(a.nrows(), a.ncols(), &triplets)
            .map_err(|e| fail(format!("cannot build the matrix: {e:?}")))?;
        let lu = m
            .sp_lu()
            .map_err(|e| fail(format!("factorisation failed (singular matrix?): {e:?}")))?;
        Ok(Self {
            lu,
            setup_seconds: t0.elapsed().as_secs_f64(),
        })
    }

    /// Solves $Ax = b$ with the factors of `a`; the report's set-up time is the factorisation's
    /// if `first`, else 0 (the factors were paid for by an earlier solve).
    ///
    /// # Errors
    /// [`Error::Solver`] if `b` has the wrong length, or the solution is not finite or misses
    /// a relative residual of 1e-6 (a singular or badly conditioned matrix).
    pub fn solve(&self, a: &CsrMatrix, b: &[f64], first: bool) -> Result<(Vec<f64>, SolveInfo)> {
        if b.len() != a.nrows() {
            return Err(fail(format!(
                "matrix is {}x{} and right-hand side has {} entries",
                a.nrows(),
                a.ncols(),
                b.len()
            )));
        }
        let t1 = Instant::now();
        let rhs = faer::Mat::<f64>::from_fn(b.len(), 1, |i, _| b[i]);
        let sol = self.lu.solve(&rhs);
        let x: Vec<f64> = (0..b.len()).map(|i| sol[(i, 0)]).collect();
        let solve_seconds = t1.elapsed().as_secs_f64();
        if let Some(i) = x.iter().position(|v| !v.is_finite()) {
            return Err(fail(format!(
                "solution is not finite at unknown {i}: the matrix is singular"
            )));
        }
        let residual = relative_residual(a, &x, b);
        if residual > 1e-6 {
            return Err(fail(format!(
                "relative residual {residual:.3e} after LU: the matrix is singular or badly conditioned"
            )));
        }
        Ok((
            x,
            SolveInfo {
                solver: "direct".into(),
                iterations: 1,
                residual,
                setup_seconds: if first { self.setup_seconds } else { 0.0 },
                solve_seconds,
                history: Vec::new(),
            },
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solves_a_small_nonsymmetric_system() {
        // [[4, -1, 0], [-2, 4, -1], [0, -1, 3]] x = [1, 2, 3]
        let a = CsrMatrix::from_parts(
            3,
            3,
            vec![0, 2, 5, 7],
            vec![0, 1, 0, 1, 2, 1, 2],
            vec![4.0, -1.0, -2.0, 4.0, -1.0, -1.0, 3.0],
        );
        let (x, info) = DirectLu.solve(&a, &[1.0, 2.0, 3.0]).unwrap();
        assert!(info.residual < 1e-14);
        let ax = a.mul_vec(&x);
        for (p, q) in ax.iter().zip([1.0, 2.0, 3.0]) {
            assert!((p - q).abs() < 1e-14);
        }
    }

    #[test]
    fn singular_matrix_is_an_error() {
        let a = CsrMatrix::from_parts(
            2,
            2,
            vec![0, 2, 4],
            vec![0, 1, 0, 1],
            vec![1.0, 1.0, 1.0, 1.0],
        );
        assert!(DirectLu.solve(&a, &[1.0, 2.0]).is_err());
    }
}
