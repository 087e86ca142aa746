//! Compressed sparse row matrices with `u32` column indices.

use rayon::prelude::*;

/// A sparse matrix in CSR form; rows sorted by column.
#[derive(Clone, Debug, PartialEq)]
pub struct CsrMatrix {
    nrows: usize,
    ncols: usize,
    row_ptr: Vec<usize>,
    cols: Vec<u32>,
    vals: Vec<f64>,
}

impl CsrMatrix {
    /// Builds from raw parts.
    ///
    /// # Panics
    /// If the parts are inconsistent (lengths, an index out of range, unsorted rows).
    pub fn from_parts(
        nrows: usize,
        ncols: usize,
        row_ptr: Vec<usize>,
        cols: Vec<u32>,
        vals: Vec<f64>,
    ) -> Self {
        assert_eq!(row_ptr.len(), nrows + 1, "row_ptr length");
        assert_eq!(cols.len(), vals.len(), "cols/vals length");
        assert_eq!(*row_ptr.last().unwrap_or(&0), cols.len(), "row_ptr end");
        for r in 0..nrows {
            let c = &cols[row_ptr[r]..row_ptr[r + 1]];
            assert!(
                c.windows(2).all(|w| w[0] < w[1]),
                "row {r} not strictly sorted"
            );
            assert!(
                c.iter().all(|&j| (j as usize) < ncols),
                "row {r}: column out of range"
            );
        }
        Self {
            nrows,
            ncols,
            row_ptr,
            cols,
            vals,
        }
    }

    /// Builds from one `(columns, values)` pair per row, in row order (each sorted).
    ///
    /// # Panics
    /// As [`CsrMatrix::from_parts`].
    pub fn from_rows(rows: Vec<(Vec<u32>, Vec<f64>)>, ncols: usize) -> Self {
        let nrows = rows.len();
        let total = rows.iter().map(|r| r.0.len()).sum();
        let mut row_ptr = Vec::with_capacity(nrows + 1);
        row_ptr.push(0);
        let (mut cols, mut vals) = (Vec::with_capacity(total), Vec::with_capacity(total));
        for (c, v) in rows {
            cols.extend_from_slice(&c);
            vals.extend_from_slice(&v);
            row_ptr.push(cols.len());
        }
        Self::from_parts(nrows, ncols, row_ptr, cols, vals)
    }

    /// Number of rows.
    pub fn nrows(&self) -> usize {
        self.nrows
    }

    /// Number of columns.
    pub fn ncols(&self) -> usize {
        self.ncols
    }

    /// Number of stored entries.
    pub fn nnz(&self) -> usize {
        self.vals.len()
    }

    /// Takes the matrix apart: row starts, column indices, values.
    pub fn into_parts(self) -> (Vec<usize>, Vec<u32>, Vec<f64>) {
        (self.row_ptr, self.cols, self.vals)
    }

    /// The raw arrays: row starts, column indices, values.
    pub fn parts(&self) -> (&[usize], &[u32], &[f64]) {
        (&self.row_ptr, &self.cols, &self.vals)
    }

    /// Row `i` as `(columns, values)`.
    #[inline]
    pub fn row(&self, i: usize) -> (&[u32], &[f64]) {
        let r = self.row_ptr[i]..self.row_ptr[i + 1];
        (&self.cols[r.clone()], &self.vals[r])
    }

    /// Entry `(i, j)`, zero if not stored.
    pub fn get(&self, i: usize, j: usize) -> f64 {
        let (c, v) = self.row(i);
        c.binary_search(&(j as u32)).map(|k| v[k]).unwrap_or(0.0)
    }

    /// $y = A x$, parallel over rows.
    pub fn mul_vec(&self, x: &[f64]) -> Vec<f64> {
        assert_eq!(x.len(), self.ncols, "mul_vec: length");
        (0..self.nrows)
            .into_par_iter()
            .map(|i| {
                let (c, v) = self.row(i);
                c.iter().zip(v).map(|(&j, &a)| a * x[j as usize]).sum()
            })
            .collect()
    }

    /// The entries as `(row, col, value)` triplets, row-major.
    pub fn triplets(&self) -> impl Iterator<Item = (usize, usize, f64)> + '_ {
        (0..self.nrows).flat_map(move |i| {
            let (c, v) = self.row(i);
            c.iter().zip(v).map(move |(&j, &a)| (i, j as usize, a))
        })
    }
}
