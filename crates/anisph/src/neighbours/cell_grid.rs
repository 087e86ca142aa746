//! Cell-list neighbour search: bin points into cubes of edge `radius`, then look in the
//! $3^D$ surrounding cells. Parallel over points (rayon); the result does not depend on the
//! number of threads.

use super::NeighbourList;
use crate::geometry::Point;
use rayon::prelude::*;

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
    let mut lo = [f64::INFINITY; D];
    let mut hi = [f64::NEG_INFINITY; D];
    for p in points {
        for k in 0..D {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let dims: [usize; D] =
        std::array::from_fn(|k| (((hi[k] - lo[k]) / radius).floor() as usize) + 1);
    let cell_of = |p: &Point<D>| -> [usize; D] {
        std::array::from_fn(|k| (((p[k] - lo[k]) / radius).floor() as usize).min(dims[k] - 1))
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
    let cells: Vec<usize> = points.iter().map(|p| linear(&cell_of(p))).collect();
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

    let offsets_count = 3usize.pow(D as u32);
    let r2 = radius * radius;
    // rows in chunks: one buffer per chunk instead of one allocation per row
    const CHUNK: usize = 2048;
    let chunks: Vec<(Vec<usize>, Vec<u32>)> = points
        .par_chunks(CHUNK)
        .enumerate()
        .map(|(ci, chunk)| {
            let mut lens = Vec::with_capacity(chunk.len());
            let mut out: Vec<u32> = Vec::with_capacity(chunk.len() * 24);
            for (k, p) in chunk.iter().enumerate() {
                let i = ci * CHUNK + k;
                let start = out.len();
                let c = cell_of(p);
                for o in 0..offsets_count {
                    let mut rest = o;
                    let mut nc = [0usize; D];
                    let mut inside = true;
                    for k in 0..D {
                        let d = (rest % 3) as isize - 1;
                        rest /= 3;
                        let v = c[k] as isize + d;
                        if v < 0 || v >= dims[k] as isize {
                            inside = false;
                            break;
                        }
                        nc[k] = v as usize;
                    }
                    if !inside {
                        continue;
                    }
                    let l = linear(&nc);
                    for &j in &sorted[cell_start[l]..cell_start[l + 1]] {
                        let q = &points[j as usize];
                        let mut d2 = 0.0;
                        for k in 0..D {
                            let t = q[k] - p[k];
                            d2 += t * t;
                        }
                        if d2 < r2 && j as usize != i {
                            out.push(j);
                        }
                    }
                }
                out[start..].sort_unstable();
                lens.push(out.len() - start);
            }
            (lens, out)
        })
        .collect();
    let mut offsets = Vec::with_capacity(points.len() + 1);
    offsets.push(0);
    let total: usize = chunks.iter().map(|c| c.1.len()).sum();
    let mut indices = Vec::with_capacity(total);
    for (lens, out) in chunks {
        for l in lens {
            offsets.push(offsets.last().copied().unwrap_or(0) + l);
        }
        indices.extend_from_slice(&out);
    }
    NeighbourList::from_parts(offsets, indices, radius)
}
