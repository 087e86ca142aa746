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

/// $A + u v^T$: an operator and a rank-one update, applied without forming the update (a
/// bordered singular system's regularisation, for instance).
pub struct RankOneUpdate<'a> {
    /// $A$.
    pub a: &'a dyn LinearOperator,
    /// $u$.
    pub u: Vec<f64>,
    /// $v$.
    pub v: Vec<f64>,
}

impl LinearOperator for RankOneUpdate<'_> {
    fn nrows(&self) -> usize {
        self.a.nrows()
    }

    fn apply_into(&self, x: &[f64], y: &mut [f64]) {
        self.a.apply_into(x, y);
        let s: f64 = self.v.iter().zip(x).map(|(v, x)| v * x).sum();
        for (yk, uk) in y.iter_mut().zip(&self.u) {
            *yk += s * uk;
        }
    }
}
