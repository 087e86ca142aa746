//! Compressed sparse row matrices with `u32` column indices.

use rayon::prelude::*;

/// The pieces joined in order, copied in parallel into a zeroed allocation (mapped lazily, so
/// its pages are first touched by the copying threads, not by one).
pub(crate) fn par_concat<T: Copy + Default + Send + Sync>(pieces: &[&[T]]) -> Vec<T> {
    let mut out = vec![T::default(); pieces.iter().map(|p| p.len()).sum()];
    let mut targets = Vec::with_capacity(pieces.len());
    let mut rest = out.as_mut_slice();
    for p in pieces {
        let (head, tail) = rest.split_at_mut(p.len());
        targets.push(head);
        rest = tail;
    }
    targets
        .into_par_iter()
        .zip(pieces)
        .for_each(|(dst, src)| dst.copy_from_slice(src));
    out
}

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
        // parallel: at 10^7 rows a serial check costs as much as building a two-point row set
        if let Some(r) = (0..nrows).into_par_iter().find_first(|&r| {
            let (a, b) = (row_ptr[r], row_ptr[r + 1]);
            a > b
                || b > cols.len()
                || !cols[a..b].windows(2).all(|w| w[0] < w[1])
                || !cols[a..b].iter().all(|&j| (j as usize) < ncols)
        }) {
            let (a, b) = (row_ptr[r], row_ptr[r + 1]);
            assert!(a <= b && b <= cols.len(), "row {r}: row_ptr not ascending");
            assert!(
                cols[a..b].windows(2).all(|w| w[0] < w[1]),
                "row {r} not strictly sorted"
            );
            panic!("row {r}: column out of range");
        }
        Self {
            nrows,
            ncols,
            row_ptr,
            cols,
            vals,
        }
    }

    /// Builds `nrows` rows in parallel: `fill(i, cols, vals)` appends row `i` (sorted) to the
    /// block's flat buffers. The same bits for any thread count. See
    /// [`CsrMatrix::par_build_with`].
    ///
    /// # Panics
    /// As [`CsrMatrix::from_parts`].
    pub fn par_build(
        nrows: usize,
        ncols: usize,
        fill: impl Fn(usize, &mut Vec<u32>, &mut Vec<f64>) + Sync,
    ) -> Self {
        Self::par_build_with(nrows, ncols, fill).0
    }

    /// [`CsrMatrix::par_build`] where `fill` also returns a value per row (a right-hand-side
    /// entry, say), collected in row order.
    ///
    /// Rows are built in blocks of at least 2048 rows and at most 64 blocks. Each block is
    /// written into scratch buffers (one pair per concurrent block, reused from block to block
    /// so that their pages are already mapped, freed at the end) and copied out at its exact
    /// length; then the blocks are copied in parallel into the final arrays, which start as
    /// fresh zeroed pages. New memory is thus first touched by two threads, not one, and no
    /// buffer grows by reallocation (first touches of fresh pages cost as much as the
    /// arithmetic of a two-point assembly on these machines). Blocks at 10⁷ rows are large
    /// enough (over glibc's 32 MB mmap ceiling) to go back to the system when freed (smaller
    /// ones stayed resident beside the final matrix and doubled the peak memory).
    ///
    /// # Panics
    /// As [`CsrMatrix::from_parts`].
    pub fn par_build_with<T: Send>(
        nrows: usize,
        ncols: usize,
        fill: impl Fn(usize, &mut Vec<u32>, &mut Vec<f64>) -> T + Sync,
    ) -> (Self, Vec<T>) {
        struct Block<T> {
            lengths: Vec<usize>,
            extra: Vec<T>,
            cols: Vec<u32>,
            vals: Vec<f64>,
        }
        let build = |b0: usize, b1: usize, c: &mut Vec<u32>, v: &mut Vec<f64>| {
            let mut lengths = Vec::with_capacity(b1 - b0);
            let mut extra = Vec::with_capacity(b1 - b0);
            for i in b0..b1 {
                let before = c.len();
                extra.push(fill(i, c, v));
                assert_eq!(c.len(), v.len(), "par_build: row {i}: cols/vals length");
                lengths.push(c.len() - before);
            }
            let block = Block {
                lengths,
                extra,
                cols: c.as_slice().to_vec(),
                vals: v.as_slice().to_vec(),
            };
            c.clear();
            v.clear();
            block
        };
        let block = (nrows / 64).max(2048);
        let starts: Vec<usize> = (0..nrows).step_by(block).collect();
        let scratch: std::sync::Mutex<Vec<(Vec<u32>, Vec<f64>)>> = Default::default();
        let blocks: Vec<Block<T>> = starts
            .par_iter()
            .map(|&b0| {
                let b1 = (b0 + block).min(nrows);
                // a free scratch pair, or a new one: at most one per concurrent block
                let taken = scratch.lock().map(|mut s| s.pop()).unwrap_or(None);
                let (mut c, mut v) = taken.unwrap_or_default();
                let out = build(b0, b1, &mut c, &mut v);
                if let Ok(mut s) = scratch.lock() {
                    s.push((c, v));
                }
                out
            })
            .collect();
        drop(scratch);
        let mut row_ptr = Vec::with_capacity(nrows + 1);
        row_ptr.push(0);
        let mut extra = Vec::with_capacity(nrows);
        for b in &blocks {
            for &l in &b.lengths {
                row_ptr.push(row_ptr[row_ptr.len() - 1] + l);
            }
        }
        let cols = par_concat(&blocks.iter().map(|b| &b.cols[..]).collect::<Vec<_>>());
        let vals = par_concat(&blocks.iter().map(|b| &b.vals[..]).collect::<Vec<_>>());
        for b in blocks {
            extra.extend(b.extra);
        }
        (Self::from_parts(nrows, ncols, row_ptr, cols, vals), extra)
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
        let mut y = vec![0.0; self.nrows];
        self.mul_vec_into(x, &mut y);
        y
    }

    /// $y = Ax$ into `y`. Parallel over blocks of rows; each row is summed with four
    /// accumulators (the rows are 20–70 long, and one accumulator would make the add latency,
    /// not memory, the limit), in a fixed order, so the result does not depend on the threads.
    ///
    /// # Panics
    /// If the lengths do not match.
    pub fn mul_vec_into(&self, x: &[f64], y: &mut [f64]) {
        assert_eq!(x.len(), self.ncols, "mul_vec: length of x");
        assert_eq!(y.len(), self.nrows, "mul_vec: length of y");
        const BLOCK: usize = 512;
        y.par_chunks_mut(BLOCK).enumerate().for_each(|(b, yb)| {
            for (k, yi) in yb.iter_mut().enumerate() {
                let (c, v) = self.row(b * BLOCK + k);
                let mut acc = [0.0; 4];
                let (c4, v4) = (c.chunks_exact(4), v.chunks_exact(4));
                let (cr, vr) = (c4.remainder(), v4.remainder());
                for (cc, vv) in c4.zip(v4) {
                    acc[0] += vv[0] * x[cc[0] as usize];
                    acc[1] += vv[1] * x[cc[1] as usize];
                    acc[2] += vv[2] * x[cc[2] as usize];
                    acc[3] += vv[3] * x[cc[3] as usize];
                }
                for (&j, &a) in cr.iter().zip(vr) {
                    acc[0] += a * x[j as usize];
                }
                *yi = (acc[0] + acc[1]) + (acc[2] + acc[3]);
            }
        });
    }

    /// The entries as `(row, col, value)` triplets, row-major.
    pub fn triplets(&self) -> impl Iterator<Item = (usize, usize, f64)> + '_ {
        (0..self.nrows).flat_map(move |i| {
            let (c, v) = self.row(i);
            c.iter().zip(v).map(move |(&j, &a)| (i, j as usize, a))
        })
    }
}
