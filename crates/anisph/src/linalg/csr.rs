//! Compressed sparse row matrices with `u32` column indices.

use rayon::prelude::*;

/// One block's rows of [`CsrMatrix::par_build_with`], or a free scratch buffer.
struct Block<T> {
    lengths: Vec<usize>,
    extra: Vec<T>,
    cols: Vec<u32>,
    vals: Vec<f64>,
}

impl<T> Default for Block<T> {
    fn default() -> Self {
        Self {
            lengths: Vec::new(),
            extra: Vec::new(),
            cols: Vec::new(),
            vals: Vec::new(),
        }
    }
}

impl<T> Block<T> {
    /// Fills `rows`, checking each row while it is in cache rather than in a pass over the
    /// whole matrix at the end (measured: 4 % of a full-scheme assembly).
    fn build(
        &mut self,
        rows: std::ops::Range<usize>,
        ncols: usize,
        fill: &impl Fn(usize, &mut Vec<u32>, &mut Vec<f64>) -> T,
    ) {
        for i in rows {
            let before = self.cols.len();
            self.extra.push(fill(i, &mut self.cols, &mut self.vals));
            assert_eq!(
                self.cols.len(),
                self.vals.len(),
                "par_build: row {i}: cols/vals length"
            );
            let row = &self.cols[before..];
            check_row(i, row, ncols);
            self.lengths.push(row.len());
        }
    }

    /// Empties the block for reuse, keeping its buffers.
    fn clear(&mut self) {
        self.lengths.clear();
        self.cols.clear();
        self.vals.clear();
    }
}

/// What the blocks share: the unclaimed rest of the final arrays, the blocks waiting for their
/// turn, and what is collected in row order.
struct Out<'a, T> {
    next: usize,
    waiting: std::collections::BTreeMap<usize, Block<T>>,
    free: Vec<Block<T>>,
    row_ptr: Vec<usize>,
    extra: Vec<T>,
    cols: &'a mut [u32],
    vals: &'a mut [f64],
    claimed: usize,
    /// Blocks that did not fit, in order.
    beyond: Vec<Block<T>>,
}

/// A stretch of the final arrays and the block to copy there.
type Claim<'a, T> = (&'a mut [u32], &'a mut [f64], Block<T>);

impl<'a, T> Out<'a, T> {
    /// Hands in block `k`: claims a stretch for it and for every waiting block after it, in
    /// order, and returns the copies to make (outside the lock).
    fn hand_in(&mut self, k: usize, b: Block<T>) -> Vec<Claim<'a, T>> {
        let mut copies = Vec::new();
        self.waiting.insert(k, b);
        while let Some(mut b) = self.waiting.remove(&self.next) {
            self.next += 1;
            extend_row_ptr(&mut self.row_ptr, &b.lengths);
            self.extra.append(&mut b.extra);
            let n = b.cols.len();
            if self.beyond.is_empty() && n <= self.cols.len() {
                let (c, rest) = std::mem::take(&mut self.cols).split_at_mut(n);
                self.cols = rest;
                let (v, rest) = std::mem::take(&mut self.vals).split_at_mut(n);
                self.vals = rest;
                self.claimed += n;
                copies.push((c, v, b));
            } else {
                self.beyond.push(b);
            }
        }
        copies
    }
}

/// The non-zeros that 64 sample rows predict, plus 10 %; computed on the pool's threads,
/// whose row buffers exist anyway (not the caller's).
fn predicted_nnz<T>(
    nrows: usize,
    fill: &(impl Fn(usize, &mut Vec<u32>, &mut Vec<f64>) -> T + Sync),
) -> usize {
    let sampled: usize = (0..64)
        .into_par_iter()
        .map(|k| {
            let (mut c, mut v) = (Vec::new(), Vec::new());
            fill(k * nrows / 64, &mut c, &mut v);
            c.len()
        })
        .sum();
    (sampled as f64 / 64.0 * nrows as f64 * 1.1) as usize + 64
}

/// Appends the row ends for rows of `lengths` entries after the last one in `row_ptr`.
fn extend_row_ptr(row_ptr: &mut Vec<usize>, lengths: &[usize]) {
    let mut end = row_ptr[row_ptr.len() - 1];
    row_ptr.extend(lengths.iter().map(|&l| {
        end += l;
        end
    }));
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

/// What is wrong with the columns of a row, if anything: not strictly increasing, or not all
/// below `ncols`.
fn row_fault(cols: &[u32], ncols: usize) -> Option<&'static str> {
    if !cols.windows(2).all(|w| w[0] < w[1]) {
        Some(" not strictly sorted")
    } else if cols.last().is_some_and(|&j| j as usize >= ncols) {
        Some(": column out of range")
    } else {
        None
    }
}

/// Panics, naming row `r`, if its columns have a [`row_fault`].
fn check_row(r: usize, cols: &[u32], ncols: usize) {
    if let Some(fault) = row_fault(cols, ncols) {
        panic!("row {r}{fault}");
    }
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
        let a = Self::from_checked_rows(nrows, ncols, row_ptr, cols, vals);
        a.check_rows();
        a
    }

    /// [`CsrMatrix::from_parts`] for rows already checked one by one (sorted, in range).
    fn from_checked_rows(
        nrows: usize,
        ncols: usize,
        row_ptr: Vec<usize>,
        cols: Vec<u32>,
        vals: Vec<f64>,
    ) -> Self {
        assert_eq!(row_ptr.len(), nrows + 1, "row_ptr length");
        assert_eq!(cols.len(), vals.len(), "cols/vals length");
        assert_eq!(*row_ptr.last().unwrap_or(&0), cols.len(), "row_ptr end");
        Self {
            nrows,
            ncols,
            row_ptr,
            cols,
            vals,
        }
    }

    /// Panics unless every row's pointers ascend and its columns are strictly sorted and in
    /// range.
    fn check_rows(&self) {
        let (nrows, ncols, row_ptr, cols) = (self.nrows, self.ncols, &self.row_ptr, &self.cols);
        // parallel: at 10^7 rows a serial check costs as much as building a two-point row set
        if let Some(r) = (0..nrows).into_par_iter().find_first(|&r| {
            let (a, b) = (row_ptr[r], row_ptr[r + 1]);
            a > b || b > cols.len() || row_fault(&cols[a..b], ncols).is_some()
        }) {
            let (a, b) = (row_ptr[r], row_ptr[r + 1]);
            assert!(a <= b && b <= cols.len(), "row {r}: row_ptr not ascending");
            check_row(r, &cols[a..b], ncols);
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
    /// Rows are built in blocks of at least 2048 rows and at most 64 blocks, which the threads
    /// take in order. Each block is written into a scratch buffer, reused from block to block
    /// so that its pages are already mapped. The final arrays are allocated once, at the
    /// number of non-zeros that 64 sample rows predict plus 10 % (zeroed pages, mapped lazily).
    /// As soon as every block before it is in, a block claims the next stretch of them under a
    /// lock and copies itself there outside the lock, in parallel with the other threads. So
    /// every entry is copied once, the final arrays are the only fresh memory, and their pages
    /// are mapped by two threads, each stretch in one call just before its copy
    /// (`MADV_POPULATE_WRITE`, `memory.rs`). (First touches of fresh pages cost as
    /// much as the arithmetic of a two-point assembly on these machines, and inside `anisph
    /// bench` a second copy of every block into fresh arrays measured 4× slower than alone.)
    /// Blocks beyond the prediction are appended at the end. The peak memory is the matrix and
    /// a few blocks.
    ///
    /// # Panics
    /// As [`CsrMatrix::from_parts`].
    pub fn par_build_with<T: Send>(
        nrows: usize,
        ncols: usize,
        fill: impl Fn(usize, &mut Vec<u32>, &mut Vec<f64>) -> T + Sync,
    ) -> (Self, Vec<T>) {
        Self::par_build_sized(nrows, ncols, None, fill)
    }

    /// [`CsrMatrix::par_build_with`] with the final arrays sized for `nnz` non-zeros instead of
    /// the sampled prediction (tests: a prediction that falls short).
    fn par_build_sized<T: Send>(
        nrows: usize,
        ncols: usize,
        nnz: Option<usize>,
        fill: impl Fn(usize, &mut Vec<u32>, &mut Vec<f64>) -> T + Sync,
    ) -> (Self, Vec<T>) {
        let block = (nrows / 64).max(2048);
        let nblocks = nrows.div_ceil(block);
        let rows_of = |k: usize| k * block..((k + 1) * block).min(nrows);
        let mut row_ptr = Vec::with_capacity(nrows + 1);
        row_ptr.push(0);
        if nblocks <= 1 {
            // one block: its buffers are the final arrays
            let mut b = Block::default();
            b.build(rows_of(0), ncols, &fill);
            extend_row_ptr(&mut row_ptr, &b.lengths);
            return (
                Self::from_checked_rows(nrows, ncols, row_ptr, b.cols, b.vals),
                b.extra,
            );
        }
        let predicted = nnz.unwrap_or_else(|| predicted_nnz(nrows, &fill));
        let (mut cols, mut vals) = (vec![0u32; predicted], vec![0.0f64; predicted]);
        let out = std::sync::Mutex::new(Out {
            next: 0,
            waiting: Default::default(),
            free: Vec::new(),
            row_ptr,
            extra: Vec::with_capacity(nrows),
            cols: &mut cols,
            vals: &mut vals,
            claimed: 0,
            beyond: Vec::new(),
        });
        let lock = || out.lock().unwrap_or_else(|e| e.into_inner());
        let taken = std::sync::atomic::AtomicUsize::new(0);
        let work = || loop {
            let k = taken.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            if k >= nblocks {
                break;
            }
            let mut b = lock().free.pop().unwrap_or_default();
            b.build(rows_of(k), ncols, &fill);
            let copies = lock().hand_in(k, b);
            for (c, v, mut b) in copies {
                crate::memory::populate(c);
                crate::memory::populate(v);
                c.copy_from_slice(&b.cols);
                v.copy_from_slice(&b.vals);
                b.clear();
                lock().free.push(b);
            }
        };
        rayon::scope(|s| {
            for _ in 0..rayon::current_num_threads().min(nblocks) {
                s.spawn(|_| work());
            }
        });
        let Out {
            row_ptr,
            extra,
            claimed,
            beyond,
            ..
        } = out.into_inner().unwrap_or_else(|e| e.into_inner());
        cols.truncate(claimed);
        vals.truncate(claimed);
        for b in beyond {
            cols.extend_from_slice(&b.cols);
            vals.extend_from_slice(&b.vals);
        }
        cols.shrink_to_fit();
        vals.shrink_to_fit();
        (
            Self::from_checked_rows(nrows, ncols, row_ptr, cols, vals),
            extra,
        )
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

    /// The bytes one product $y = Ax$ moves at least: values (f64) and column indices (u32)
    /// once, and per row its pointer, $x_i$ and $y_i$ (the numerator of a bandwidth bound).
    pub fn product_bytes(&self) -> f64 {
        (self.nnz() * (8 + 4) + self.nrows * (8 + 8 + 8)) as f64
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

    /// Row `i`, after hinting the CPU to fetch the entries [`AHEAD`](super::prefetch::AHEAD)
    /// places further on: for loops that stream the rows in order (either direction).
    #[inline(always)]
    pub(crate) fn row_streamed(&self, i: usize, backward: bool) -> (&[u32], &[f64]) {
        use super::prefetch::{prefetch, AHEAD};
        let (s, e) = (self.row_ptr[i], self.row_ptr[i + 1]);
        let (from, to) = if backward {
            (s.saturating_sub(AHEAD), e.saturating_sub(AHEAD))
        } else {
            (s + AHEAD, e + AHEAD)
        };
        prefetch(&self.vals, from, to);
        prefetch(&self.cols, from, to);
        (&self.cols[s..e], &self.vals[s..e])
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
        self.rows_into(x, y, |_, _, ax| ax);
    }

    /// $y \mathrel{+}= Ax$ (the prolongation of a multigrid correction), as
    /// [`CsrMatrix::mul_vec_into`].
    ///
    /// # Panics
    /// If the lengths do not match.
    pub fn mul_add_into(&self, x: &[f64], y: &mut [f64]) {
        self.rows_into(x, y, |_, y, ax| y + ax);
    }

    /// $r = b - Ax$ in one pass, as [`CsrMatrix::mul_vec_into`].
    ///
    /// # Panics
    /// If the lengths do not match.
    pub fn residual_into(&self, x: &[f64], b: &[f64], r: &mut [f64]) {
        assert_eq!(b.len(), self.nrows, "residual: length of b");
        self.rows_into(x, r, |i, _, ax| b[i] - ax);
    }

    /// `y[i] = f(i, y[i], (A x)_i)` for every row, parallel over blocks of rows.
    #[inline(always)]
    fn rows_into(&self, x: &[f64], y: &mut [f64], f: impl Fn(usize, f64, f64) -> f64 + Sync) {
        assert_eq!(x.len(), self.ncols, "mul_vec: length of x");
        assert_eq!(y.len(), self.nrows, "mul_vec: length of y");
        const BLOCK: usize = 512;
        y.par_chunks_mut(BLOCK).enumerate().for_each(|(b, yb)| {
            for (k, yi) in yb.iter_mut().enumerate() {
                let i = b * BLOCK + k;
                let (c, v) = self.row_streamed(i, false);
                *yi = f(i, *yi, row_dot(c, v, x));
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

/// $\sum_k v_k x_{c_k}$ with four accumulators in a fixed order: the rows are 20–70 long, and
/// one accumulator would make the add latency, not memory, the limit.
#[inline(always)]
fn row_dot(c: &[u32], v: &[f64], x: &[f64]) -> f64 {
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
    (acc[0] + acc[1]) + (acc[2] + acc[3])
}

#[cfg(test)]
mod tests {
    use super::CsrMatrix;

    /// Row `i`: a few columns after `i`, more of them further down (so the final arrays
    /// outgrow the density of the first blocks), none every seventh row; the extra value is
    /// `i`.
    fn row(i: usize, cols: &mut Vec<u32>, vals: &mut Vec<f64>) -> usize {
        if i == 0 {
            // the first block finishes last: later blocks wait for their turn
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        let len = if i % 7 == 3 { 0 } else { 1 + i / 3000 + i % 5 };
        for k in 0..len {
            cols.push((i + 3 * k) as u32);
            vals.push(i as f64 + 0.25 * k as f64);
        }
        i
    }

    #[test]
    fn par_build_equals_sequential_rows_for_any_thread_count() {
        let n = 40_000; // 19 blocks of 2048 rows
        let want = CsrMatrix::from_rows(
            (0..n)
                .map(|i| {
                    let (mut c, mut v) = (Vec::new(), Vec::new());
                    row(i, &mut c, &mut v);
                    (c, v)
                })
                .collect(),
            n + 64,
        );
        for threads in [1, 2, 5] {
            let (got, extra) = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| CsrMatrix::par_build_with(n, n + 64, row));
            assert_eq!(got, want, "{threads} threads");
            assert_eq!(extra, (0..n).collect::<Vec<_>>(), "{threads} threads");
        }
        for nnz in [0, 1000, want.nnz() / 2] {
            let (got, extra) = rayon::ThreadPoolBuilder::new()
                .num_threads(3)
                .build()
                .unwrap()
                .install(|| CsrMatrix::par_build_sized(n, n + 64, Some(nnz), row));
            assert_eq!(got, want, "final arrays sized for {nnz}");
            assert_eq!(extra, (0..n).collect::<Vec<_>>());
        }
        let (empty, none) = CsrMatrix::par_build_with(0, 3, row);
        assert_eq!((empty.nrows(), empty.nnz(), none.len()), (0, 0, 0));
    }

    /// `par_build` (which checks each row as it is built, not in a pass at the end) rejects a
    /// bad row with the messages of `from_parts`, in the single-block and the many-block
    /// paths.
    #[test]
    fn par_build_rejects_unsorted_rows_and_columns_out_of_range() {
        let message = |n: usize, bad: usize, cols: &'static [u32]| {
            let e = std::panic::catch_unwind(|| {
                CsrMatrix::par_build(n, 100, |i, c, v| {
                    let row: &[u32] = if i == bad { cols } else { &[1, 2] };
                    c.extend_from_slice(row);
                    v.extend(row.iter().map(|_| 1.0));
                })
            })
            .expect_err("a bad row must panic");
            e.downcast_ref::<String>().cloned().unwrap_or_default()
        };
        for n in [10, 40_000] {
            let bad = n - 3;
            assert_eq!(
                message(n, bad, &[5, 5]),
                format!("row {bad} not strictly sorted")
            );
            assert_eq!(
                message(n, bad, &[7, 3]),
                format!("row {bad} not strictly sorted")
            );
            assert_eq!(
                message(n, bad, &[3, 100]),
                format!("row {bad}: column out of range")
            );
        }
        let e = std::panic::catch_unwind(|| {
            CsrMatrix::from_parts(2, 4, vec![0, 2, 3], vec![1, 0, 3], vec![1.0; 3])
        })
        .expect_err("unsorted");
        assert_eq!(
            e.downcast_ref::<String>().unwrap(),
            "row 0 not strictly sorted"
        );
    }

    #[test]
    fn streamed_rows_and_spmv_read_the_matrix_as_stored() {
        let n = 3000;
        let (a, _) = CsrMatrix::par_build_with(n, n + 64, row);
        for i in [0, 1, 2, n / 2, n - 2, n - 1] {
            for backward in [false, true] {
                assert_eq!(a.row_streamed(i, backward), a.row(i), "row {i}");
            }
        }
        let x: Vec<f64> = (0..n + 64).map(|j| 1.0 + (j % 7) as f64 / 8.0).collect();
        let mut want = vec![0.0; n];
        for (i, j, v) in a.triplets() {
            want[i] += v * x[j];
        }
        for (i, (y, w)) in a.mul_vec(&x).iter().zip(&want).enumerate() {
            assert!(
                (y - w).abs() <= 1e-12 * w.abs().max(1.0),
                "row {i}: {y} vs {w}"
            );
        }
    }
}
