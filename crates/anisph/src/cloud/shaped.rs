//! Lattice clouds in any domain ([`crate::domain::Geometry`]): boundary particles on the
//! boundary with normals and part names, a lattice inside kept half a spacing from it
//! (docs/method.md §8.5).

use super::generate::{check_jitter, check_resolution, particle_count, Distribution};
use super::{ParticleCloud, ParticleKind, Surface};
use crate::domain::{neighbourhood, BoundarySample, Geometry, SampleGrid};
use crate::error::{Error, Result};
use crate::geometry::{lattice_index, norm, sub, Point};
use rand::{Rng, SeedableRng};
use std::collections::HashMap;

/// Interior particles are at least this many spacings from the boundary.
const CLEARANCE: f64 = 0.5;
/// Lattice particles farther than this many spacings inside keep their cell, $\Delta x^D$
/// (their neighbours are all lattice particles, so that is their Voronoi cell); the others
/// share the rest of the domain by nearest particle (see [`layer_volumes`]).
const DEEP: f64 = 2.0;

/// Sub-samples per spacing and axis in the quadrature of the layer's volumes (even, so that no
/// sample lies on a face of the lattice, where a box's face may be).
const SUBSAMPLES: usize = 4;

/// A cloud in `geometry` with spacing $\Delta x = L_{\max}/n$ ($L_{\max}$ the longest side of
/// its bounding box), $h = \kappa\Delta x$: the boundary samples of
/// [`Geometry::boundary`] (all Dirichlet until the boundary conditions say otherwise, face tag
/// `1 << part`), and the nodes of the bounding box's lattice that lie inside, at least
/// $\Delta x/2$ from the boundary and from every boundary particle, after the jitter if any.
/// Volumes: $\Delta x^D$ for the lattice particles whose cell is their Voronoi cell (deep
/// inside, or unjittered with a particle at every neighbouring node); the rest of the domain is
/// divided among the other particles by nearest particle (a Voronoi partition clipped to the
/// domain, measured on a sub-lattice of spacing $\Delta x/4$), so that
/// $\sum V \approx |\Omega|$. Particles are numbered along a Morton curve.
///
/// # Errors
/// [`Error::InvalidParameter`] for `n < 2`, $\kappa \le 0$, a jitter amplitude outside
/// $[0, 0.5)$, the smooth map (defined on boxes only), or a spacing so coarse that the domain
/// has fewer than $D + 1$ particles inside; and the memory check.
pub fn shaped_lattice<const D: usize>(
    geometry: &Geometry<D>,
    n: usize,
    kappa: f64,
    distribution: Distribution,
) -> Result<ParticleCloud<D>> {
    check_resolution(n, kappa)?;
    let bounds = *geometry.bounds();
    let spacing = bounds.lengths().iter().cloned().fold(0.0, f64::max) / n as f64;
    let cells: [usize; D] =
        std::array::from_fn(|k| ((bounds.lengths()[k] / spacing).ceil() as usize).max(1));
    super::check_memory::<D>(particle_count(&cells)?, kappa)?;
    let boundary = geometry.boundary(spacing);
    let lattice = inner_lattice(geometry, &cells, spacing, &boundary, distribution)?;
    if boundary.is_empty() && lattice.is_empty() {
        return Err(Error::parameter(
            "domain",
            format!(
                "the domain `{}` has no interior: no point of its bounding box's lattice is inside (its parts do not overlap, or the sdf is positive everywhere)",
                geometry.describe()
            ),
        ));
    }
    if lattice.len() < D + 1 {
        return Err(Error::parameter(
            "n",
            format!(
                "spacing {spacing:.3e} is too coarse for the domain `{}`: {} particle(s) inside; increase n",
                geometry.describe(),
                lattice.len()
            ),
        ));
    }
    let mut positions: Vec<Point<D>> = boundary.iter().map(|s| s.position).collect();
    positions.extend(lattice.iter().map(|p| p.position));
    let volumes = volumes(geometry, &boundary, &lattice, spacing);
    let nb = boundary.len();
    let total = positions.len();
    let cloud = ParticleCloud {
        volumes,
        kinds: (0..total)
            .map(|i| {
                if i < nb {
                    ParticleKind::Dirichlet
                } else {
                    ParticleKind::Interior
                }
            })
            .collect(),
        faces: (0..total)
            .map(|i| if i < nb { 1u8 << boundary[i].part } else { 0 })
            .collect(),
        positions,
        domain: bounds,
        spacing,
        smoothing_length: kappa * spacing,
        smoothing_lengths: None,
        surface: Some(Surface::of_boundary(geometry, &boundary, total)),
    };
    Ok(cloud.permuted(&super::morton_order(&cloud.positions)))
}

/// A lattice particle inside the domain: its position and whether its lattice node is deep
/// inside (it keeps the node's cell as its volume).
struct LatticeParticle<const D: usize> {
    position: Point<D>,
    node: Point<D>,
    deep: bool,
}

/// The lattice nodes of the bounding box (jittered if asked) inside the domain, at least
/// [`CLEARANCE`] spacings from its boundary and from the boundary particles.
fn inner_lattice<const D: usize>(
    geometry: &Geometry<D>,
    cells: &[usize; D],
    dx: f64,
    boundary: &[BoundarySample<D>],
    distribution: Distribution,
) -> Result<Vec<LatticeParticle<D>>> {
    let mut rng = match distribution {
        Distribution::Uniform => None,
        Distribution::Jitter { amplitude, seed } => {
            check_jitter(amplitude)?;
            Some((amplitude, rand_chacha::ChaCha8Rng::seed_from_u64(seed)))
        }
        Distribution::Smooth { .. } => {
            return Err(Error::parameter(
                "distribution",
                "the smooth map is defined on a box; use uniform or jitter in a shaped domain",
            ))
        }
    };
    let mut near_boundary = SampleGrid::new(CLEARANCE * dx);
    for s in boundary {
        near_boundary.insert(s.position);
    }
    let min = geometry.bounds().min;
    let nodes: [usize; D] = cells.map(|c| c + 1);
    let mut out = Vec::new();
    for idx in 0..nodes.iter().product() {
        let i = lattice_index(idx, &nodes);
        let node: Point<D> = std::array::from_fn(|k| min[k] + i[k] as f64 * dx);
        let mut position = node;
        if let Some((amplitude, rng)) = rng.as_mut() {
            for p in position.iter_mut() {
                let xi: f64 = rng.random_range(-1.0..=1.0);
                *p += *amplitude * dx * xi;
            }
        }
        out.push((node, position));
    }
    use rayon::prelude::*;
    Ok(out
        .into_par_iter()
        .filter_map(|(node, position)| {
            let phi = geometry.distance(&position);
            // a boundary particle is on the boundary: none is nearer than |phi| (up to the
            // estimate of an ellipsoid's or a formula's distance, hence the margin)
            let clear =
                phi < -CLEARANCE * dx && (phi < -2.0 * dx || !near_boundary.has_near(&position));
            clear.then(|| LatticeParticle {
                position,
                node,
                deep: match position == node {
                    true => phi,
                    false => geometry.distance(&node),
                } < -DEEP * dx,
            })
        })
        .collect())
}

/// Boundary particles first, then the lattice particles, as in [`shaped_lattice`]. A lattice
/// particle keeps its cell, $\Delta x^D$, if it is deep inside, or if it and every lattice
/// node around it (3^D) hold a particle at the node (no jitter): then that cell is its Voronoi
/// cell. The rest of the domain goes to the others by [`layer_volumes`].
fn volumes<const D: usize>(
    geometry: &Geometry<D>,
    boundary: &[BoundarySample<D>],
    lattice: &[LatticeParticle<D>],
    dx: f64,
) -> Vec<f64> {
    let key = |x: &Point<D>| cell_key(geometry, dx, x);
    let at_node: std::collections::HashSet<[i64; D]> = lattice
        .iter()
        .filter(|p| p.position == p.node)
        .map(|p| key(&p.node))
        .collect();
    let surrounded = |p: &LatticeParticle<D>| {
        let c = key(&p.node);
        p.position == p.node && neighbourhood(&c, 1).all(|k| at_node.contains(&k))
    };
    let cell = dx.powi(D as i32);
    let whole: Vec<bool> = lattice.iter().map(|p| p.deep || surrounded(p)).collect();
    let mut v: Vec<f64> = vec![0.0; boundary.len()];
    v.extend(whole.iter().map(|&w| if w { cell } else { 0.0 }));
    // boundary particles never keep a whole cell
    let keeps_cell = |i: usize| i >= boundary.len() && whole[i - boundary.len()];
    let layer: Vec<(usize, Point<D>)> = boundary
        .iter()
        .map(|s| s.position)
        .chain(lattice.iter().map(|p| p.position))
        .enumerate()
        .filter(|(i, _)| !keeps_cell(*i))
        .collect();
    let covered: Vec<[i64; D]> = lattice
        .iter()
        .zip(&whole)
        .filter(|(_, &w)| w)
        .map(|(p, _)| key(&p.node))
        .collect();
    for (i, share) in layer_volumes(geometry, &layer, &covered, dx) {
        v[i] += share;
    }
    v
}

/// The part of the domain outside the `covered` lattice cells (keys of their nodes), divided
/// among `layer` by nearest particle: the midpoint rule on a sub-lattice of spacing
/// $\Delta x/4$ over every other lattice cell that may meet the domain. Returns (particle,
/// volume) pairs.
fn layer_volumes<const D: usize>(
    geometry: &Geometry<D>,
    layer: &[(usize, Point<D>)],
    covered: &[[i64; D]],
    dx: f64,
) -> Vec<(usize, f64)> {
    use rayon::prelude::*;
    let min = geometry.bounds().min;
    let key = |x: &Point<D>| cell_key(geometry, dx, x);
    let covered: std::collections::HashSet<[i64; D]> = covered.iter().copied().collect();
    let mut by_cell: HashMap<[i64; D], Vec<usize>> = HashMap::new();
    for (slot, (_, x)) in layer.iter().enumerate() {
        by_cell.entry(key(x)).or_default().push(slot);
    }
    let cells: [i64; D] =
        std::array::from_fn(|k| (geometry.bounds().lengths()[k] / dx).ceil() as i64 + 1);
    let step = dx / SUBSAMPLES as f64;
    let weight = step.powi(D as i32);
    // one cell more on each side than the lattice's nodes
    let width: [usize; D] = cells.map(|c| c as usize + 2);
    // samples are counted, not their volumes summed: integer sums do not depend on how the
    // threads split the cells, so the cloud is the same for any thread count
    let shares = (0..width.iter().product::<usize>())
        .into_par_iter()
        .fold(
            || vec![0u64; layer.len()],
            |mut shares, idx| {
                let i = lattice_index(idx, &width);
                let c: [i64; D] = std::array::from_fn(|k| i[k] as i64 - 1);
                let centre: Point<D> = std::array::from_fn(|k| min[k] + c[k] as f64 * dx);
                if covered.contains(&c) {
                    return shares;
                }
                let phi = geometry.distance(&centre);
                if phi > dx {
                    return shares;
                }
                // the cell's half-diagonal is sqrt(D)/2 dx: farther inside, no sample is outside
                // (with a margin for the estimated distances of ellipsoids and formulas)
                let whole = phi < -0.75 * (D as f64).sqrt() * dx;
                // the particles of the cells one step away: every particle within REACH of a
                // sample of this cell
                let candidates: Vec<usize> = neighbourhood(&c, 1)
                    .filter_map(|k| by_cell.get(&k))
                    .flatten()
                    .copied()
                    .collect();
                for s in 0..SUBSAMPLES.pow(D as u32) {
                    let j = lattice_index(s, &[SUBSAMPLES; D]);
                    let x: Point<D> =
                        std::array::from_fn(|k| centre[k] + (j[k] as f64 + 0.5) * step - 0.5 * dx);
                    if !whole && geometry.distance(&x) >= 0.0 {
                        continue;
                    }
                    let near = closest(&candidates, layer, &x)
                        .filter(|&(d, _)| d <= REACH * dx)
                        .or_else(|| nearest(&by_cell, layer, &x, &c));
                    if let Some((_, slot)) = near {
                        shares[slot] += 1;
                    }
                }
                shares
            },
        )
        .reduce(
            || vec![0u64; layer.len()],
            |mut a, b| {
                a.iter_mut().zip(b).for_each(|(a, b)| *a += b);
                a
            },
        );
    layer
        .iter()
        .zip(shares)
        .map(|((i, _), count)| (*i, count as f64 * weight))
        .collect()
}

/// The lattice cell (the key of its node) that holds `x`.
fn cell_key<const D: usize>(geometry: &Geometry<D>, dx: f64, x: &Point<D>) -> [i64; D] {
    let min = geometry.bounds().min;
    std::array::from_fn(|k| ((x[k] - min[k]) / dx).round() as i64)
}

/// Half the width of the searched cells less the samples' largest offset from their cell's
/// centre (3/8): a particle this close to a sample is among its cell's candidates.
const REACH: f64 = 1.5 - 0.375;

/// The nearest of `slots` to `x`, with its distance.
fn closest<const D: usize>(
    slots: &[usize],
    layer: &[(usize, Point<D>)],
    x: &Point<D>,
) -> Option<(f64, usize)> {
    let mut best: Option<(f64, usize)> = None;
    for &slot in slots {
        let p = &layer[slot].1;
        let d = norm(&sub(p, x));
        if best.is_none_or(|(b, _)| d < b) {
            best = Some((d, slot));
        }
    }
    best
}

/// The layer particle nearest `x` (in lattice cell `c`) among the cells two steps away, for
/// a sample with no candidate within [`REACH`].
fn nearest<const D: usize>(
    by_cell: &HashMap<[i64; D], Vec<usize>>,
    layer: &[(usize, Point<D>)],
    x: &Point<D>,
    c: &[i64; D],
) -> Option<(f64, usize)> {
    let slots: Vec<usize> = neighbourhood(c, 2)
        .filter_map(|k| by_cell.get(&k))
        .flatten()
        .copied()
        .collect();
    closest(&slots, layer, x)
}
