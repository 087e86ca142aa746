//! What the Krylov solvers need of $A$: its size and products $y = Ax$.

use super::CsrMatrix;

/// A square linear operator, applied in parallel. [`CsrMatrix`] is one; the full scheme's
/// factored operator ([`crate::assembly::FactoredSystem`]) is another.
pub trait LinearOperator: Sync {
    /// The number of rows (and columns).
    fn nrows(&self) -> usize;

    /// $y = Ax$ into `y`.
    ///
    /// # Panics
    /// If `x` or `y` is not `nrows()` long.
    fn apply_into(&self, x: &[f64], y: &mut [f64]);

    /// $y = Ax$.
    fn apply(&self, x: &[f64]) -> Vec<f64> {
        let mut y = vec![0.0; self.nrows()];
        self.apply_into(x, &mut y);
        y
    }
}

impl LinearOperator for CsrMatrix {
    fn nrows(&self) -> usize {
        CsrMatrix::nrows(self)
    }

    fn apply_into(&self, x: &[f64], y: &mut [f64]) {
        self.mul_vec_into(x, y);
    }
}
