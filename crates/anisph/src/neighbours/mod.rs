//! Neighbour lists in CSR form: row `i` holds the sorted indices `j != i` with
//! $|r_j - r_i| < R$.
//!
//! The list is also the sparsity pattern of the two-point operators.

mod brute_force;
mod buckets;
mod cell_grid;
mod scan;

pub use brute_force::brute_force;
pub use buckets::Buckets;
pub use cell_grid::cell_grid;

/// The candidate loop [`cell_grid`] runs here: `"avx512"`, `"avx2"` or `"scalar"` (the
/// fastest this CPU has, at most the one the environment variable `ANISPH_SCAN` names). All
/// three give the same lists, bit for bit.
pub fn search_version() -> &'static str {
    scan::Scan::detect().name()
}

/// Checks the environment variable `ANISPH_SCAN`: unset, empty, or one of `scalar`, `avx2`
/// and `avx512`.
///
/// # Errors
/// [`crate::Error::InvalidParameter`] naming the value if it is none of those ([`cell_grid`]
/// would then ignore it).
pub fn check_environment() -> crate::Result<()> {
    scan::Scan::cap()
        .map(|_| ())
        .map_err(|v| crate::Error::InvalidParameter {
            name: "ANISPH_SCAN".into(),
            message: format!(
                "`{v}` is not one of {} (the environment variable caps the neighbour \
                 search's vector code)",
                scan::Scan::NAMES.join(", ")
            ),
        })
}

/// A neighbour list in compressed sparse row form (rows sorted, no self entries).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct NeighbourList {
    offsets: Vec<usize>,
    indices: Vec<u32>,
    radius_bits: u64,
}

impl NeighbourList {
    /// Builds a list from per-row vectors (each sorted, without the row itself).
    pub(crate) fn from_rows(rows: Vec<Vec<u32>>, radius: f64) -> Self {
        let mut offsets = Vec::with_capacity(rows.len() + 1);
        offsets.push(0);
        let total: usize = rows.iter().map(Vec::len).sum();
        let mut indices = Vec::with_capacity(total);
        for r in rows {
            indices.extend_from_slice(&r);
            offsets.push(indices.len());
        }
        Self {
            offsets,
            indices,
            radius_bits: radius.to_bits(),
        }
    }

    /// Builds a list from CSR parts (rows sorted, without the row itself).
    pub(crate) fn from_parts(offsets: Vec<usize>, indices: Vec<u32>, radius: f64) -> Self {
        debug_assert_eq!(offsets.last().copied(), Some(indices.len()));
        Self {
            offsets,
            indices,
            radius_bits: radius.to_bits(),
        }
    }

    /// Fills a per-pair array (`out[range(i)]` belongs to row `i`) in parallel over blocks of
    /// rows, in place, and returns `f`'s per-row results in row order. No per-row allocation,
    /// and the same bits for any thread count. Each block's part of `out` is mapped before it
    /// is filled (`MADV_POPULATE_WRITE`: one call instead of a page fault per 4 KiB).
    ///
    /// # Panics
    /// If `out` does not have one entry per pair.
    pub fn par_map_rows<T: Send, R: Send>(
        &self,
        out: &mut [T],
        f: impl Fn(usize, &mut [T]) -> R + Sync,
    ) -> Vec<R> {
        use rayon::prelude::*;
        assert_eq!(out.len(), self.pairs(), "par_map_rows: one entry per pair");
        const BLOCK: usize = 1024;
        let n = self.len();
        let mut pieces = Vec::with_capacity(n / BLOCK + 1);
        let mut rest = out;
        for b0 in (0..n).step_by(BLOCK) {
            let b1 = (b0 + BLOCK).min(n);
            let (head, tail) = rest.split_at_mut(self.offsets[b1] - self.offsets[b0]);
            pieces.push((b0, b1, head));
            rest = tail;
        }
        let per_block: Vec<Vec<R>> = pieces
            .into_par_iter()
            .map(|(b0, b1, slice)| {
                // a fresh array's pages, mapped in one call per block (memory.rs)
                crate::memory::populate(slice);
                let base = self.offsets[b0];
                (b0..b1)
                    .map(|i| {
                        f(
                            i,
                            &mut slice[self.offsets[i] - base..self.offsets[i + 1] - base],
                        )
                    })
                    .collect()
            })
            .collect();
        per_block.into_iter().flatten().collect()
    }

    /// Number of rows (particles).
    pub fn len(&self) -> usize {
        self.offsets.len() - 1
    }

    /// True if there are no rows.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The search radius.
    pub fn radius(&self) -> f64 {
        f64::from_bits(self.radius_bits)
    }

    /// Neighbours of `i`, ascending.
    #[inline]
    pub fn row(&self, i: usize) -> &[u32] {
        &self.indices[self.offsets[i]..self.offsets[i + 1]]
    }

    /// The range of pair slots of row `i` (for arrays aligned with the pairs).
    #[inline]
    pub fn range(&self, i: usize) -> std::ops::Range<usize> {
        self.offsets[i]..self.offsets[i + 1]
    }

    /// Total number of ordered pairs.
    pub fn pairs(&self) -> usize {
        self.indices.len()
    }

    /// Mean neighbours per particle.
    pub fn mean_count(&self) -> f64 {
        self.pairs() as f64 / self.len().max(1) as f64
    }

    /// The pairs $(i, j)$ for which `keep(i, j)` holds (rows stay sorted; the radius stays the
    /// search radius). `keep` must be symmetric for the list to be.
    pub fn filtered(&self, keep: impl Fn(usize, usize) -> bool + Sync) -> Self {
        use rayon::prelude::*;
        let rows: Vec<Vec<u32>> = (0..self.len())
            .into_par_iter()
            .map(|i| {
                self.row(i)
                    .iter()
                    .copied()
                    .filter(|&j| keep(i, j as usize))
                    .collect()
            })
            .collect();
        Self::from_rows(rows, self.radius())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn points2(max: usize) -> impl Strategy<Value = Vec<[f64; 2]>> {
        prop::collection::vec(prop::array::uniform2(-1.0f64..1.0), 0..max)
    }
    fn points3(max: usize) -> impl Strategy<Value = Vec<[f64; 3]>> {
        prop::collection::vec(prop::array::uniform3(-1.0f64..1.0), 0..max)
    }

    proptest! {
        #[test]
        fn cell_grid_equals_brute_force_2d(p in points2(300), r in 0.01f64..0.6) {
            prop_assert_eq!(cell_grid(&p, r), brute_force(&p, r));
        }

        #[test]
        fn cell_grid_equals_brute_force_3d(p in points3(300), r in 0.01f64..0.6) {
            prop_assert_eq!(cell_grid(&p, r), brute_force(&p, r));
        }

        /// Every candidate loop and sort this CPU runs (`cell_grid` runs only the fastest):
        /// the scalar ones, and AVX2 and AVX-512 where the CPU has them.
        #[test]
        fn every_scan_cell_grid_equals_brute_force(p in points3(300), q in points2(300), r in 0.01f64..0.6) {
            for s in scan::Scan::available() {
                prop_assert_eq!(cell_grid::cell_grid_with(&p, r, s), brute_force(&p, r), "{:?}", s);
                prop_assert_eq!(cell_grid::cell_grid_with(&q, r, s), brute_force(&q, r), "{:?}", s);
            }
        }

        #[test]
        fn cell_grid_equals_brute_force_1d(p in prop::collection::vec(prop::array::uniform1(-1.0f64..1.0), 0..100), r in 0.001f64..0.3) {
            prop_assert_eq!(cell_grid(&p, r), brute_force(&p, r));
        }
    }

    /// Points on an integer lattice with radius 2: many pairs lie exactly on the radius and
    /// must be left out (the test is strict), by the vector and the scalar loops alike.
    #[test]
    fn pairs_exactly_on_the_radius_are_not_neighbours() {
        let p: Vec<[f64; 3]> = (0..6 * 6 * 6)
            .map(|i| [(i % 6) as f64, (i / 6 % 6) as f64, (i / 36) as f64])
            .collect();
        let expect = brute_force(&p, 2.0);
        // an interior point has 26 lattice points strictly within 2 (and 6 exactly at 2)
        assert_eq!(expect.row(2 + 2 * 6 + 2 * 36).len(), 26);
        for s in scan::Scan::available() {
            assert_eq!(cell_grid::cell_grid_with(&p, 2.0, s), expect, "{s:?}");
        }
    }

    /// The search reserves room for each chunk's rows from the mean density; a cluster far
    /// denser than the mean overflows it, and that chunk moves to a buffer of its own. Two
    /// chunks of 2048 points: the first uniform, the second mostly a tight cluster.
    #[test]
    fn a_dense_cluster_overflows_its_chunk_and_still_matches_brute_force() {
        let p: Vec<[f64; 2]> = (0..4500)
            .map(|i| {
                let t = i as f64 * 0.618_034;
                let (a, b) = (t.fract(), (t * 7.3).fract());
                if i < 2048 || i % 5 == 0 {
                    [a, b]
                } else {
                    [0.5 + 0.01 * a, 0.5 + 0.01 * b]
                }
            })
            .collect();
        let l = cell_grid(&p, 0.03);
        assert!(l.mean_count() > 100.0, "the cluster is dense");
        assert_eq!(l, brute_force(&p, 0.03));
        for s in scan::Scan::available() {
            assert_eq!(cell_grid::cell_grid_with(&p, 0.03, s), l, "{s:?}");
        }
    }

    #[test]
    fn duplicate_points_are_neighbours_at_distance_zero() {
        let p = vec![[0.0, 0.0], [0.0, 0.0], [1.0, 1.0]];
        let l = cell_grid(&p, 0.5);
        assert_eq!(l.row(0), &[1]);
        assert_eq!(l.row(1), &[0]);
        assert!(l.row(2).is_empty());
    }

    #[test]
    fn parallel_search_equals_serial() {
        let p: Vec<[f64; 2]> = (0..5000)
            .map(|i| {
                let t = i as f64 * 0.618_034;
                [t.fract(), (t * 7.3).fract()]
            })
            .collect();
        let par = cell_grid(&p, 0.03);
        let ser = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap()
            .install(|| cell_grid(&p, 0.03));
        assert_eq!(par, ser);
    }
}
