//! Preconditioners $z \approx A^{-1} r$: Jacobi and ILU(0), and the names of all of them
//! ([`PrecondKind`]; the factory that builds them is [`super::SolverKind`]'s).

use super::base::Preconditioner;
use super::CsrMatrix;
use crate::error::{Error, Result};
use rayon::prelude::*;

/// The preconditioners, by name in case files (`[solver] preconditioner`).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub enum PrecondKind {
    /// None (identity).
    None,
    /// Diagonal scaling.
    Jacobi,
    /// Incomplete LU with the sparsity of $A$.
    Ilu0,
    /// Smoothed-aggregation AMG, one V-cycle per application.
    #[default]
    Amg,
    /// hypre's BoomerAMG, one V-cycle per application (feature `hypre`).
    BoomerAmg,
}

impl PrecondKind {
    /// The name used in case files.
    pub fn name(self) -> &'static str {
        match self {
            PrecondKind::None => "none",
            PrecondKind::Jacobi => "jacobi",
            PrecondKind::Ilu0 => "ilu0",
            PrecondKind::Amg => "amg",
            PrecondKind::BoomerAmg => "boomeramg",
        }
    }
}

impl std::fmt::Display for PrecondKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for PrecondKind {
    type Err = Error;
    /// By name; [`Error::InvalidParameter`] naming the case key for an unknown one.
    fn from_str(name: &str) -> Result<Self> {
        Ok(match name {
            "none" => PrecondKind::None,
            "jacobi" => PrecondKind::Jacobi,
            "ilu0" => PrecondKind::Ilu0,
            "amg" => PrecondKind::Amg,
            "boomeramg" => PrecondKind::BoomerAmg,
            _ => {
                return Err(Error::parameter(
                    "solver.preconditioner",
                    format!("unknown preconditioner `{name}` (expected none, jacobi, ilu0, amg or boomeramg)"),
                ))
            }
        })
    }
}

/// $z_i = r_i / a_{ii}$.
#[derive(Clone, Debug)]
pub struct Jacobi {
    inv_diag: Vec<f64>,
}

fn zero_diagonal(row: usize, what: &str) -> Error {
    Error::Solver {
        solver: what.into(),
        message: format!("zero diagonal in row {row}: the {what} preconditioner is undefined (a bordered pure-Neumann system has one: use the direct or auto solver)"),
    }
}

/// The diagonal of `a`, checked non-zero and finite (the `what` preconditioner needs it).
///
/// # Errors
/// [`Error::Solver`] naming the first bad row.
pub(crate) fn checked_diagonal(a: &CsrMatrix, what: &str) -> Result<Vec<f64>> {
    (0..a.nrows())
        .map(|i| {
            let d = a.get(i, i);
            if d == 0.0 || !d.is_finite() {
                Err(zero_diagonal(i, what))
            } else {
                Ok(d)
            }
        })
        .collect()
}

impl Jacobi {
    /// # Errors
    /// [`Error::Solver`] for a zero or non-finite diagonal entry.
    pub fn new(a: &CsrMatrix) -> Result<Self> {
        let inv_diag = checked_diagonal(a, "jacobi")?
            .iter()
            .map(|d| 1.0 / d)
            .collect();
        Ok(Self { inv_diag })
    }
}

impl Preconditioner for Jacobi {
    fn apply(&self, r: &[f64], z: &mut [f64]) {
        z.par_iter_mut()
            .zip(r.par_iter().zip(&self.inv_diag))
            .for_each(|(z, (r, d))| *z = r * d);
    }
}

/// ILU(0): $L U \approx A$ with the sparsity pattern of $A$ (IKJ variant, Saad §10.3).
#[derive(Clone, Debug)]
pub struct Ilu0 {
    lu: CsrMatrix,
    /// Position of the diagonal within each row.
    diag_in_row: Vec<usize>,
}

impl Ilu0 {
    /// # Errors
    /// [`Error::Solver`] for a missing diagonal or a zero pivot.
    pub fn new(a: &CsrMatrix) -> Result<Self> {
        let n = a.nrows();
        let mut vals: Vec<f64> = (0..n).flat_map(|i| a.row(i).1.to_vec()).collect();
        let row_ptr: Vec<usize> = std::iter::once(0)
            .chain((0..n).scan(0, |s, i| {
                *s += a.row(i).0.len();
                Some(*s)
            }))
            .collect();
        let cols: Vec<u32> = (0..n).flat_map(|i| a.row(i).0.to_vec()).collect();
        let mut diag = vec![0usize; n];
        for i in 0..n {
            let c = &cols[row_ptr[i]..row_ptr[i + 1]];
            diag[i] = row_ptr[i]
                + c.binary_search(&(i as u32))
                    .map_err(|_| zero_diagonal(i, "ilu0"))?;
        }
        let mut pos = vec![usize::MAX; n];
        for i in 0..n {
            let (s, e) = (row_ptr[i], row_ptr[i + 1]);
            for k in s..e {
                pos[cols[k] as usize] = k;
            }
            for k in s..diag[i] {
                let j = cols[k] as usize;
                let pivot = vals[diag[j]];
                if pivot == 0.0 || !pivot.is_finite() {
                    return Err(Error::Solver {
                        solver: "ilu0".into(),
                        message: format!("zero pivot in row {j}"),
                    });
                }
                let l = vals[k] / pivot;
                vals[k] = l;
                for m in diag[j] + 1..row_ptr[j + 1] {
                    let p = pos[cols[m] as usize];
                    if p != usize::MAX && p >= s && p < e {
                        vals[p] -= l * vals[m];
                    }
                }
            }
            for k in s..e {
                pos[cols[k] as usize] = usize::MAX;
            }
            if vals[diag[i]] == 0.0 {
                return Err(Error::Solver {
                    solver: "ilu0".into(),
                    message: format!("zero pivot in row {i}"),
                });
            }
        }
        let diag_in_row = (0..n).map(|i| diag[i] - row_ptr[i]).collect();
        Ok(Self {
            lu: CsrMatrix::from_parts(n, n, row_ptr, cols, vals),
            diag_in_row,
        })
    }
}

impl Preconditioner for Ilu0 {
    fn apply(&self, r: &[f64], z: &mut [f64]) {
        let n = r.len();
        // L y = r (unit lower), then U z = y
        for i in 0..n {
            let (c, v) = self.lu.row(i);
            let d = self.diag_in_row[i];
            let mut s = r[i];
            for k in 0..d {
                s -= v[k] * z[c[k] as usize];
            }
            z[i] = s;
        }
        for i in (0..n).rev() {
            let (c, v) = self.lu.row(i);
            let d = self.diag_in_row[i];
            let mut s = z[i];
            for k in d + 1..c.len() {
                s -= v[k] * z[c[k] as usize];
            }
            z[i] = s / v[d];
        }
    }
}
