//! Cell-list neighbour search: bin points into cubes of edge `radius / 2`, then look in the
//! $5^D$ surrounding cells, whose volume is $(5/2)^D R^D$ against $3^D R^D$ for cells of edge
//! $R$ (30 % fewer distance tests in 2D, 42 % in 3D). The coordinates are copied in cell order,
//! one array per axis, so the cells along the first axis are one contiguous run: $5^{D-1}$
//! runs per point, read sequentially. The candidate loop and the sort of each row are in
//! `scan.rs`: AVX-512 or AVX2 where the CPU has it, else scalar, with the same result. Parallel
//! over points (rayon); the result does not depend on the number of threads. The runs' shifts
//! of the linear cell index are computed once, and each chunk maps its region of the result
//! ahead of its writes (`memory.rs`).
//!
//! Tried and dropped (measured, AVX2, 3D 10⁶): skipping the cells of the $5^D$ that the ball
//! around the point cannot reach (84 of 125 on average in 3D, 21.6 of 25 in 2D) cut the
//! candidates by a third but made `cell_grid` about 8 % slower: the candidate loop's time fell
//! by 4 % only, and the per-point trimming cost more than that.

use super::scan::{Candidates, Scan};
use super::NeighbourList;
use crate::geometry::Point;
use rayon::prelude::*;

/// Cells per search radius along each axis.
const SPLIT: usize = 2;
/// Entries of a chunk's region mapped at a time, ahead of its writes (256 KiB).
const MAP_STEP: usize = 1 << 16;

/// All pairs within `radius` (strictly), rows sorted.
///
/// # Panics
/// If `radius` is not positive and finite, or there are more than `u32::MAX` points.
pub fn cell_grid<const D: usize>(points: &[Point<D>], radius: f64) -> NeighbourList {
    cell_grid_with(points, radius, Scan::detect())
}

/// [`cell_grid`] with a chosen candidate loop (the tests compare them).
pub(crate) fn cell_grid_with<const D: usize>(
    points: &[Point<D>],
    radius: f64,
    scan: Scan,
) -> NeighbourList {
    assert!(
        radius.is_finite() && radius > 0.0,
        "cell_grid: radius must be positive"
    );
    assert!(
        points.len() < u32::MAX as usize,
        "cell_grid: too many points"
    );
    if points.is_empty() {
        return NeighbourList::from_rows(Vec::new(), radius);
    }
    let grid = Grid::new(points, radius);
    let (cells, cell_start, sorted) = grid.sort_by_cell(points);
    // the coordinates in cell order, one array per axis, read sequentially by the search
    let sorted_coords: [Vec<f64>; D] =
        std::array::from_fn(|k| sorted.par_iter().map(|&i| points[i as usize][k]).collect());
    let search = Search {
        grid: &grid,
        cells: &cells,
        cell_start: &cell_start,
        sorted: &sorted,
        coords: std::array::from_fn(|k| &sorted_coords[k][..]),
        run_table: grid.run_table(),
        r2: radius * radius,
        scan,
        // rows in chunks of points; at most 64 chunks
        chunk_len: (points.len() / 64).max(2048),
    };
    // Every chunk writes its rows into its own region of one array, which becomes the final
    // index array after the regions are slid together: no second copy of the rows and no
    // second set of fresh pages. A region holds the chunk's rows plus the scratch for the
    // last point's candidates (about 4 × its neighbours in 3D, 2 × in 2D). A chunk that
    // outgrows its region moves to a buffer of its own.
    let region = (search.chunk_len + 8) * grid.neighbours_per_point(points.len()) + Scan::SLACK;
    let nchunks = points.len().div_ceil(search.chunk_len);
    // zeroed and lazily mapped: pages that no chunk reaches are never touched
    let mut indices = vec![0u32; nchunks * region];
    let chunks: Vec<ChunkRows> = points
        .par_chunks(search.chunk_len)
        .zip(indices.par_chunks_mut(region))
        .enumerate()
        .map(|(ci, (chunk, mine))| search.chunk(ci, chunk, mine))
        .collect();
    let offsets = row_offsets(&chunks, points.len());
    let indices = join_regions(&chunks, indices, region);
    NeighbourList::from_parts(offsets, indices, radius)
}

/// The cells: cubes of edge `radius / SPLIT` over the points' bounding box.
struct Grid<const D: usize> {
    lo: Point<D>,
    hi: Point<D>,
    radius: f64,
    edge: f64,
    dims: [usize; D],
}

impl<const D: usize> Grid<D> {
    fn new(points: &[Point<D>], radius: f64) -> Self {
        let (lo, hi) = crate::geometry::bounds(points);
        let edge = radius / SPLIT as f64;
        let dims = std::array::from_fn(|k| (((hi[k] - lo[k]) / edge).floor() as usize) + 1);
        Self {
            lo,
            hi,
            radius,
            edge,
            dims,
        }
    }

    #[inline]
    fn cell_of(&self, p: &Point<D>) -> [usize; D] {
        // `as` truncates, which is the floor of a non-negative number (`floor` is a libm call
        // on the baseline x86-64 target)
        std::array::from_fn(|k| (((p[k] - self.lo[k]) / self.edge) as usize).min(self.dims[k] - 1))
    }

    #[inline]
    fn linear(&self, c: &[usize; D]) -> usize {
        let mut idx = 0;
        for k in (0..D).rev() {
            idx = idx * self.dims[k] + c[k];
        }
        idx
    }

    /// Counting sort of the points by cell: each point's cell, `cell_start` (the points of
    /// cell c are `sorted[cell_start[c]..cell_start[c + 1]]`) and `sorted`.
    fn sort_by_cell(&self, points: &[Point<D>]) -> (Vec<usize>, Vec<usize>, Vec<u32>) {
        let ncells: usize = self.dims.iter().product();
        let cells: Vec<usize> = points
            .par_iter()
            .map(|p| self.linear(&self.cell_of(p)))
            .collect();
        let mut cell_start = vec![0usize; ncells + 1];
        for &c in &cells {
            cell_start[c + 1] += 1;
        }
        for c in 0..ncells {
            cell_start[c + 1] += cell_start[c];
        }
        let mut fill = cell_start.clone();
        let mut sorted = vec![0u32; points.len()];
        for (i, &c) in cells.iter().enumerate() {
            sorted[fill[c]] = i as u32;
            fill[c] += 1;
        }
        (cells, cell_start, sorted)
    }

    /// Per run of cells along axis 0: its offsets o_k - SPLIT along axes 1..D (the run's
    /// index in base 2 SPLIT + 1) and their shift of the linear cell index, the same for
    /// every point.
    fn run_table(&self) -> Vec<([isize; D], isize)> {
        let span = 2 * SPLIT + 1;
        (0..span.pow(D as u32 - 1))
            .map(|o| {
                let mut rest = o;
                let d: [isize; D] = std::array::from_fn(|k| {
                    if k == 0 {
                        return 0;
                    }
                    let d = (rest % span) as isize - SPLIT as isize;
                    rest /= span;
                    d
                });
                let mut stride = 1isize;
                let mut shift = 0;
                for k in 0..D {
                    shift += d[k] * stride;
                    stride *= self.dims[k] as isize;
                }
                (d, shift)
            })
            .collect()
    }

    /// The expected neighbours per point for uniform density in the bounding box, plus 25 %,
    /// so that a chunk's rows rarely outgrow the region reserved for them.
    fn neighbours_per_point(&self, n: usize) -> usize {
        let r = self.radius;
        let volume: f64 = (0..D).map(|k| (self.hi[k] - self.lo[k]).max(r)).product();
        let ball = match D {
            1 => 2.0 * r,
            2 => std::f64::consts::PI * r * r,
            _ => 4.0 / 3.0 * std::f64::consts::PI * r.powi(3),
        };
        ((n as f64 * ball / volume * 1.25) as usize).clamp(8, 4096)
    }
}

/// One chunk's rows: their lengths, where they end in its region, and the buffer they moved
/// to if they outgrew it.
struct ChunkRows {
    lens: Vec<usize>,
    end: usize,
    spill: Option<Vec<u32>>,
}

/// What every chunk reads: the grid, the points in cell order, the runs of cells.
struct Search<'a, const D: usize> {
    grid: &'a Grid<D>,
    cells: &'a [usize],
    cell_start: &'a [usize],
    sorted: &'a [u32],
    coords: [&'a [f64]; D],
    run_table: Vec<([isize; D], isize)>,
    r2: f64,
    scan: Scan,
    chunk_len: usize,
}

impl<const D: usize> Search<'_, D> {
    /// The rows of chunk `ci` (`chunk` its points), written into `mine`.
    fn chunk(&self, ci: usize, chunk: &[Point<D>], mine: &mut [u32]) -> ChunkRows {
        let mut lens = Vec::with_capacity(chunk.len());
        // the rows are `out[..end]`, `out` the region or, once it overflows, `spill`;
        // beyond `end` is scratch
        let mut spill: Option<Vec<u32>> = None;
        let mut end = 0;
        // entries of the region mapped so far
        let mut mapped = 0;
        let mut ranges: Vec<std::ops::Range<usize>> = Vec::with_capacity(self.run_table.len());
        for (k, p) in chunk.iter().enumerate() {
            let i = ci * self.chunk_len + k;
            let start = end;
            self.candidate_ranges(self.cells[i], p, &mut ranges);
            // room for all of this point's candidates past the rows so far
            let total: usize = ranges.iter().map(|r| r.len()).sum();
            let need = start + total + Scan::SLACK;
            if spill.is_none() && need > mine.len() {
                spill = Some(mine[..end].to_vec());
            }
            if spill.is_none() && need > mapped {
                // map the region ahead of the writes, 256 KiB at a time (memory::populate)
                let to = need.max(mapped + MAP_STEP).min(mine.len());
                crate::memory::populate(&mut mine[mapped..to]);
                mapped = to;
            }
            let out: &mut [u32] = match &mut spill {
                Some(own) => {
                    if own.len() < need {
                        own.resize((2 * own.len()).max(need), 0);
                    }
                    own
                }
                None => mine,
            };
            let q = Candidates {
                coords: self.coords,
                js: self.sorted,
                runs: &ranges,
                p,
                r2: self.r2,
                own: i as u32,
            };
            end = self.scan.point(q, out, start);
            self.scan.sort(&mut out[start..end]);
            lens.push(end - start);
        }
        if let Some(own) = &mut spill {
            own.truncate(end);
        }
        ChunkRows { lens, end, spill }
    }

    /// The ranges of `sorted` that hold the candidates of point `p` (in cell `c`): one run of
    /// cells along axis 0, cc[0] - SPLIT ..= cc[0] + SPLIT clamped, per row of the table.
    #[inline]
    fn candidate_ranges(&self, c: usize, p: &Point<D>, ranges: &mut Vec<std::ops::Range<usize>>) {
        let dims = &self.grid.dims;
        let cc = self.grid.cell_of(p);
        let x_lo = cc[0].saturating_sub(SPLIT);
        let x_hi = (cc[0] + SPLIT).min(dims[0] - 1);
        ranges.clear();
        // every run lies inside the grid for a point away from its faces
        let interior = (1..D).all(|k| cc[k] >= SPLIT && cc[k] + SPLIT < dims[k]);
        for (d, shift) in &self.run_table {
            let inside = |k: usize| (0..dims[k] as isize).contains(&(cc[k] as isize + d[k]));
            if !interior && !(1..D).all(inside) {
                continue;
            }
            let base = c as isize - cc[0] as isize + shift;
            let first = base as usize + x_lo;
            let last = base as usize + x_hi;
            ranges.push(self.cell_start[first]..self.cell_start[last + 1]);
        }
    }
}

/// The rows' offsets (CSR row pointers) from the chunks' row lengths.
fn row_offsets(chunks: &[ChunkRows], n: usize) -> Vec<usize> {
    let mut offsets = Vec::with_capacity(n + 1);
    offsets.push(0);
    let mut acc = 0;
    for chunk in chunks {
        for l in &chunk.lens {
            acc += l;
            offsets.push(acc);
        }
    }
    offsets
}

/// The index array: the regions slid together in place, or (if a chunk spilled) all pieces
/// concatenated.
fn join_regions(chunks: &[ChunkRows], mut indices: Vec<u32>, region: usize) -> Vec<u32> {
    if chunks.iter().all(|c| c.spill.is_none()) {
        // slide the regions together, in order: chunk c moves down to where the rows before
        // it end, which is at or below its region's start, so no region is overwritten before
        // it has moved
        let mut dst = 0;
        for (c, chunk) in chunks.iter().enumerate() {
            indices.copy_within(c * region..c * region + chunk.end, dst);
            dst += chunk.end;
        }
        indices.truncate(dst);
        // gives the unused tail back
        indices.shrink_to_fit();
        return indices;
    }
    let pieces: Vec<&[u32]> = chunks
        .iter()
        .enumerate()
        .map(|(c, chunk)| match &chunk.spill {
            Some(own) => &own[..],
            None => &indices[c * region..c * region + chunk.end],
        })
        .collect();
    crate::memory::par_concat(&pieces)
}
