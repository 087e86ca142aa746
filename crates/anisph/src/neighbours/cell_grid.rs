//! Cell-list neighbour search: bin points into cubes of edge `radius / 2`, then look in the
//! $5^D$ surrounding cells, whose volume is $(5/2)^D R^D$ against $3^D R^D$ for cells of edge
//! $R$ (30 % fewer distance tests in 2D, 42 % in 3D). The points are copied in cell order, so
//! the cells along the first axis are one contiguous run: $5^{D-1}$ runs per point, read
//! sequentially. Candidates are compacted without a branch (about half of them are not
//! neighbours, a branch that cannot be predicted). Parallel over points (rayon); the result
//! does not depend on the number of threads.

use super::NeighbourList;
use crate::geometry::Point;
use rayon::prelude::*;

/// Cells per search radius along each axis.
const SPLIT: usize = 2;

/// All pairs within `radius` (strictly), rows sorted.
///
/// # Panics
/// If `radius` is not positive and finite, or there are more than `u32::MAX` points.
pub fn cell_grid<const D: usize>(points: &[Point<D>], radius: f64) -> NeighbourList {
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
    let (lo, hi) = crate::geometry::bounds(points);
    let edge = radius / SPLIT as f64;
    let dims: [usize; D] = std::array::from_fn(|k| (((hi[k] - lo[k]) / edge).floor() as usize) + 1);
    let cell_of = |p: &Point<D>| -> [usize; D] {
        std::array::from_fn(|k| (((p[k] - lo[k]) / edge).floor() as usize).min(dims[k] - 1))
    };
    let linear = |c: &[usize; D]| -> usize {
        let mut idx = 0;
        for k in (0..D).rev() {
            idx = idx * dims[k] + c[k];
        }
        idx
    };
    let ncells: usize = dims.iter().product();
    // counting sort of points by cell: cell_start[c]..cell_start[c+1] in `sorted`
    let cells: Vec<usize> = points.par_iter().map(|p| linear(&cell_of(p))).collect();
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
    drop(fill);
    // the positions in cell order, read sequentially by the search
    let sorted_points: Vec<Point<D>> = sorted.par_iter().map(|&i| points[i as usize]).collect();

    let span = 2 * SPLIT + 1;
    let runs = span.pow(D as u32 - 1);
    let r2 = radius * radius;
    // rows in chunks: one buffer per chunk instead of one allocation per row; at most 64
    // chunks, so that large ones are returned to the system when freed
    let chunk_len = (points.len() / 64).max(2048);
    // the expected neighbours per point for uniform density in the bounding box, plus 25 %,
    // so that the chunk buffers rarely grow (a growth copies the whole buffer)
    let volume: f64 = (0..D).map(|k| (hi[k] - lo[k]).max(radius)).product();
    let ball = match D {
        1 => 2.0 * radius,
        2 => std::f64::consts::PI * radius * radius,
        _ => 4.0 / 3.0 * std::f64::consts::PI * radius.powi(3),
    };
    let per_point = ((points.len() as f64 * ball / volume * 1.25) as usize).clamp(8, 4096);
    let chunks: Vec<(Vec<usize>, Vec<u32>)> = points
        .par_chunks(chunk_len)
        .enumerate()
        .map(|(ci, chunk)| {
            let mut lens = Vec::with_capacity(chunk.len());
            let mut out: Vec<u32> = Vec::with_capacity(chunk.len() * per_point);
            let mut ranges: Vec<std::ops::Range<usize>> = Vec::with_capacity(runs);
            for (k, &p) in chunk.iter().enumerate() {
                let i = (ci * chunk_len + k) as u32;
                let start = out.len();
                let c = cells[ci * chunk_len + k];
                let cc = cell_of(&p);
                // the run of cells along axis 0: cc[0] - SPLIT ..= cc[0] + SPLIT, clamped
                let x_lo = cc[0].saturating_sub(SPLIT);
                let x_hi = (cc[0] + SPLIT).min(dims[0] - 1);
                ranges.clear();
                for o in 0..runs {
                    // offsets along axes 1..D
                    let mut rest = o;
                    let mut base = c as isize - cc[0] as isize;
                    let mut stride = dims[0] as isize;
                    let mut inside = true;
                    for k in 1..D {
                        let d = (rest % span) as isize - SPLIT as isize;
                        rest /= span;
                        let v = cc[k] as isize + d;
                        if v < 0 || v >= dims[k] as isize {
                            inside = false;
                            break;
                        }
                        base += d * stride;
                        stride *= dims[k] as isize;
                    }
                    if inside {
                        let first = base as usize + x_lo;
                        let last = base as usize + x_hi;
                        ranges.push(cell_start[first]..cell_start[last + 1]);
                    }
                }
                // branch-free compaction: every candidate is written, the count advances only
                // for a neighbour (about half of them are not: no branch to mispredict); one
                // resize per point, not per run
                let total: usize = ranges.iter().map(|r| r.len()).sum();
                out.resize(start + total, 0);
                let dst = &mut out[..];
                let mut pos = start;
                for range in &ranges {
                    let cand = sorted_points[range.clone()]
                        .iter()
                        .zip(&sorted[range.clone()]);
                    for (q, &j) in cand {
                        let mut d2 = 0.0;
                        for k in 0..D {
                            let t = q[k] - p[k];
                            d2 += t * t;
                        }
                        dst[pos] = j;
                        pos += usize::from((d2 < r2) & (j != i));
                    }
                }
                out.truncate(pos);
                out[start..].sort_unstable();
                lens.push(out.len() - start);
            }
            (lens, out)
        })
        .collect();
    let mut offsets = Vec::with_capacity(points.len() + 1);
    offsets.push(0);
    let mut acc = 0;
    for (lens, _) in &chunks {
        for l in lens {
            acc += l;
            offsets.push(acc);
        }
    }
    let pieces: Vec<&[u32]> = chunks.iter().map(|(_, out)| &out[..]).collect();
    let indices = crate::linalg::par_concat(&pieces);
    NeighbourList::from_parts(offsets, indices, radius)
}
