//! The innermost work of the cell-list search: test one point's runs of candidates and keep
//! the indices within the radius, then sort the row.
//!
//! Three versions that return the same rows, bit for bit, chosen at run time ([`Scan::detect`]):
//! - AVX-512 (`avx512f` + `avx512vl`): eight candidates per instruction, the hits packed with
//!   `vpcompressd`; rows of up to 128 entries sorted by rank (16 compares at a time);
//! - AVX2: four candidates per instruction, the hits packed with `pshufb` from a table of the
//!   16 masks; rows of up to 128 entries sorted by rank (8 compares at a time, on entries
//!   offset by 2³¹ since AVX2 compares signed integers);
//! - scalar, and `sort_unstable`: any target. Its loop is bound by its instruction count
//!   (about 20 per candidate).
//!
//! `cell_grid` alone on the bench's 10⁶ clouds (medians of 5, alternating three times; the
//! environment variable `ANISPH_SCAN=scalar|avx2` caps the choice): 3D 0.41–0.46 s with
//! AVX-512, 0.47–0.50 s with AVX2, 0.69–0.74 s scalar; 2D 0.117–0.129 s, 0.117–0.120 s and
//! 0.131–0.148 s. All compute the squared distance as `((0 + t₀²) + t₁²) + t₂²` with separate
//! multiplies and adds (no fused multiply-add), so a pair on the edge of the ball is decided
//! the same way by all.
//!
//! One of the three places in the library with `unsafe` (a measured hot path; the others
//! are `linalg/prefetch.rs` and `memory.rs`): the vector loads and stores take raw pointers. Every block says why it is sound.
#![allow(unsafe_code)]

/// Which candidate loop to run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Scan {
    /// Plain Rust, any target.
    Scalar,
    /// AVX2; only constructed by [`Scan::available`] when the CPU has it.
    #[cfg(target_arch = "x86_64")]
    Avx2,
    /// AVX-512F/VL; only constructed by [`Scan::available`] when the CPU has it.
    #[cfg(target_arch = "x86_64")]
    Avx512,
}

/// One point's candidates: runs of entries of the cell-ordered arrays, tested against the point.
#[derive(Clone, Copy)]
pub(crate) struct Candidates<'a, const D: usize> {
    /// The entries' coordinates, one array per axis.
    pub coords: [&'a [f64]; D],
    /// The entries' point indices.
    pub js: &'a [u32],
    /// The runs of entries to test.
    pub runs: &'a [std::ops::Range<usize>],
    /// The point.
    pub p: &'a [f64; D],
    /// The squared radius (a neighbour is strictly inside).
    pub r2: f64,
    /// The point's own index, never a neighbour.
    pub own: u32,
}

impl Scan {
    /// The values `ANISPH_SCAN` takes, slowest version first.
    pub(crate) const NAMES: [&'static str; 3] = ["scalar", "avx2", "avx512"];

    /// The version's name, as `ANISPH_SCAN` spells it.
    pub(crate) fn name(self) -> &'static str {
        Self::NAMES[self.rank()]
    }

    /// The version's place in [`Scan::NAMES`].
    fn rank(self) -> usize {
        match self {
            Scan::Scalar => 0,
            #[cfg(target_arch = "x86_64")]
            Scan::Avx2 => 1,
            #[cfg(target_arch = "x86_64")]
            Scan::Avx512 => 2,
        }
    }

    /// The environment variable `ANISPH_SCAN`: `Ok(None)` unset or empty, `Ok(Some(rank))` a
    /// version's name, `Err(value)` anything else (a value that is not UTF-8 shown lossily).
    pub(crate) fn cap() -> Result<Option<usize>, String> {
        let Some(value) = std::env::var_os("ANISPH_SCAN") else {
            return Ok(None);
        };
        match value.to_str() {
            Some("") => Ok(None),
            Some(v) => Self::NAMES
                .iter()
                .position(|n| *n == v)
                .map(Some)
                .ok_or_else(|| v.to_string()),
            None => Err(value.to_string_lossy().into_owned()),
        }
    }

    /// The fastest loop this CPU runs, at most the one the environment variable `ANISPH_SCAN`
    /// names (`scalar`, `avx2` or `avx512`; to compare, or to rule the vector code out). A
    /// value that names no version caps nothing here; [`crate::neighbours::check_environment`]
    /// reports it (the CLI does so before any work).
    pub(crate) fn detect() -> Self {
        let cap = Self::cap().ok().flatten();
        Self::available()
            .into_iter()
            .rev()
            .find(|s| cap.is_none_or(|c| s.rank() <= c))
            .unwrap_or(Scan::Scalar)
    }

    /// The loops this CPU runs, slowest first.
    pub(crate) fn available() -> Vec<Self> {
        #[allow(unused_mut)]
        let mut all = vec![Scan::Scalar];
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::is_x86_feature_detected as has;
            if has!("avx2") && has!("popcnt") {
                all.push(Scan::Avx2);
            }
            if has!("avx512f") && has!("avx512vl") && has!("popcnt") {
                all.push(Scan::Avx512);
            }
        }
        all
    }

    /// Slack that `dst` needs past `pos + candidates` (the vector loops store four or eight
    /// lanes at a time, of which only the hits are kept).
    pub(crate) const SLACK: usize = 8;

    /// For each range `r` of `q.runs` in turn, writes into `dst[pos..]` the indices `js[c]`
    /// (`c` in `r`, in order) of the candidates at `coords[k][c]` with squared distance to `p`
    /// below `r2`, skipping `js[c] == own`, and returns the new end. `dst` past the end may be
    /// overwritten up to `pos + (candidates) + SLACK`.
    ///
    /// # Panics
    /// If `dst` is shorter than `pos + (candidates) + SLACK`, or a range is outside `js` or a
    /// coordinate array.
    #[inline]
    pub(crate) fn point<const D: usize>(
        self,
        q: Candidates<'_, D>,
        dst: &mut [u32],
        pos: usize,
    ) -> usize {
        let Candidates {
            coords, js, runs, ..
        } = q;
        let total: usize = runs.iter().map(|r| r.len()).sum();
        assert!(
            dst.len() >= pos + total + Self::SLACK,
            "scan: dst too short"
        );
        let n = coords.iter().map(|c| c.len()).fold(js.len(), usize::min);
        assert!(
            runs.iter().all(|r| r.start <= r.end && r.end <= n),
            "scan: range outside"
        );
        match self {
            Scan::Scalar => scalar(q, dst, pos),
            // SAFETY: `Avx512` is only built by `available` after checking the features; the
            // lengths were checked above.
            #[cfg(target_arch = "x86_64")]
            Scan::Avx512 => unsafe { avx512(q, dst, pos) },
            // SAFETY: `Avx2` is only built by `available` after checking the features; the
            // lengths were checked above.
            #[cfg(target_arch = "x86_64")]
            Scan::Avx2 => unsafe { avx2(q, dst, pos) },
        }
    }
}

impl Scan {
    /// Sorts one row of distinct indices (a neighbour row: every candidate occurs once).
    ///
    /// The vector version ranks rows of up to 128 entries: each entry's place is the count of
    /// entries below it, taken 16 at a time with one compare and one masked add, which needs
    /// no branches. On the 3D 10⁶ rows (~77 entries) it took about 2.5× fewer perf samples
    /// than `sort_unstable`. Longer rows, and the scalar version, use `sort_unstable`.
    #[inline]
    pub(crate) fn sort(self, row: &mut [u32]) {
        match self {
            #[cfg(target_arch = "x86_64")]
            Scan::Avx512 if row.len() <= 128 => {
                // SAFETY: `Avx512` is only built by `available` after checking the features.
                unsafe { rank_sort_avx512(row) }
            }
            #[cfg(target_arch = "x86_64")]
            Scan::Avx2 if row.len() <= 128 => {
                // SAFETY: `Avx2` is only built by `available` after checking the features.
                unsafe { rank_sort_avx2(row) }
            }
            _ => row.sort_unstable(),
        }
        debug_assert!(
            row.windows(2).all(|w| w[0] < w[1]),
            "sort: entries not distinct"
        );
    }
}

/// `$f::<B>($row)` with the fewest registers `B` that hold the row (at most 128 entries),
/// `$per` registers for every 16 entries.
#[cfg(target_arch = "x86_64")]
macro_rules! by_sixteen {
    ($f:ident, $row:expr, $per:literal) => {
        match $row.len().div_ceil(16) {
            0 | 1 => $f::<$per>($row),
            2 => $f::<{ 2 * $per }>($row),
            3 => $f::<{ 3 * $per }>($row),
            4 => $f::<{ 4 * $per }>($row),
            5 => $f::<{ 5 * $per }>($row),
            6 => $f::<{ 6 * $per }>($row),
            7 => $f::<{ 7 * $per }>($row),
            _ => $f::<{ 8 * $per }>($row),
        }
    };
}

/// # Safety
/// The CPU must have `avx512f`; `row.len() <= 128` and its entries distinct.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn rank_sort_avx512(row: &mut [u32]) {
    by_sixteen!(rank_sort_blocks, row, 1)
}

/// Rank sort of `row` (at most `16 * B` distinct entries) held in `B` registers.
///
/// # Safety
/// The CPU must have `avx512f`; `row.len() <= 16 * B` and its entries distinct.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
#[inline]
unsafe fn rank_sort_blocks<const B: usize>(row: &mut [u32]) {
    use std::arch::x86_64::*;
    let n = row.len();
    debug_assert!(n <= 16 * B);
    let lanes = |k: usize| -> __mmask16 {
        let left = n.saturating_sub(16 * k);
        if left >= 16 {
            0xffff
        } else {
            (1u16 << left) - 1
        }
    };
    let v: [__m512i; B] = std::array::from_fn(|k| {
        // SAFETY: the masked load reads only the lanes inside `row` (fault suppression for
        // the others, which stay zero and are never stored).
        unsafe { _mm512_maskz_loadu_epi32(lanes(k), row.as_ptr().add(16 * k).cast::<i32>()) }
    });
    let mut rank = [_mm512_setzero_si512(); B];
    let one = _mm512_set1_epi32(1);
    for &y in row.iter() {
        let y = _mm512_set1_epi32(y as i32);
        for k in 0..B {
            let below = _mm512_cmplt_epu32_mask(y, v[k]);
            rank[k] = _mm512_mask_add_epi32(rank[k], below, rank[k], one);
        }
    }
    // the ranks are a permutation of 0..n (distinct entries): scatter each entry to its place
    let mut sorted = [0u32; 128];
    for k in 0..B {
        // SAFETY: every rank of a live lane is below n <= 128, inside `sorted`.
        unsafe {
            _mm512_mask_i32scatter_epi32::<4>(
                sorted.as_mut_ptr().cast::<i32>(),
                lanes(k),
                rank[k],
                v[k],
            )
        };
    }
    row.copy_from_slice(&sorted[..n]);
}

/// # Safety
/// The CPU must have `avx2`; `row.len() <= 128` and its entries distinct.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn rank_sort_avx2(row: &mut [u32]) {
    by_sixteen!(rank_sort_blocks_avx2, row, 2)
}

/// [`rank_sort_blocks`] with AVX2: `B` registers of 8 entries. AVX2 compares signed
/// integers only, so both sides are offset by 2³¹ first; the ranks are stored and the entries
/// placed by scalar stores (no scatter).
///
/// # Safety
/// The CPU must have `avx2`; `row.len() <= 8 * B <= 128` and its entries distinct.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn rank_sort_blocks_avx2<const B: usize>(row: &mut [u32]) {
    use std::arch::x86_64::*;
    let n = row.len();
    debug_assert!(n <= 8 * B && B <= 16);
    let bias = _mm256_set1_epi32(i32::MIN);
    let v: [__m256i; B] = std::array::from_fn(|k| {
        let x = if 8 * k + 8 <= n {
            // SAFETY: reads row[8k..8k + 8], inside.
            unsafe { _mm256_loadu_si256(row.as_ptr().add(8 * k).cast::<__m256i>()) }
        } else {
            let mut part = [0u32; 8];
            let live = n.saturating_sub(8 * k);
            if live > 0 {
                part[..live].copy_from_slice(&row[8 * k..n]);
            }
            // SAFETY: reads the 8 entries of `part`.
            unsafe { _mm256_loadu_si256(part.as_ptr().cast::<__m256i>()) }
        };
        _mm256_xor_si256(x, bias)
    });
    let mut rank = [_mm256_setzero_si256(); B];
    for &y in row.iter() {
        let y = _mm256_set1_epi32((y ^ 0x8000_0000) as i32);
        for k in 0..B {
            // lanes above y are all ones (-1): subtracting counts y below them
            rank[k] = _mm256_sub_epi32(rank[k], _mm256_cmpgt_epi32(v[k], y));
        }
    }
    // the ranks of the live lanes are a permutation of 0..n (distinct entries); every entry is
    // in `v`, so the row can be written over
    for k in 0..B.min(n.div_ceil(8)) {
        let (mut x, mut r) = ([0u32; 8], [0u32; 8]);
        // SAFETY: writes the 8 entries of `x` and of `r`.
        unsafe {
            _mm256_storeu_si256(
                x.as_mut_ptr().cast::<__m256i>(),
                _mm256_xor_si256(v[k], bias),
            );
            _mm256_storeu_si256(r.as_mut_ptr().cast::<__m256i>(), rank[k]);
        }
        for l in 0..(n - 8 * k).min(8) {
            row[r[l] as usize] = x[l];
        }
    }
}

/// Branch-free compaction: every candidate is written, the count advances only for a
/// neighbour (about half of them are not: no branch to mispredict).
#[inline]
fn scalar<const D: usize>(q: Candidates<'_, D>, dst: &mut [u32], mut pos: usize) -> usize {
    for r in q.runs {
        for c in r.clone() {
            let mut d2 = 0.0;
            for k in 0..D {
                let t = q.coords[k][c] - q.p[k];
                d2 += t * t;
            }
            let j = q.js[c];
            dst[pos] = j;
            pos += usize::from((d2 < q.r2) & (j != q.own));
        }
    }
    pos
}

/// # Safety
/// The CPU must have `avx512f`, `avx512vl` and `popcnt`; `dst.len() >= pos + (candidates) +
/// Scan::SLACK` and every range inside `js` and every `coords[k]`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512vl,popcnt")]
unsafe fn avx512<const D: usize>(q: Candidates<'_, D>, dst: &mut [u32], mut pos: usize) -> usize {
    use std::arch::x86_64::*;
    let pv: [__m512d; D] = std::array::from_fn(|k| _mm512_set1_pd(q.p[k]));
    let r2v = _mm512_set1_pd(q.r2);
    let ownv = _mm256_set1_epi32(q.own as i32);
    for r in q.runs {
        let n = r.end;
        let mut c = r.start;
        while c < n {
            let left = n - c;
            let m: __mmask8 = if left >= 8 { 0xff } else { (1u8 << left) - 1 };
            let mut d2 = _mm512_setzero_pd();
            for k in 0..D {
                // SAFETY: the masked load reads lanes c..c + min(8, left), inside q.coords[k]
                // (len >= n); masked-off lanes are not read (fault suppression).
                let x = unsafe { _mm512_maskz_loadu_pd(m, q.coords[k].as_ptr().add(c)) };
                let t = _mm512_sub_pd(x, pv[k]);
                d2 = _mm512_add_pd(d2, _mm512_mul_pd(t, t));
            }
            // SAFETY: as above, inside q.js.
            let j = unsafe { _mm256_maskz_loadu_epi32(m, q.js.as_ptr().add(c).cast::<i32>()) };
            let near = _mm512_mask_cmp_pd_mask::<_CMP_LT_OQ>(m, d2, r2v);
            let keep = _mm256_mask_cmpneq_epi32_mask(near, j, ownv);
            let packed = _mm256_maskz_compress_epi32(keep, j);
            // SAFETY: writes dst[pos..pos + 8]; pos is at most pos₀ plus the candidates before
            // this block, so pos + 8 <= pos₀ + (candidates) + SLACK <= dst.len().
            unsafe { _mm256_storeu_si256(dst.as_mut_ptr().add(pos).cast::<__m256i>(), packed) };
            pos += keep.count_ones() as usize;
            c += 8;
        }
    }
    pos
}

/// For each mask of 4 lanes, the `pshufb` control that packs the 32-bit lanes of the mask to
/// the front, in order (the rest zero).
#[cfg(target_arch = "x86_64")]
const PACK4: [[u8; 16]; 16] = {
    let mut table = [[0x80u8; 16]; 16];
    let mut m = 0;
    while m < 16 {
        let (mut lane, mut out) = (0, 0);
        while lane < 4 {
            if m >> lane & 1 != 0 {
                let mut b = 0;
                while b < 4 {
                    table[m][4 * out + b] = (4 * lane + b) as u8;
                    b += 1;
                }
                out += 1;
            }
            lane += 1;
        }
        m += 1;
    }
    table
};

/// The candidate loop with AVX2: four candidates at a time, packed with `pshufb` from a table
/// of the 16 masks; a run's last one to three candidates by the scalar loop.
///
/// # Safety
/// The CPU must have `avx2` and `popcnt`; `dst.len() >= pos + (candidates) + Scan::SLACK`
/// and every range inside `js` and every `coords[k]`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,popcnt")]
unsafe fn avx2<const D: usize>(q: Candidates<'_, D>, dst: &mut [u32], mut pos: usize) -> usize {
    use std::arch::x86_64::*;
    let pv: [__m256d; D] = std::array::from_fn(|k| _mm256_set1_pd(q.p[k]));
    let r2v = _mm256_set1_pd(q.r2);
    let ownv = _mm_set1_epi32(q.own as i32);
    for r in q.runs {
        let mut c = r.start;
        while c + 4 <= r.end {
            let mut d2 = _mm256_setzero_pd();
            for k in 0..D {
                // SAFETY: reads q.coords[k][c..c + 4], inside (c + 4 <= r.end <= len).
                let x = unsafe { _mm256_loadu_pd(q.coords[k].as_ptr().add(c)) };
                let t = _mm256_sub_pd(x, pv[k]);
                d2 = _mm256_add_pd(d2, _mm256_mul_pd(t, t));
            }
            // SAFETY: reads q.js[c..c + 4], inside.
            let j = unsafe { _mm_loadu_si128(q.js.as_ptr().add(c).cast::<__m128i>()) };
            let near = _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_LT_OQ>(d2, r2v));
            let same = _mm_movemask_ps(_mm_castsi128_ps(_mm_cmpeq_epi32(j, ownv)));
            let keep = (near & !same & 0xf) as usize;
            // SAFETY: reads the 16 bytes of one table row.
            let control = unsafe { _mm_loadu_si128(PACK4[keep].as_ptr().cast::<__m128i>()) };
            let packed = _mm_shuffle_epi8(j, control);
            // SAFETY: writes dst[pos..pos + 4]; pos is at most pos₀ plus the candidates before
            // this block, so pos + 4 <= pos₀ + (candidates) + SLACK <= dst.len().
            unsafe { _mm_storeu_si128(dst.as_mut_ptr().add(pos).cast::<__m128i>(), packed) };
            pos += keep.count_ones() as usize;
            c += 4;
        }
        let tail = c..r.end;
        let runs = std::slice::from_ref(&tail);
        pos = scalar(Candidates { runs, ..q }, dst, pos);
    }
    pos
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// Every sort this CPU runs (the rank sorts with AVX2 and AVX-512 for rows up to 128)
        /// sorts distinct entries, of every length around the block edges.
        #[test]
        fn every_sort_sorts_distinct_rows(
            set in prop::collection::hash_set(any::<u32>(), 0..200),
        ) {
            let row: Vec<u32> = set.into_iter().collect();
            let mut expect = row.clone();
            expect.sort_unstable();
            for scan in Scan::available() {
                let mut sorted = row.clone();
                scan.sort(&mut sorted);
                prop_assert_eq!(&sorted, &expect, "{:?}", scan);
            }
        }

        /// Every vector loop this CPU runs returns exactly the scalar loop's indices,
        /// including pairs exactly on the radius.
        #[test]
        fn every_scan_equals_scalar(
            pts in prop::collection::vec((-2i32..=2, -2i32..=2, -2i32..=2), 0..40),
            own in 0u32..40,
        ) {
            // coordinates on a grid of 0.5 so that many pairs sit exactly on the radius 1
            let xs: Vec<f64> = pts.iter().map(|q| f64::from(q.0) * 0.5).collect();
            let ys: Vec<f64> = pts.iter().map(|q| f64::from(q.1) * 0.5).collect();
            let zs: Vec<f64> = pts.iter().map(|q| f64::from(q.2) * 0.5).collect();
            let js: Vec<u32> = (0..pts.len() as u32).collect();
            let p = [0.5, 0.0, -0.5];
            let mut a = vec![u32::MAX; 3 + js.len() + Scan::SLACK];
            let mut b = a.clone();
            let runs = [0..js.len() / 3, js.len() / 2..js.len()];
            let q = Candidates { coords: [&xs, &ys, &zs], js: &js, runs: &runs, p: &p, r2: 1.0, own };
            let na = Scan::Scalar.point(q, &mut a, 3);
            for scan in Scan::available() {
                b.fill(u32::MAX);
                let nb = scan.point(q, &mut b, 3);
                prop_assert_eq!(&a[..na], &b[..nb], "{:?}", scan);
            }
            let expect: Vec<u32> = runs.iter().flat_map(|r| js[r.clone()].iter().copied()).filter(|&j| {
                let c = j as usize;
                let d2 = (xs[c] - p[0]).powi(2) + (ys[c] - p[1]).powi(2) + (zs[c] - p[2]).powi(2);
                d2 < 1.0 && j != own
            }).collect();
            prop_assert_eq!(&a[3..na], &expect[..]);
        }
    }
}
