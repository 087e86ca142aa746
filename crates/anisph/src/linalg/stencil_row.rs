//! The row accumulator of sparse assembly ([`StencilRow`]): the schemes' rows, which reach
//! neighbours of neighbours, and the AMG's sparse products.

/// Accumulates one row of a sparse matrix: a dense value buffer plus the set of touched
/// columns, so rows reaching neighbours of neighbours are summed without hashing.
///
/// The set is a byte per column (the test of the hot loop), and for the first touch of a
/// column a bit in a bitmap and an entry in a list in the order first touched. A row whose
/// columns came in increasing order (a two-point row) is drained from the list; otherwise,
/// when the touched columns span few enough bitmap words, they come out sorted from a scan of
/// those words, which is cheaper than sorting them (a full-scheme row of the 10⁶-particle 2D
/// lattice: about 70 columns within about 160 words); else (more than 4 words per column) the
/// list is sorted.
#[derive(Debug)]
pub struct StencilRow {
    values: Vec<f64>,
    /// `seen[j] != 0`: column `j` touched in this row.
    seen: Vec<u8>,
    pattern: Pattern,
    /// The drained values, in the order of the sorted columns.
    out: Vec<f64>,
}

/// The touched columns of a [`StencilRow`], recorded at their first touch.
#[derive(Debug)]
struct Pattern {
    /// Bit `j` set: column `j` touched (for the sorted drain).
    bits: Vec<u64>,
    /// The touched columns, in the order first touched (sorted while draining).
    touched: Vec<u32>,
    /// The smallest and largest touched columns.
    low: u32,
    high: u32,
    /// A column was first touched after a larger one (the row needs sorting).
    unsorted: bool,
}

impl Pattern {
    const EMPTY: Pattern = Pattern {
        bits: Vec::new(),
        touched: Vec::new(),
        low: u32::MAX,
        high: 0,
        unsorted: false,
    };

    #[inline(always)]
    fn record(&mut self, j: usize) {
        self.bits[j >> 6] |= 1u64 << (j & 63);
        let j32 = j as u32;
        self.unsorted |= self.high > j32;
        self.high = self.high.max(j32);
        self.low = self.low.min(j32);
        self.touched.push(j32);
    }

    /// Puts the touched list in increasing order and clears the bitmap.
    fn sort(&mut self) {
        let touched = &mut self.touched[..];
        if !self.unsorted {
            for &j in touched.iter() {
                self.bits[j as usize >> 6] = 0;
            }
            return;
        }
        let (w0, w1) = (self.low as usize >> 6, self.high as usize >> 6);
        if w1 - w0 < 4 * touched.len() {
            // most words are empty (a 2D full-scheme row: about 15 of 160): skip them eight
            // at a time, and write the columns back over the list (the same number of them)
            let mut p = 0;
            for (c, chunk) in self.bits[w0..=w1].chunks_mut(8).enumerate() {
                if chunk.iter().fold(0, |a, &b| a | b) == 0 {
                    continue;
                }
                for (w, word) in chunk.iter_mut().enumerate() {
                    let base = ((w0 + 8 * c + w) * 64) as u32;
                    let mut b = std::mem::take(word);
                    while b != 0 {
                        touched[p] = base + b.trailing_zeros();
                        p += 1;
                        b &= b - 1;
                    }
                }
            }
            debug_assert_eq!(p, touched.len());
        } else {
            touched.sort_unstable();
            for &j in touched.iter() {
                self.bits[j as usize >> 6] = 0;
            }
        }
    }

    fn clear(&mut self) {
        self.touched.clear();
        (self.low, self.high, self.unsorted) = (u32::MAX, 0, false);
    }
}

impl StencilRow {
    const EMPTY: StencilRow = StencilRow {
        values: Vec::new(),
        seen: Vec::new(),
        pattern: Pattern::EMPTY,
        out: Vec::new(),
    };

    /// A buffer for rows with `n` columns.
    pub fn new(n: usize) -> Self {
        Self {
            values: vec![0.0; n],
            seen: vec![0; n],
            pattern: Pattern {
                bits: vec![0; n.div_ceil(64)],
                ..Pattern::EMPTY
            },
            ..Self::EMPTY
        }
    }

    /// Runs `f` with this thread's buffer, sized for at least `n` columns. The buffer is
    /// allocated once per thread (and again only for a larger `n`), so parallel assembly does
    /// not zero an `n`-long buffer per task. `f` must leave it drained.
    pub fn with_thread_buffer<T>(n: usize, f: impl FnOnce(&mut StencilRow) -> T) -> T {
        thread_local! {
            static BUFFER: std::cell::RefCell<StencilRow> =
                const { std::cell::RefCell::new(StencilRow::EMPTY) };
        }
        BUFFER.with(|b| {
            let mut b = b.borrow_mut();
            if b.values.len() < n {
                *b = StencilRow::new(n);
            }
            debug_assert!(b.pattern.touched.is_empty(), "stencil buffer not drained");
            f(&mut b)
        })
    }

    /// The buffer's parts, borrowed apart: a loop over them keeps the slices in registers
    /// rather than reloading them from the buffer after every store.
    #[inline(always)]
    fn parts(&mut self) -> (&mut [f64], &mut [u8], &mut Pattern) {
        let values = &mut self.values[..];
        let seen = &mut self.seen[..values.len()];
        (values, seen, &mut self.pattern)
    }

    #[inline(always)]
    fn add_to(values: &mut [f64], seen: &mut [u8], pattern: &mut Pattern, j: usize, v: f64) {
        if seen[j] == 0 {
            seen[j] = 1;
            pattern.record(j);
        }
        values[j] += v;
    }

    /// Adds `v` to column `j`.
    #[inline(always)]
    pub fn add(&mut self, j: usize, v: f64) {
        let (values, seen, pattern) = self.parts();
        Self::add_to(values, seen, pattern, j, v);
    }

    /// Adds $c\cdot g_k$ to column `cols[k]` for every `k` and returns the sum of what it
    /// added: one neighbour row of a gradient, dotted with `c` (the deviatoric part's hot
    /// loop: about 460 of these adds per full-scheme row in 2D). The same bits as
    /// [`StencilRow::add`] in turn. (With the byte test and the parts borrowed apart, an add
    /// that finds its column touched is 19 instructions here, against 28 with the bitmap test
    /// on the whole buffer.)
    #[inline]
    pub fn add_dots<const D: usize>(&mut self, cols: &[u32], g: &[[f64; D]], c: &[f64; D]) -> f64 {
        let (values, seen, pattern) = self.parts();
        let mut sum = 0.0;
        for (&j, g) in cols.iter().zip(g) {
            let w = crate::geometry::dot(c, g);
            Self::add_to(values, seen, pattern, j as usize, w);
            sum += w;
        }
        sum
    }

    /// Moves the row out as sorted `(columns, values)` (appended) and clears the buffer.
    pub fn drain_sorted(&mut self, cols: &mut Vec<u32>, vals: &mut Vec<f64>) {
        self.drain_into(|c, v| {
            cols.extend_from_slice(c);
            vals.extend_from_slice(v);
        })
    }

    /// Calls `f(columns, values)` with the row's entries in increasing column order and
    /// clears the buffer. The caller gets whole slices, so it can copy them at once rather
    /// than push entry by entry.
    pub fn drain_into<T>(&mut self, f: impl FnOnce(&[u32], &[f64]) -> T) -> T {
        self.pattern.sort();
        let (values, seen) = (&mut self.values[..], &mut self.seen[..]);
        self.out.clear();
        self.out.extend(self.pattern.touched.iter().map(|&j| {
            seen[j as usize] = 0;
            std::mem::take(&mut values[j as usize])
        }));
        let r = f(&self.pattern.touched, &self.out);
        self.pattern.clear();
        r
    }
}

#[cfg(test)]
mod tests {
    use super::StencilRow;
    use proptest::prelude::*;
    use std::collections::BTreeMap;

    /// Drains `adds` through `row` and through a sorted map.
    fn check(row: &mut StencilRow, adds: &[(usize, f64)]) {
        let mut want = BTreeMap::new();
        for &(j, v) in adds {
            row.add(j, v);
            *want.entry(j as u32).or_insert(0.0) += v;
        }
        let (mut c, mut v) = (vec![7], vec![7.0]); // drained rows append
        row.drain_sorted(&mut c, &mut v);
        assert_eq!(c[1..], want.keys().copied().collect::<Vec<_>>()[..]);
        assert_eq!(v[1..], want.values().copied().collect::<Vec<_>>()[..]);
        assert!(row.pattern.touched.is_empty() && row.pattern.bits.iter().all(|&b| b == 0));
        assert!(row.seen.iter().all(|&b| b == 0));
        assert!(row.values.iter().all(|&x| x == 0.0));
    }

    /// Adds `adds` as batches of ascending columns through [`StencilRow::add_dots`] (each
    /// batch must return the sum it added, and the row must equal the same adds one by one).
    fn check_dots(row: &mut StencilRow, adds: &[(usize, f64)]) {
        let c = [1.5, -0.25];
        let mut single = Vec::new();
        for batch in adds.chunks(7) {
            let mut b: Vec<(u32, [f64; 2])> = batch
                .iter()
                .map(|&(j, v)| ((5_000 + 40 * (j % 7) + j) as u32, [v, 0.5 - v]))
                .collect();
            b.sort_by_key(|p| p.0);
            b.dedup_by_key(|p| p.0);
            let (cols, g): (Vec<u32>, Vec<[f64; 2]>) = b.into_iter().unzip();
            let mut want = 0.0;
            for (&j, g) in cols.iter().zip(&g) {
                let w = c[0] * g[0] + c[1] * g[1];
                single.push((j as usize, w));
                want += w;
            }
            assert_eq!(row.add_dots(&cols, &g, &c), want);
        }
        let mut by_one = StencilRow::new(row.values.len());
        let (mut c1, mut v1) = (Vec::new(), Vec::new());
        for &(j, w) in &single {
            by_one.add(j, w);
        }
        by_one.drain_sorted(&mut c1, &mut v1);
        let (mut c2, mut v2) = (Vec::new(), Vec::new());
        row.drain_sorted(&mut c2, &mut v2);
        assert_eq!((c1, v1), (c2, v2));
        assert!(row.pattern.touched.is_empty() && row.pattern.bits.iter().all(|&b| b == 0));
        assert!(row.seen.iter().all(|&b| b == 0));
        assert!(row.values.iter().all(|&x| x == 0.0));
    }

    proptest! {
        /// Narrow rows (the bitmap scan), wide rows (the sort), in-order rows (neither), rows of
        /// gradient batches ([`StencilRow::add_dots`]), one buffer for all of them in turn:
        /// each comes out sorted, summed, and the buffer clean.
        #[test]
        fn rows_come_out_sorted_and_summed(
            rows in prop::collection::vec(
                (0usize..4, prop::collection::vec((0usize..200, -1.0f64..1.0), 0..60)),
                1..12,
            )
        ) {
            let n = 20_000;
            let mut row = StencilRow::new(n);
            for (kind, adds) in rows {
                let adds: Vec<(usize, f64)> = match kind {
                    0 => adds.iter().map(|&(j, v)| (5_000 + j, v)).collect(),
                    1 => adds.iter().map(|&(j, v)| (j * 97 % n, v)).collect(),
                    2 => {
                        let mut a: Vec<_> = adds.iter().map(|&(j, v)| (j * 3, v)).collect();
                        a.sort_by_key(|p| p.0);
                        a
                    }
                    _ => {
                        check_dots(&mut row, &adds);
                        continue;
                    }
                };
                check(&mut row, &adds);
            }
        }
    }
}
