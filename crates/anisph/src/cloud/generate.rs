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
    let lengths = domain.lengths();
    let longest = lengths.iter().cloned().fold(0.0, f64::max);
    let spacing = longest / n as f64;
    let cells: [usize; D] =
        std::array::from_fn(|k| ((lengths[k] / spacing).round() as usize).max(1));
    let dxk: [f64; D] = std::array::from_fn(|k| lengths[k] / cells[k] as f64);
    let total = particle_count(&cells)?;
    super::check_memory::<D>(total, kappa)?;

    let mut positions = Vec::with_capacity(total);
    let mut volumes = Vec::with_capacity(total);
    let mut kinds = Vec::with_capacity(total);
    let mut faces = Vec::with_capacity(total);
    for idx in 0..total {
        let mut rest = idx;
        let mut p = [0.0; D];
        let mut v = 1.0;
        let mut tag = 0u8;
        for k in 0..D {
            let ik = rest % (cells[k] + 1);
            rest /= cells[k] + 1;
            p[k] = if ik == cells[k] {
                domain.max[k]
            } else {
                domain.min[k] + ik as f64 * dxk[k]
            };
            let mut f = dxk[k];
            if ik == 0 {
                tag |= 1 << (2 * k);
                f *= 0.5;
            }
            if ik == cells[k] {
                tag |= 1 << (2 * k + 1);
                f *= 0.5;
            }
            v *= f;
        }
        positions.push(p);
        volumes.push(v);
        kinds.push(if tag == 0 {
            ParticleKind::Interior
        } else {
            ParticleKind::Dirichlet
        });
        faces.push(tag);
    }

    match distribution {
        Distribution::Uniform => {}
        Distribution::Jitter { amplitude, seed } => {
            check_jitter(amplitude)?;
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            for (p, &tag) in positions.iter_mut().zip(&faces) {
                if tag == 0 {
                    for k in 0..D {
                        let xi: f64 = rng.random_range(-1.0..=1.0);
                        p[k] += amplitude * dxk[k] * xi;
                    }
                }
            }
        }
        Distribution::Smooth { amplitude } => {
            if !amplitude.is_finite() {
                return Err(Error::parameter(
                    "amplitude",
                    "smooth amplitude must be finite",
                ));
            }
            for (i, (p, v)) in positions.iter_mut().zip(volumes.iter_mut()).enumerate() {
                let s: Point<D> = std::array::from_fn(|k| (p[k] - domain.min[k]) / lengths[k]);
                let (d, det) = smooth_displacement(&s, amplitude);
                if det <= 0.0 {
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
        }
    }

    Ok(ParticleCloud {
        positions,
        volumes,
        kinds,
        faces,
        domain: *domain,
        spacing,
        smoothing_length: kappa * spacing,
        smoothing_lengths: None,
        surface: None,
    })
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
