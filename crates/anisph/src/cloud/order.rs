//! Particle orderings: a Morton (Z-order) space-filling curve, so that particles close in space
//! are close in memory and the rows of the assembled matrix read nearby entries of `x`.
//!
//! A permutation `order` maps new index `k` to old index `order[k]`: the reordered cloud's
//! particle `k` is the original particle `order[k]`.

use super::ParticleCloud;
use crate::geometry::Point;
use rayon::prelude::*;

/// How the particles of a cloud read from a file are numbered for the solve.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ParticleOrder {
    /// Along a Morton curve (the default): rows of the matrix touch nearby memory.
    #[default]
    Morton,
    /// As given (the file's row order).
    Input,
}

impl ParticleOrder {
    /// The name used in case files and printed summaries.
    pub fn name(self) -> &'static str {
        match self {
            ParticleOrder::Morton => "morton",
            ParticleOrder::Input => "input",
        }
    }
}

impl std::fmt::Display for ParticleOrder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Spreads the low `bits` bits of `v` so that bit `b` lands at bit `b * d` (`d` = dimension).
fn spread(v: u64, d: usize, bits: u32) -> u64 {
    let mut out = 0u64;
    for b in 0..bits {
        out |= ((v >> b) & 1) << (b as usize * d);
    }
    out
}

/// The Morton key of integer coordinates `c` with `bits` bits each (axis 0 least significant).
pub fn interleave<const D: usize>(c: [u64; D], bits: u32) -> u64 {
    (0..D).fold(0, |key, k| key | spread(c[k], D, bits) << k)
}

/// The Morton key of every point: coordinates quantised to `64 / D` bits each over the bounding
/// box, bits interleaved (axis 0 least significant).
pub fn morton_keys<const D: usize>(positions: &[Point<D>]) -> Vec<u64> {
    let bits = (64 / D as u32).min(32);
    let (lo, hi) = crate::geometry::bounds(positions);
    let cells = ((1u64 << bits) - 1) as f64;
    // one scale for all axes keeps the curve's cells cubes
    let extent = (0..D).map(|k| hi[k] - lo[k]).fold(0.0f64, f64::max);
    let scale = if extent > 0.0 { cells / extent } else { 0.0 };
    positions
        .par_iter()
        .map(|p| {
            let mut key = 0u64;
            for k in 0..D {
                let q = ((p[k] - lo[k]) * scale).clamp(0.0, cells) as u64;
                key |= spread(q, D, bits) << k;
            }
            key
        })
        .collect()
}

/// The permutation that sorts `positions` along the Morton curve (ties kept in input order).
///
/// # Panics
/// If there are more than `u32::MAX` points.
pub fn morton_order<const D: usize>(positions: &[Point<D>]) -> Vec<u32> {
    assert!(
        positions.len() <= u32::MAX as usize,
        "morton_order: too many points"
    );
    let keys = morton_keys(positions);
    let mut order: Vec<u32> = (0..positions.len() as u32).collect();
    order.par_sort_by_key(|&i| keys[i as usize]);
    order
}

/// A uniformly random permutation of `0..n` (seeded ChaCha8, Fisher-Yates): the worst case
/// for locality, e.g. a cloud written by a code that numbers particles as they arrive.
///
/// # Panics
/// If `n` exceeds `u32::MAX`.
pub fn random_order(n: usize, seed: u64) -> Vec<u32> {
    use rand::seq::SliceRandom;
    use rand::SeedableRng;
    assert!(n <= u32::MAX as usize, "random_order: too many points");
    let mut order: Vec<u32> = (0..n as u32).collect();
    order.shuffle(&mut rand_chacha::ChaCha8Rng::seed_from_u64(seed));
    order
}

/// `values` in the order `order` (`out[k] = values[order[k]]`).
///
/// # Panics
/// If an index of `order` is out of range.
pub fn permute<T: Clone + Send + Sync>(values: &[T], order: &[u32]) -> Vec<T> {
    order
        .par_iter()
        .map(|&i| values[i as usize].clone())
        .collect()
}

/// Undoes [`permute`]: `out[order[k]] = values[k]`.
///
/// # Panics
/// If the lengths differ or `order` is not a permutation.
pub fn unpermute<T: Clone + Default>(values: &[T], order: &[u32]) -> Vec<T> {
    assert_eq!(values.len(), order.len(), "unpermute: lengths differ");
    let mut out = vec![T::default(); values.len()];
    for (v, &i) in values.iter().zip(order) {
        out[i as usize] = v.clone();
    }
    out
}

impl<const D: usize> ParticleCloud<D> {
    /// The cloud with its particles renumbered: new particle `k` is particle `order[k]`.
    ///
    /// # Panics
    /// If `order` is not a permutation of `0..len()`.
    pub fn permuted(&self, order: &[u32]) -> Self {
        assert_eq!(order.len(), self.len(), "permuted: one index per particle");
        Self {
            positions: permute(&self.positions, order),
            volumes: permute(&self.volumes, order),
            kinds: permute(&self.kinds, order),
            faces: permute(&self.faces, order),
            domain: self.domain,
            spacing: self.spacing,
            smoothing_length: self.smoothing_length,
            smoothing_lengths: self.smoothing_lengths.as_ref().map(|h| permute(h, order)),
            surface: self.surface.as_ref().map(|s| super::Surface {
                names: s.names.clone(),
                normals: permute(&s.normals, order),
                areas: permute(&s.areas, order),
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cloud::{lattice, Distribution};
    use crate::geometry::Aabb;

    /// The fraction of neighbour pairs with |i - j| < 512: entries of `x` a row finds in a
    /// 4 KiB window, which is what SpMV's cache sees.
    fn near_fraction(points: &[[f64; 2]], r: f64) -> f64 {
        let nl = crate::neighbours::cell_grid(points, r);
        let near = (0..nl.len())
            .flat_map(|i| nl.row(i).iter().map(move |&j| i.abs_diff(j as usize)))
            .filter(|&d| d < 512)
            .count();
        near as f64 / nl.pairs() as f64
    }

    #[test]
    fn morton_keys_interleave_bits() {
        // 2D: 32 bits per axis over the box [0, 1]^2; (1, 0) sets every even bit, (0, 1) odd
        let k = morton_keys(&[[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]]);
        assert_eq!(k[0], 0);
        assert_eq!(k[1], 0x5555_5555_5555_5555);
        assert_eq!(k[2], 0xAAAA_AAAA_AAAA_AAAA);
        assert_eq!(k[3], u64::MAX);
        // 3D: 21 bits per axis
        let k = morton_keys(&[[0.0; 3], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]);
        assert_eq!(k[1].count_ones(), 21);
        assert_eq!(k[2], k[1] << 2);
    }

    #[test]
    fn order_is_a_permutation_and_permute_round_trips() {
        let c = lattice(
            &Aabb::<2>::unit(),
            30,
            1.3,
            Distribution::Jitter {
                amplitude: 0.3,
                seed: 3,
            },
        )
        .unwrap();
        let order = morton_order(&c.positions);
        let mut seen = order.clone();
        seen.sort_unstable();
        assert!(seen.iter().enumerate().all(|(k, &i)| k == i as usize));
        let p = c.permuted(&order);
        assert_eq!(unpermute(&p.volumes, &order), c.volumes);
        assert_eq!(unpermute(&p.positions, &order), c.positions);
        let keys = morton_keys(&p.positions);
        assert!(keys.windows(2).all(|w| w[0] <= w[1]));
    }

    #[test]
    fn morton_order_restores_locality_of_a_shuffled_cloud() {
        let c = lattice(&Aabb::<2>::unit(), 100, 1.3, Distribution::Uniform).unwrap();
        let r = 2.0 * c.smoothing_length;
        let ordered = near_fraction(&c.positions, r);
        let shuffle = random_order(c.len(), 11);
        let mut check = shuffle.clone();
        check.sort_unstable();
        assert!(check.iter().enumerate().all(|(k, &i)| k == i as usize));
        let shuffled = c.permuted(&shuffle);
        let scattered = near_fraction(&shuffled.positions, r);
        let morton = shuffled.permuted(&morton_order(&shuffled.positions));
        let restored = near_fraction(&morton.positions, r);
        eprintln!(
            "near fraction: lattice {ordered:.3}, shuffled {scattered:.3}, morton {restored:.3}"
        );
        assert!(ordered > 0.99, "{ordered}");
        assert!(scattered < 0.15, "{scattered}");
        assert!(restored > 0.8, "{restored}");
    }
}
