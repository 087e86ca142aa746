//! Points binned into cubes for box queries: the candidates of regions that are not balls
//! (the long, thin ellipsoids of `seibold`'s search in the tensor's metric), for a few rows.

use crate::geometry::Point;

/// The points of a cloud sorted into cubes of one edge.
#[derive(Clone, Debug)]
pub struct Buckets<const D: usize> {
    origin: Point<D>,
    edge: f64,
    cells: [usize; D],
    /// `sorted[start[c]..start[c + 1]]` are the points of cell `c`.
    start: Vec<usize>,
    sorted: Vec<u32>,
}

impl<const D: usize> Buckets<D> {
    /// Bins `points` into cubes of edge `edge` (positive and finite).
    pub fn new(points: &[Point<D>], edge: f64) -> Self {
        assert!(
            edge.is_finite() && edge > 0.0,
            "Buckets: edge must be positive"
        );
        let lo: Point<D> =
            std::array::from_fn(|k| points.iter().map(|p| p[k]).fold(f64::INFINITY, f64::min));
        let hi: Point<D> = std::array::from_fn(|k| {
            points
                .iter()
                .map(|p| p[k])
                .fold(f64::NEG_INFINITY, f64::max)
        });
        let origin = if points.is_empty() { [0.0; D] } else { lo };
        let cells = std::array::from_fn(|k| {
            if points.is_empty() {
                1
            } else {
                ((hi[k] - lo[k]) / edge) as usize + 1
            }
        });
        let mut b = Self {
            origin,
            edge,
            cells,
            start: Vec::new(),
            sorted: Vec::new(),
        };
        let of: Vec<usize> = points.iter().map(|p| b.linear(&b.cell_of(p))).collect();
        let mut count = vec![0usize; cells.iter().product::<usize>() + 1];
        for &c in &of {
            count[c + 1] += 1;
        }
        for c in 1..count.len() {
            count[c] += count[c - 1];
        }
        let mut next = count.clone();
        b.sorted = vec![0; points.len()];
        for (i, &c) in of.iter().enumerate() {
            b.sorted[next[c]] = i as u32;
            next[c] += 1;
        }
        b.start = count;
        b
    }

    fn cell_of(&self, p: &Point<D>) -> [usize; D] {
        std::array::from_fn(|k| {
            let c = ((p[k] - self.origin[k]) / self.edge).floor().max(0.0) as usize;
            c.min(self.cells[k] - 1)
        })
    }

    fn linear(&self, c: &[usize; D]) -> usize {
        (0..D).rev().fold(0, |acc, k| acc * self.cells[k] + c[k])
    }

    /// Appends to `out` every point of the cells that meet the box `[lo, hi]` (a superset of
    /// the points inside it; the caller filters).
    pub fn near_box(&self, lo: &Point<D>, hi: &Point<D>, out: &mut Vec<u32>) {
        let (a, b) = (self.cell_of(lo), self.cell_of(hi));
        let mut c = a;
        loop {
            let l = self.linear(&c);
            out.extend_from_slice(&self.sorted[self.start[l]..self.start[l + 1]]);
            // the next cell of the box, first axis fastest
            let mut k = 0;
            while k < D && c[k] == b[k] {
                c[k] = a[k];
                k += 1;
            }
            if k == D {
                return;
            }
            c[k] += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_box_query_finds_every_point_inside_it() {
        let points: Vec<Point<2>> = (0..400)
            .map(|i| {
                [
                    ((i * 37) % 101) as f64 * 0.013,
                    ((i * 59) % 97) as f64 * 0.017 - 0.4,
                ]
            })
            .collect();
        let b = Buckets::new(&points, 0.07);
        for (lo, hi) in [
            ([0.2, -0.1], [0.5, 0.3]),
            ([-1.0, -1.0], [2.0, 2.0]),
            ([0.9, 1.0], [0.95, 1.1]),
        ] {
            let mut found = Vec::new();
            b.near_box(&lo, &hi, &mut found);
            let inside = |p: &Point<2>| (0..2).all(|k| lo[k] <= p[k] && p[k] <= hi[k]);
            found.retain(|&j| inside(&points[j as usize]));
            found.sort_unstable();
            let expected: Vec<u32> = (0..points.len() as u32)
                .filter(|&j| inside(&points[j as usize]))
                .collect();
            assert_eq!(found, expected);
        }
    }
}
