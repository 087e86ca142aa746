//! Is the cloud what its kinds say? An interior particle is one whose kernel support is full of
//! particles; one on a boundary that nobody marked sees its support cut (docs/method.md §8.4).
//! Two checks, on the neighbour list, before any operator is built:
//!
//! * **a cut support**: an interior particle is on an unmarked surface when its Shepard sum
//!   over its neighbours $\sum_{J \ne I} V_J W_{IJ}$ is below [`INCOMPLETE_SUPPORT`] times a full
//!   support's (the cloud's 90th percentile; about 1/2 of it on a flat boundary, 1/4 at a
//!   corner; relative, so a file's volumes need only be consistent) *and* no neighbour lies within
//!   60° of the direction the support is missing, $-\sum_J V_J W_{IJ}(x_J - x_I)$ (the
//!   free-surface test of SPH: a particle next to a marked boundary has those boundary
//!   particles there, and its lower sum is the boundary's, not a hole in the cloud);
//! * **connectivity**: the graph of the neighbour pairs has one component; a cluster of
//!   particles that no support reaches does not interact with the rest.

use crate::cloud::{ParticleCloud, ParticleKind};
use crate::error::{Error, Result};
use crate::geometry::{norm, sub};
use crate::kernel::{Kernel, KernelKind};
use crate::neighbours::NeighbourList;
use rayon::prelude::*;

/// The Shepard sum, over a full support's, below which an interior particle is examined for
/// an empty side ([`check_support`]). A flat face gives about 0.5; interior particles next to a
/// marked boundary, and on jittered clouds with a small kappa, go far lower, which is why the
/// sum alone cannot decide.
pub const INCOMPLETE_SUPPORT: f64 = 0.8;

/// cos 60°: a neighbour within 60° of the missing direction shows that side is not empty.
const CONE: f64 = 0.5;

/// The Shepard sum of every particle over its neighbours, $\sum_{J \ne I} V_J W_{IJ}$ (without
/// its own term, which is the same for every particle and would hide a cut support when h is
/// small beside the spacing).
pub fn shepard_sums<const D: usize>(
    cloud: &ParticleCloud<D>,
    neighbours: &NeighbourList,
    kernel: &KernelKind,
) -> Vec<f64> {
    zeroth_and_first_moments(cloud, neighbours, kernel)
        .into_iter()
        .map(|(sum, _)| sum)
        .collect()
}

/// Per particle, over its neighbours: the Shepard sum $\sum_J V_J W_{IJ}$ and the first moment
/// $\sum_J V_J W_{IJ}(x_J - x_I)$, in one pass over the pairs.
fn zeroth_and_first_moments<const D: usize>(
    cloud: &ParticleCloud<D>,
    neighbours: &NeighbourList,
    kernel: &KernelKind,
) -> Vec<(f64, [f64; D])> {
    (0..cloud.len())
        .into_par_iter()
        .map(|i| {
            let x = &cloud.positions[i];
            let mut sum = 0.0;
            let mut moment = [0.0; D];
            for &j in neighbours.row(i) {
                let d = sub(&cloud.positions[j as usize], x);
                let h = cloud.pair_smoothing_length(i, j as usize);
                let w = cloud.volumes[j as usize] * kernel.value::<D>(norm(&d), h);
                sum += w;
                for k in 0..D {
                    moment[k] += w * d[k];
                }
            }
            (sum, moment)
        })
        .collect()
}

/// Checks that no interior particle has an incomplete support (unless `allow_incomplete`) and
/// that the cloud is connected.
///
/// # Errors
/// [`Error::IncompleteSupport`] naming the count and the particle with the smallest sum;
/// [`Error::DisconnectedCloud`] naming the clusters' sizes and a particle of the smaller one.
pub fn check_support<const D: usize>(
    cloud: &ParticleCloud<D>,
    neighbours: &NeighbourList,
    kernel: &KernelKind,
    allow_incomplete: bool,
) -> Result<()> {
    check_connected(cloud, neighbours)?;
    if allow_incomplete {
        return Ok(());
    }
    let all: Vec<usize> = (0..cloud.len()).collect();
    check_support_of(cloud, neighbours, kernel, &all)
}

/// The incomplete-support half of [`check_support`] for the particles `among` only (a
/// distributed solve's owned particles: its ghosts at the halo's edge have cut supports by
/// construction, and its cloud need not be connected). The full support's sum is taken over
/// `among`.
///
/// # Errors
/// [`Error::IncompleteSupport`] as [`check_support`].
pub fn check_support_of<const D: usize>(
    cloud: &ParticleCloud<D>,
    neighbours: &NeighbourList,
    kernel: &KernelKind,
    among: &[usize],
) -> Result<()> {
    if among.is_empty() {
        return Ok(());
    }
    let moments = zeroth_and_first_moments(cloud, neighbours, kernel);
    let sums: Vec<f64> = moments.iter().map(|m| m.0).collect();
    let own: Vec<f64> = among.iter().map(|&i| sums[i]).collect();
    let full = full_support_sum(&own);
    let incomplete: Vec<usize> = among
        .par_iter()
        .copied()
        .filter(|&i| cloud.kinds[i] == ParticleKind::Interior)
        .filter(|&i| sums[i] < INCOMPLETE_SUPPORT * full)
        .filter(|&i| has_an_empty_side(cloud, neighbours, i, &moments[i].1))
        .collect();
    let Some(&worst) = incomplete
        .iter()
        .min_by(|&&a, &&b| sums[a].total_cmp(&sums[b]))
    else {
        return Ok(());
    };
    Err(Error::IncompleteSupport {
        count: incomplete.len(),
        particle: worst,
        position: cloud.positions[worst].to_vec(),
        ratio: sums[worst] / full,
    })
}

/// The sum of a full support: the 90th percentile of the cloud's sums (on a small cloud most
/// particles are near a boundary, so the median is not a full support).
fn full_support_sum(sums: &[f64]) -> f64 {
    let mut sums = sums.to_vec();
    let k = (sums.len() * 9 / 10).min(sums.len() - 1);
    *sums.select_nth_unstable_by(k, f64::total_cmp).1
}

/// No neighbour of `i` within 60° of $-$`moment` (its first moment), the direction in which its
/// support lacks particles.
fn has_an_empty_side<const D: usize>(
    cloud: &ParticleCloud<D>,
    neighbours: &NeighbourList,
    i: usize,
    moment: &[f64; D],
) -> bool {
    let x = &cloud.positions[i];
    let size = norm(moment);
    if size == 0.0 {
        return false;
    }
    neighbours.row(i).iter().all(|&j| {
        let d = sub(&cloud.positions[j as usize], x);
        let along: f64 = (0..D).map(|k| -moment[k] * d[k]).sum::<f64>() / size;
        along <= CONE * norm(&d)
    })
}

/// One component in the graph of the neighbour pairs (union-find; every set's root is its
/// smallest particle, so a row's root is found once and follows its unions).
fn check_connected<const D: usize>(
    cloud: &ParticleCloud<D>,
    neighbours: &NeighbourList,
) -> Result<()> {
    let n = cloud.len();
    let mut parent: Vec<usize> = (0..n).collect();
    fn root(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    for i in 0..n {
        let mut a = root(&mut parent, i);
        for &j in neighbours.row(i) {
            let b = root(&mut parent, j as usize);
            if a != b {
                parent[a.max(b)] = a.min(b);
                a = a.min(b);
            }
        }
    }
    let mut sizes = std::collections::BTreeMap::<usize, usize>::new();
    for i in 0..n {
        *sizes.entry(root(&mut parent, i)).or_default() += 1;
    }
    if sizes.len() <= 1 {
        return Ok(());
    }
    let mut clusters: Vec<(usize, usize)> = sizes.into_iter().map(|(r, s)| (s, r)).collect();
    clusters.sort_by(|a, b| b.cmp(a));
    let (_, smallest_root) = *clusters.last().expect("two or more clusters");
    let particle = (0..n)
        .find(|&i| root(&mut parent, i) == smallest_root)
        .expect("a cluster has a particle");
    Err(Error::DisconnectedCloud {
        sizes: clusters.iter().map(|c| c.0).collect(),
        particle,
        position: cloud.positions[particle].to_vec(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cloud::{lattice, Distribution};
    use crate::geometry::Aabb;
    use crate::neighbours::cell_grid;

    /// The smallest Shepard sum of an interior particle over a full support's.
    fn lowest_interior_ratio<const D: usize>(n: usize, kappa: f64, dist: Distribution) -> f64 {
        let cloud = lattice(&Aabb::<D>::unit(), n, kappa, dist).unwrap();
        let kernel = KernelKind::CubicSpline;
        let nl = cell_grid(&cloud.positions, kernel.support() * cloud.smoothing_length);
        check_support(&cloud, &nl, &kernel, false).unwrap();
        let sums = shepard_sums(&cloud, &nl, &kernel);
        let full = full_support_sum(&sums);
        (0..cloud.len())
            .filter(|&i| cloud.kinds[i] == ParticleKind::Interior)
            .map(|i| sums[i] / full)
            .fold(f64::INFINITY, f64::min)
    }

    #[test]
    fn clusters_numbered_across_each_other_are_counted_and_named() {
        // three clusters, their particles interleaved in the numbering: {0, 2, 5}, {1, 4},
        // {3, 6, 7}; the smallest one is named by its first particle
        let xs = [0.0, 10.0, 0.1, 20.0, 10.1, 0.2, 20.1, 20.2];
        let mut cloud = lattice(&Aabb::<1>::unit(), xs.len() - 1, 1.3, Distribution::Uniform)
            .expect("a lattice");
        assert_eq!(cloud.len(), xs.len());
        cloud.positions = xs.iter().map(|&x| [x]).collect();
        let nl = crate::neighbours::brute_force(&cloud.positions, 0.15);
        match check_connected(&cloud, &nl) {
            Err(Error::DisconnectedCloud {
                sizes, particle, ..
            }) => assert_eq!((sizes, particle), (vec![3, 3, 2], 1)),
            other => panic!("expected three clusters, got {other:?}"),
        }
        cloud.positions[1] = [0.3];
        cloud.positions[4] = [20.3];
        let nl = crate::neighbours::brute_force(&cloud.positions, 0.15);
        assert!(matches!(
            check_connected(&cloud, &nl),
            Err(Error::DisconnectedCloud { ref sizes, .. }) if sizes == &vec![4, 4]
        ));
        let joined: Vec<f64> = (0..8).map(|i| i as f64 * 0.1).collect();
        cloud.positions = joined.iter().map(|&x| [x]).collect();
        let nl = crate::neighbours::brute_force(&cloud.positions, 0.15);
        assert!(check_connected(&cloud, &nl).is_ok());
    }

    #[test]
    fn no_generated_cloud_has_an_incomplete_interior_support() {
        // check_support must pass on every cloud anisph generates
        let mut lowest = f64::INFINITY;
        for kappa in [1.0, 1.3, 1.6, 2.0] {
            for dist in [
                Distribution::Uniform,
                Distribution::Jitter {
                    amplitude: 0.1,
                    seed: 3,
                },
                Distribution::Jitter {
                    amplitude: 0.3,
                    seed: 3,
                },
                Distribution::Jitter {
                    amplitude: 0.45,
                    seed: 3,
                },
                Distribution::Smooth { amplitude: 0.05 },
                Distribution::Smooth { amplitude: 0.1 },
            ] {
                let r = [
                    lowest_interior_ratio::<1>(40, kappa, dist),
                    lowest_interior_ratio::<2>(24, kappa, dist),
                    lowest_interior_ratio::<3>(10, kappa, dist),
                ];
                eprintln!("kappa {kappa} {dist:?}: {r:.3?}");
                lowest = r.into_iter().fold(lowest, f64::min);
            }
        }
        // the sums alone would flag many of these (jitter at kappa 1 goes below 0.1): the
        // empty-side test is what clears them
        eprintln!("lowest {lowest:.3}");
    }
}
