//! Lattice clouds on a box, with boundary particles on the faces and optional distortion.

use super::{ParticleCloud, ParticleKind};
use crate::error::{Error, Result};
use crate::geometry::{Aabb, Point};
use rand::{Rng, SeedableRng};
use std::f64::consts::PI;

/// How interior lattice particles are displaced.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum Distribution {
    /// The lattice itself.
    Uniform,
    /// Each coordinate of each interior particle moves by $\varepsilon \Delta x \xi$,
    /// $\xi \sim U[-1, 1]$ i.i.d. (seeded, reproducible); boundary particles stay.
    Jitter {
        /// $\varepsilon$, in $[0, 0.5)$.
        amplitude: f64,
        /// Random seed.
        seed: u64,
    },
    /// The smooth FVCA-style map $x_k = \xi_k + \delta \prod_l \sin(2\pi \xi_l)$ in unit
    /// coordinates of the box, volumes $\det J \cdot \Delta V$ (docs/method.md §10).
    Smooth {
        /// $\delta$; the map must stay invertible ($\det J > 0$).
        amplitude: f64,
    },
}

impl Distribution {
    /// The name used in case files and tables.
    pub fn name(&self) -> &'static str {
        match self {
            Distribution::Uniform => "uniform",
            Distribution::Jitter { .. } => "jitter",
            Distribution::Smooth { .. } => "smooth",
        }
    }
}

impl std::fmt::Display for Distribution {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Distribution::Uniform => write!(f, "uniform"),
            Distribution::Jitter { amplitude, seed } => {
                write!(f, "jitter(eps={amplitude}, seed={seed})")
            }
            Distribution::Smooth { amplitude } => write!(f, "smooth(delta={amplitude})"),
        }
    }
}

/// At least 2 cells along the longest side, and $\kappa > 0$.
pub(super) fn check_resolution(n: usize, kappa: f64) -> Result<()> {
    if n < 2 {
        return Err(Error::parameter(
            "n",
            format!("need at least 2 cells per side, got {n}"),
        ));
    }
    if !(kappa.is_finite() && kappa > 0.0) {
        return Err(Error::parameter(
            "kappa",
            format!("must be positive, got {kappa}"),
        ));
    }
    Ok(())
}

/// A jitter amplitude in $[0, 0.5)$.
pub(super) fn check_jitter(amplitude: f64) -> Result<()> {
    match amplitude.is_finite() && (0.0..0.5).contains(&amplitude) {
        true => Ok(()),
        false => Err(Error::parameter(
            "amplitude",
            format!("jitter amplitude must be in [0, 0.5), got {amplitude}"),
        )),
    }
}

/// $\prod_k (c_k + 1)$, checked: at most `u32::MAX - 1` (the neighbour lists' indices).
pub(super) fn particle_count(cells: &[usize]) -> Result<usize> {
    let total = cells.iter().try_fold(1usize, |t, &c| {
        c.checked_add(1).and_then(|c| t.checked_mul(c))
    });
    match total {
        Some(t) if t < u32::MAX as usize => Ok(t),
        _ => Err(Error::parameter(
            "n",
            format!(
                "{} particles: more than the {} one run can index",
                cells
                    .iter()
                    .map(|c| format!("{}", *c as u128 + 1))
                    .collect::<Vec<_>>()
                    .join(" x "),
                u32::MAX - 1
            ),
        )),
    }
}

/// A lattice cloud on `domain` with spacing $\Delta x = L_{\max}/n$ (longest side), boundary
/// particles on every face (all Dirichlet), $h = \kappa \Delta x$.
///
/// Interior volumes are $\prod_k \Delta x_k$; particles on a face get half, on an edge a
/// quarter, at a corner an eighth (docs/method.md §2). Particles are numbered with axis 0 fastest.
///
/// # Errors
/// [`Error::InvalidParameter`] for `n < 2`, $\kappa \le 0$, $\varepsilon \notin [0, 0.5)$,
/// or a smooth map that folds ($\det J \le 0$ at a particle).
pub fn lattice<const D: usize>(
    domain: &Aabb<D>,
    n: usize,
    kappa: f64,
    distribution: Distribution,
) -> Result<ParticleCloud<D>> {
    check_resolution(n, kappa)?;
    let nodes = LatticeNodes::new(domain, n)?;
    super::check_memory::<D>(nodes.total, kappa)?;
    let mut cloud = nodes.cloud(0..nodes.total, kappa);
    nodes.distort(&mut cloud, distribution, |k| k)?;
    Ok(cloud)
}

/// The particles `indices` (ascending) of [`lattice`]`(domain, n, kappa, distribution)`, and
/// no other: the same positions, volumes and tags bit for bit, without generating the rest
/// (the jitter's random numbers are drawn at their place in the stream, ChaCha being
/// seekable). What one rank of a distributed run generates.
///
/// # Errors
/// As [`lattice`].
pub fn lattice_subset<const D: usize>(
    domain: &Aabb<D>,
    n: usize,
    kappa: f64,
    distribution: Distribution,
    indices: &[usize],
) -> Result<ParticleCloud<D>> {
    check_resolution(n, kappa)?;
    let nodes = LatticeNodes::new(domain, n)?;
    super::check_memory::<D>(indices.len(), kappa)?;
    let mut cloud = nodes.cloud(indices.iter().copied(), kappa);
    nodes.distort(&mut cloud, distribution, |k| indices[k])?;
    Ok(cloud)
}

/// The nodes of a box lattice, one at a time: what [`lattice`] places.
#[derive(Clone, Copy, Debug)]
pub struct LatticeNodes<const D: usize> {
    /// The box.
    pub domain: Aabb<D>,
    /// Cells per axis (nodes per axis: one more).
    pub cells: [usize; D],
    /// The spacing along each axis.
    pub dxk: [f64; D],
    /// $\Delta x = L_{\max}/n$.
    pub spacing: f64,
    /// The number of nodes.
    pub total: usize,
}

impl<const D: usize> LatticeNodes<D> {
    /// The lattice of `domain` with `n` cells along its longest side.
    ///
    /// # Errors
    /// Too many particles for one run's indices.
    pub fn new(domain: &Aabb<D>, n: usize) -> Result<Self> {
        let lengths = domain.lengths();
        let longest = lengths.iter().cloned().fold(0.0, f64::max);
        let spacing = longest / n as f64;
        let cells: [usize; D] =
            std::array::from_fn(|k| ((lengths[k] / spacing).round() as usize).max(1));
        Ok(Self {
            domain: *domain,
            cells,
            dxk: std::array::from_fn(|k| lengths[k] / cells[k] as f64),
            spacing,
            total: particle_count(&cells)?,
        })
    }

    /// The node coordinates of particle `idx` (axis 0 fastest).
    pub fn coords(&self, idx: usize) -> [usize; D] {
        let mut rest = idx;
        std::array::from_fn(|k| {
            let c = rest % (self.cells[k] + 1);
            rest /= self.cells[k] + 1;
            c
        })
    }

    /// The particle index of the node at `c`.
    pub fn index(&self, c: [usize; D]) -> usize {
        (0..D)
            .rev()
            .fold(0, |idx, k| idx * (self.cells[k] + 1) + c[k])
    }

    /// The number of interior nodes before the interior node `c` in particle order.
    fn interior_rank(&self, c: [usize; D]) -> u64 {
        (0..D).rev().fold(0u64, |r, k| {
            r * (self.cells[k] as u64 - 1) + (c[k] as u64 - 1)
        })
    }

    /// Position, volume and face tag of the node at `c`.
    fn node(&self, c: [usize; D]) -> (Point<D>, f64, u8) {
        let (mut p, mut v, mut tag) = ([0.0; D], 1.0, 0u8);
        for k in 0..D {
            let ik = c[k];
            p[k] = if ik == self.cells[k] {
                self.domain.max[k]
            } else {
                self.domain.min[k] + ik as f64 * self.dxk[k]
            };
            let mut f = self.dxk[k];
            if ik == 0 {
                tag |= 1 << (2 * k);
                f *= 0.5;
            }
            if ik == self.cells[k] {
                tag |= 1 << (2 * k + 1);
                f *= 0.5;
            }
            v *= f;
        }
        (p, v, tag)
    }

    /// The undistorted cloud of the particles `indices` (boundary particles Dirichlet).
    fn cloud(&self, indices: impl ExactSizeIterator<Item = usize>, kappa: f64) -> ParticleCloud<D> {
        let n = indices.len();
        let mut positions = Vec::with_capacity(n);
        let mut volumes = Vec::with_capacity(n);
        let mut kinds = Vec::with_capacity(n);
        let mut faces = Vec::with_capacity(n);
        for idx in indices {
            let (p, v, tag) = self.node(self.coords(idx));
            positions.push(p);
            volumes.push(v);
            kinds.push(match tag {
                0 => ParticleKind::Interior,
                _ => ParticleKind::Dirichlet,
            });
            faces.push(tag);
        }
        ParticleCloud {
            positions,
            volumes,
            kinds,
            faces,
            domain: self.domain,
            spacing: self.spacing,
            smoothing_length: kappa * self.spacing,
            smoothing_lengths: None,
            surface: None,
        }
    }

    /// Applies `distribution` to `cloud`, whose particle `k` is the lattice's `index(k)`
    /// (ascending).
    fn distort(
        &self,
        cloud: &mut ParticleCloud<D>,
        distribution: Distribution,
        index: impl Fn(usize) -> usize,
    ) -> Result<()> {
        match distribution {
            Distribution::Uniform => Ok(()),
            Distribution::Jitter { amplitude, seed } => {
                check_jitter(amplitude)?;
                self.jitter(cloud, amplitude, seed, index);
                Ok(())
            }
            Distribution::Smooth { amplitude } => self.smooth(cloud, amplitude, index),
        }
    }

    /// Moves each interior particle by $\varepsilon\,\Delta x_k\,\xi_k$, $\xi_k \sim U[-1, 1]$:
    /// one seeded stream, $D$ draws per interior particle in particle order. A particle's draws
    /// are found by their place in it (ChaCha is seekable), so any ascending subset of the
    /// particles moves exactly as in the whole lattice; a run of consecutive interior particles
    /// reads the stream without seeking.
    fn jitter(
        &self,
        cloud: &mut ParticleCloud<D>,
        amplitude: f64,
        seed: u64,
        index: impl Fn(usize) -> usize,
    ) {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut next = 0u128;
        for (k, (p, &tag)) in cloud.positions.iter_mut().zip(&cloud.faces).enumerate() {
            if tag != 0 {
                continue;
            }
            // each draw is one u64, two 32-bit words of the stream; a seek refills the
            // generator's buffer, so only where particles were skipped
            let draw = D as u128 * self.interior_rank(self.coords(index(k))) as u128;
            if draw != next {
                rng.set_word_pos(2 * draw);
            }
            next = draw + D as u128;
            for axis in 0..D {
                let xi: f64 = rng.random_range(-1.0..=1.0);
                p[axis] += amplitude * self.dxk[axis] * xi;
            }
        }
    }

    /// The smooth map of the particles (see [`smooth_displacement`]), volumes scaled by
    /// $\det J$; particle `k` is named in errors by `index(k)`.
    fn smooth(
        &self,
        cloud: &mut ParticleCloud<D>,
        amplitude: f64,
        index: impl Fn(usize) -> usize,
    ) -> Result<()> {
        if !amplitude.is_finite() {
            return Err(Error::parameter(
                "amplitude",
                "smooth amplitude must be finite",
            ));
        }
        let (domain, lengths) = (&self.domain, self.domain.lengths());
        for (k, (p, v)) in cloud
            .positions
            .iter_mut()
            .zip(cloud.volumes.iter_mut())
            .enumerate()
        {
            let s: Point<D> = std::array::from_fn(|k| (p[k] - domain.min[k]) / lengths[k]);
            let (d, det) = smooth_displacement(&s, amplitude);
            if det <= 0.0 {
                let i = index(k);
                return Err(Error::parameter(
                    "amplitude",
                    format!(
                        "smooth map with delta = {amplitude} folds at particle {i} (det J = {det:.3}); use |delta| < 1/(2 pi D)"
                    ),
                ));
            }
            for k in 0..D {
                p[k] = domain.min[k] + lengths[k] * (s[k] + d);
            }
            *v *= det;
        }
        Ok(())
    }
}

/// $d(s) = \delta \prod_l \sin(2\pi s_l)$ and $\det J = 1 + \sum_j \partial_j d$.
fn smooth_displacement<const D: usize>(s: &Point<D>, delta: f64) -> (f64, f64) {
    let sin: [f64; D] = std::array::from_fn(|k| (2.0 * PI * s[k]).sin());
    let cos: [f64; D] = std::array::from_fn(|k| (2.0 * PI * s[k]).cos());
    let d = delta * sin.iter().product::<f64>();
    let mut div = 0.0;
    for j in 0..D {
        let mut t = 2.0 * PI * delta * cos[j];
        for (l, sl) in sin.iter().enumerate() {
            if l != j {
                t *= sl;
            }
        }
        div += t;
    }
    (d, 1.0 + div)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_subset_is_the_lattice_restricted_bit_for_bit() {
        fn check<const D: usize>(n: usize, d: Distribution) {
            let b = Aabb::<D> {
                min: [0.0; D],
                max: std::array::from_fn(|k| 1.0 + 0.5 * k as f64),
            };
            let full = lattice::<D>(&b, n, 1.3, d).unwrap();
            let pick: Vec<usize> = (0..full.len())
                .filter(|i| i % 7 == 3 || i % 11 == 0)
                .collect();
            let part = lattice_subset::<D>(&b, n, 1.3, d, &pick).unwrap();
            assert_eq!(part.len(), pick.len());
            for (k, &i) in pick.iter().enumerate() {
                assert_eq!(part.positions[k], full.positions[i], "{d} particle {i}");
                assert_eq!(part.volumes[k], full.volumes[i]);
                assert_eq!(
                    (part.kinds[k], part.faces[k]),
                    (full.kinds[i], full.faces[i])
                );
            }
            assert_eq!(part.smoothing_length, full.smoothing_length);
        }
        let jitter = Distribution::Jitter {
            amplitude: 0.3,
            seed: 5,
        };
        for d in [
            Distribution::Uniform,
            jitter,
            Distribution::Smooth { amplitude: 0.05 },
        ] {
            check::<1>(30, d);
            check::<2>(17, d);
            check::<3>(9, d);
        }
    }

    #[test]
    fn lattice_counts_tags_and_volumes() {
        let c = lattice::<2>(&Aabb::unit(), 10, 1.3, Distribution::Uniform).unwrap();
        assert_eq!(c.len(), 121);
        assert_eq!(c.interior().len(), 81);
        let total: f64 = c.volumes.iter().sum();
        assert!(
            (total - 1.0).abs() < 1e-14,
            "volumes sum to the area: {total}"
        );
        assert!((c.smoothing_length - 0.13).abs() < 1e-15);
        // corner (0,0) has left and bottom tags and a quarter volume
        assert_eq!(c.faces[0], 0b0101);
        assert!((c.volumes[0] - 0.0025).abs() < 1e-16);
        let c3 = lattice::<3>(&Aabb::unit(), 4, 1.3, Distribution::Uniform).unwrap();
        let total: f64 = c3.volumes.iter().sum();
        assert!((total - 1.0).abs() < 1e-14);
        let c1 = lattice::<1>(&Aabb::unit(), 8, 1.3, Distribution::Uniform).unwrap();
        assert_eq!(c1.len(), 9);
    }

    #[test]
    fn non_square_box_keeps_the_longest_side_spacing() {
        let b = Aabb::new([0.0, 0.0], [2.0, 1.0]).unwrap();
        let c = lattice::<2>(&b, 20, 1.3, Distribution::Uniform).unwrap();
        assert_eq!(c.len(), 21 * 11);
        assert!((c.spacing - 0.1).abs() < 1e-15);
        let total: f64 = c.volumes.iter().sum();
        assert!((total - 2.0).abs() < 1e-13);
    }

    #[test]
    fn jitter_is_seeded_bounded_and_leaves_the_boundary() {
        let d = Distribution::Jitter {
            amplitude: 0.3,
            seed: 7,
        };
        let a = lattice::<2>(&Aabb::unit(), 10, 1.3, d).unwrap();
        let b = lattice::<2>(&Aabb::unit(), 10, 1.3, d).unwrap();
        let u = lattice::<2>(&Aabb::unit(), 10, 1.3, Distribution::Uniform).unwrap();
        assert_eq!(a.positions, b.positions);
        let mut moved = 0;
        for i in 0..a.len() {
            for k in 0..2 {
                let dev = (a.positions[i][k] - u.positions[i][k]).abs();
                assert!(dev <= 0.3 * 0.1 + 1e-15);
                if a.faces[i] != 0 {
                    assert_eq!(dev, 0.0);
                } else if dev > 0.0 {
                    moved += 1;
                }
            }
        }
        assert!(moved > 150);
        let c = lattice::<2>(
            &Aabb::unit(),
            10,
            1.3,
            Distribution::Jitter {
                amplitude: 0.3,
                seed: 8,
            },
        )
        .unwrap();
        assert_ne!(a.positions, c.positions);
        assert!(lattice::<2>(
            &Aabb::unit(),
            10,
            1.3,
            Distribution::Jitter {
                amplitude: 0.6,
                seed: 1
            }
        )
        .is_err());
    }

    #[test]
    fn smooth_map_keeps_boundary_and_total_volume() {
        let c = lattice::<2>(
            &Aabb::unit(),
            40,
            1.3,
            Distribution::Smooth { amplitude: 0.1 },
        )
        .unwrap();
        for i in 0..c.len() {
            if c.faces[i] != 0 {
                let p = c.positions[i];
                assert!(c.domain.distance_to_boundary(&p).abs() < 1e-15, "{p:?}");
            }
        }
        // the volumes integrate det J, whose mean over the box is 1
        let total: f64 = c.volumes.iter().sum();
        assert!((total - 1.0).abs() < 1e-10, "{total}");
        assert!(lattice::<2>(
            &Aabb::unit(),
            10,
            1.3,
            Distribution::Smooth { amplitude: 0.3 }
        )
        .is_err());
    }
}
