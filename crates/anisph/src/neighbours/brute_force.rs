//! $O(N^2)$ reference search, for tests.

use super::NeighbourList;
use crate::geometry::{norm, sub, Point};

/// All pairs within `radius` by checking every pair.
pub fn brute_force<const D: usize>(points: &[Point<D>], radius: f64) -> NeighbourList {
    let rows = (0..points.len())
        .map(|i| {
            (0..points.len())
                .filter(|&j| j != i && norm(&sub(&points[j], &points[i])) < radius)
                .map(|j| j as u32)
                .collect()
        })
        .collect();
    NeighbourList::from_rows(rows, radius)
}
