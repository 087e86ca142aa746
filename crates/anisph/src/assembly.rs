//! Assembly of $A p = b$ (SPEC §4.1–4.3): rows of $-\mathcal{L}$ at the unknown particles,
//! Dirichlet columns moved to the right-hand side.
//!
//! Rows are computed in parallel (rayon), each into its own buffer, and concatenated in row
//! order, so the result is bit-for-bit the same for any number of threads.

use crate::cloud::ParticleCloud;
use crate::error::{Error, Result};
use crate::linalg::CsrMatrix;
use crate::scheme::{Scheme, SchemeContext, StencilRow};
use rayon::prelude::*;

/// The assembled system over the unknowns.
#[derive(Clone, Debug)]
pub struct LinearSystem {
    /// $A = -\mathcal{L}$ restricted to unknowns.
    pub matrix: CsrMatrix,
    /// $b = g + \mathcal{L}_{ID}\, p_D$.
    pub rhs: Vec<f64>,
    /// The particle index of each unknown, ascending.
    pub unknowns: Vec<usize>,
}

impl LinearSystem {
    /// The full pressure field: `solution` at the unknowns, `dirichlet` elsewhere.
    pub fn scatter(&self, solution: &[f64], dirichlet: &[f64]) -> Vec<f64> {
        let mut p = dirichlet.to_vec();
        for (k, &i) in self.unknowns.iter().enumerate() {
            p[i] = solution[k];
        }
        p
    }
}

/// Rows `rows` of the operator $\mathcal{L}$ over all particles, in parallel.
pub fn operator_rows<const D: usize, S: Scheme<D>>(
    scheme: &S,
    ctx: &SchemeContext<'_, D>,
    rows: &[usize],
) -> CsrMatrix {
    let n = ctx.ops.len();
    let parts: Vec<(Vec<u32>, Vec<f64>)> = rows
        .par_iter()
        .map_init(
            || StencilRow::new(n),
            |acc, &i| {
                scheme.add_row(ctx, i, acc);
                let (mut c, mut v) = (Vec::new(), Vec::new());
                acc.drain_sorted(&mut c, &mut v);
                (c, v)
            },
        )
        .collect();
    let mut row_ptr = Vec::with_capacity(rows.len() + 1);
    row_ptr.push(0);
    let total: usize = parts.iter().map(|p| p.0.len()).sum();
    let (mut cols, mut vals) = (Vec::with_capacity(total), Vec::with_capacity(total));
    for (c, v) in parts {
        cols.extend_from_slice(&c);
        vals.extend_from_slice(&v);
        row_ptr.push(cols.len());
    }
    CsrMatrix::from_parts(rows.len(), n, row_ptr, cols, vals)
}

/// The full operator $\mathcal{L}$ (all particles as rows and columns).
pub fn operator<const D: usize, S: Scheme<D>>(scheme: &S, ctx: &SchemeContext<'_, D>) -> CsrMatrix {
    let all: Vec<usize> = (0..ctx.ops.len()).collect();
    operator_rows(scheme, ctx, &all)
}

/// Assembles $A p = b$ for the interior particles of `cloud`.
///
/// # Errors
/// [`Error::NoDirichlet`] if no particle is Dirichlet.
pub fn assemble<const D: usize, S: Scheme<D>>(
    scheme: &S,
    ctx: &SchemeContext<'_, D>,
    cloud: &ParticleCloud<D>,
    source: &[f64],
    dirichlet: &[f64],
) -> Result<LinearSystem> {
    let unknowns = cloud.interior();
    if unknowns.len() == cloud.len() {
        return Err(Error::NoDirichlet);
    }
    let l = operator_rows(scheme, ctx, &unknowns);
    Ok(restrict(&l, cloud, source, dirichlet))
}

/// Forms $A p = b$ from the operator rows `l` of the interior particles of `cloud` (as built
/// by [`operator_rows`] for `cloud.interior()`): $A = -\mathcal{L}$ on the unknown columns,
/// $b = g + \mathcal{L}_{ID}\, p_D$.
///
/// # Panics
/// If `l` does not have one row per interior particle.
pub fn restrict<const D: usize>(
    l: &CsrMatrix,
    cloud: &ParticleCloud<D>,
    source: &[f64],
    dirichlet: &[f64],
) -> LinearSystem {
    let unknowns = cloud.interior();
    assert_eq!(
        l.nrows(),
        unknowns.len(),
        "restrict: one operator row per unknown"
    );
    let mut index = vec![u32::MAX; cloud.len()];
    for (k, &i) in unknowns.iter().enumerate() {
        index[i] = k as u32;
    }
    let parts: Vec<(Vec<u32>, Vec<f64>, f64)> = (0..unknowns.len())
        .into_par_iter()
        .map(|r| {
            let (c, v) = l.row(r);
            let mut b = source[unknowns[r]];
            let (mut cols, mut vals) = (Vec::with_capacity(c.len()), Vec::with_capacity(c.len()));
            for (&j, &lij) in c.iter().zip(v) {
                let k = index[j as usize];
                if k == u32::MAX {
                    b += lij * dirichlet[j as usize];
                } else {
                    cols.push(k);
                    vals.push(-lij);
                }
            }
            (cols, vals, b)
        })
        .collect();
    let mut row_ptr = Vec::with_capacity(unknowns.len() + 1);
    row_ptr.push(0);
    let (mut cols, mut vals, mut rhs) =
        (Vec::new(), Vec::new(), Vec::with_capacity(unknowns.len()));
    for (c, v, b) in parts {
        cols.extend_from_slice(&c);
        vals.extend_from_slice(&v);
        row_ptr.push(cols.len());
        rhs.push(b);
    }
    let n = unknowns.len();
    LinearSystem {
        matrix: CsrMatrix::from_parts(n, n, row_ptr, cols, vals),
        rhs,
        unknowns,
    }
}
