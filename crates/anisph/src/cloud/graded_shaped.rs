//! Graded clouds in any domain ([`crate::domain::Geometry`]): the boundary sampled finely and
//! thinned to the local spacing, then the inside filled by the advancing front of
//! [`super::graded_fill`] (docs/method.md §2.1).

use super::graded::{
    absolute_spacing, check_estimate, fill, survey_where, Grading, Index, Placed, FACE_MARGIN,
};
use super::{ParticleCloud, ParticleKind, Surface};
use crate::domain::{BoundarySample, Geometry};
use crate::error::{Error, Result};
use crate::geometry::Point;
use rand::SeedableRng;

/// How many times finer than the smallest spacing the boundary is sampled before it is thinned,
/// by dimension (in 3D the samples grow with its square).
const BOUNDARY_REFINEMENT: [usize; 3] = [1, 4, 2];

/// A fine boundary sample is a corner where the normals of its neighbourhood (itself and the
/// samples within 1.2 fine steps) span the whole space, and on an edge (3D) where they span a
/// plane: where the smallest (corner) or the middle (edge) eigenvalue of $\sum n n^T$ exceeds
/// this (1 at a square's corner, 0.38 beside it; 0.5 at a cube's corner,
/// at most 1/3 beside it; 1 on a cube's edge, 0.44 beside it; of the order of (step/radius)²
/// on a curved surface). Corners are kept first, then edges, each the most turned first, so
/// that the thinned boundary keeps them.
const FEATURE: f64 = 0.2;

/// A graded cloud in `geometry` at level `n`: spacing $\Delta x(r) = (L/n)\,s(r)$, $L$ the
/// longest side of the geometry's bounding box, $h_I = \kappa\,\Delta x(r_I)$.
///
/// The boundary is sampled at a quarter (2D; half in 3D) of the smallest spacing by
/// [`Geometry::boundary`], and thinned greedily, corners and edges first (where the normals of
/// a sample's nearest neighbours span the space or, in 3D, a plane), then from the finest
/// spacing up: a sample is kept if no kept one is within its
/// spacing less half the fine step. Each kept sample stands for the surface measure of the fine
/// samples of its part nearest to it (so the measures sum to the boundary's, part by part) and
/// keeps its normal; all are Dirichlet until the boundary conditions say otherwise. The inside
/// is filled from them by the advancing front of [`super::graded_fill`], candidates at least
/// 0.7 of their spacing inside the boundary. Volumes are $V_I \propto \Delta x(r_I)^D$, halved
/// on the boundary, scaled to the domain's volume (measured on the survey lattice of step
/// $L/2n$, sub-sampled where the boundary crosses it).
///
/// # Errors
/// [`Error::InvalidParameter`] for `n < 2`, $\kappa \le 0$, a relative spacing that is not
/// positive and finite in the domain (naming the point), a domain with no inside, or a cloud
/// too large to index or to fit.
pub fn graded_shaped_fill<const D: usize>(
    geometry: &Geometry<D>,
    n: usize,
    kappa: f64,
    grading: &Grading,
) -> Result<ParticleCloud<D>> {
    super::generate::check_resolution(n, kappa)?;
    let bounds = *geometry.bounds();
    let base = bounds.lengths().iter().cloned().fold(0.0, f64::max) / n as f64;
    let spacing = |x: &Point<D>| absolute_spacing(grading, base, x);
    let share = |x: &Point<D>, step: f64| inside_share(geometry, x, step);
    let (survey, volume) = survey_where(&bounds, base, &spacing, share)?;
    if volume <= 0.0 {
        return Err(Error::parameter(
            "domain",
            format!(
                "the domain `{}` has no inside at spacing {base:.3e}",
                geometry.describe()
            ),
        ));
    }
    check_estimate::<D>(survey.estimate, kappa)?;
    let boundary = thinned_boundary(geometry, survey.smallest, &spacing)?;
    let seeds = Placed {
        nodes: boundary.iter().map(|(s, _)| s.position).collect(),
        own: boundary.iter().map(|(_, own)| *own).collect(),
    };
    let admit = |c: &Point<D>| -> Result<Option<f64>> {
        let phi = geometry.distance(c);
        if phi >= 0.0 {
            return Ok(None);
        }
        let sc = spacing(c)?;
        Ok((phi <= -FACE_MARGIN * sc).then_some(sc))
    };
    let axes: Vec<usize> = (0..D).collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(grading.seed);
    let placed = fill(&bounds, seeds, &axes, &survey, admit, &mut rng)?;
    let samples: Vec<BoundarySample<D>> = boundary.into_iter().map(|(s, _)| s).collect();
    Ok(assemble(geometry, &samples, placed, kappa, volume))
}

/// Sub-samples per axis of a survey cell that the boundary may cross.
const SHARE_SAMPLES: usize = 4;

/// The share of the cell of side `step` centred at `x` that lies inside `geometry`: 0 or 1
/// where the boundary is farther than the cell's half-diagonal, else the fraction of
/// [`SHARE_SAMPLES`]$^D$ sub-cell centres inside (exact at a box's faces and corners).
fn inside_share<const D: usize>(geometry: &Geometry<D>, x: &Point<D>, step: f64) -> f64 {
    let phi = geometry.distance(x);
    // with a margin for the estimated distances of ellipsoids and formulas
    let reach = 0.75 * (D as f64).sqrt() * step;
    if phi.abs() >= reach {
        return if phi < 0.0 { 1.0 } else { 0.0 };
    }
    let total = SHARE_SAMPLES.pow(D as u32);
    let sub = step / SHARE_SAMPLES as f64;
    let inside = (0..total)
        .filter(|&m| {
            let j = crate::geometry::lattice_index(m, &[SHARE_SAMPLES; D]);
            let y: Point<D> =
                std::array::from_fn(|k| x[k] - 0.5 * step + (j[k] as f64 + 0.5) * sub);
            geometry.distance(&y) < 0.0
        })
        .count();
    inside as f64 / total as f64
}

/// The boundary of `geometry` at the local spacing: each kept sample with its spacing.
fn thinned_boundary<const D: usize>(
    geometry: &Geometry<D>,
    smallest: f64,
    spacing: &impl Fn(&Point<D>) -> Result<f64>,
) -> Result<Vec<(BoundarySample<D>, f64)>> {
    let step = smallest / BOUNDARY_REFINEMENT[D - 1] as f64;
    let fine = geometry.boundary(step);
    let positions: Vec<Point<D>> = fine.iter().map(|s| s.position).collect();
    let own: Vec<f64> = positions.iter().map(spacing).collect::<Result<_>>()?;
    let largest = own.iter().cloned().fold(0.0, f64::max);
    let mut index = Index::new(geometry.bounds(), step, fine.len() as f64);
    for (i, p) in positions.iter().enumerate() {
        index.insert(p, i as u32);
    }
    // corners, then edges (the most turned first), then from the finest spacing up
    let feature: Vec<(usize, f64)> = (0..fine.len())
        .map(|i| {
            let mut spread = [[0.0; D]; D];
            index.find_within(&positions, &positions[i], 1.2 * step, |j, _| {
                let n = &fine[j as usize].normal;
                for (row, a) in spread.iter_mut().zip(n) {
                    row.iter_mut().zip(n).for_each(|(v, b)| *v += a * b);
                }
                false
            });
            let mut eigen = crate::geometry::symmetric_eigenvalues(&spread);
            eigen.sort_by(f64::total_cmp);
            // the rank of the feature (0 none, 1 edge, 2 corner) and its strength
            match (0..D - 1).find(|&k| eigen[k] > FEATURE) {
                Some(k) => (D - 1 - k, eigen[k]),
                None => (0, 0.0),
            }
        })
        .collect();
    let mut order: Vec<usize> = (0..fine.len()).collect();
    order.sort_by(|&a, &b| {
        let ((rank_a, strength_a), (rank_b, strength_b)) = (feature[a], feature[b]);
        (rank_b.cmp(&rank_a))
            .then_with(|| match rank_a {
                0 => own[a].total_cmp(&own[b]),
                _ => strength_b.total_cmp(&strength_a),
            })
            .then(a.cmp(&b))
    });
    let mut kept_index = Index::new(geometry.bounds(), step, fine.len() as f64);
    let mut kept: Vec<usize> = Vec::new();
    let mut kept_positions: Vec<Point<D>> = Vec::new();
    for i in order {
        let r = (own[i] - 0.5 * step).max(step);
        if !kept_index.any_within(&kept_positions, &positions[i], r) {
            kept_index.insert(&positions[i], kept.len() as u32);
            kept.push(i);
            kept_positions.push(positions[i]);
        }
    }
    // every fine sample's measure goes to the nearest kept one of its part (of any part if
    // none is near)
    let mut area = vec![0.0; kept.len()];
    for s in &fine {
        let mut best: [Option<(f64, u32)>; 2] = [None, None];
        kept_index.find_within(&kept_positions, &s.position, 2.0 * largest, |k, d2| {
            let slot = usize::from(fine[kept[k as usize]].part != s.part);
            if best[slot].is_none_or(|(b, _)| d2 < b) {
                best[slot] = Some((d2, k));
            }
            false
        });
        if let Some((_, k)) = best[0].or(best[1]) {
            area[k as usize] += s.area;
        }
    }
    Ok(kept
        .iter()
        .zip(area)
        .map(|(&i, a)| (BoundarySample { area: a, ..fine[i] }, own[i]))
        .collect())
}

/// The cloud of the `boundary` samples (the first nodes of `placed`) and the filled inside.
fn assemble<const D: usize>(
    geometry: &Geometry<D>,
    boundary: &[BoundarySample<D>],
    placed: Placed<D>,
    kappa: f64,
    volume: f64,
) -> ParticleCloud<D> {
    let Placed { nodes, own } = placed;
    let nb = boundary.len();
    let total = nodes.len();
    // measured on the five-spot's corner well: the Voronoi cells clipped to the domain, for all
    // particles or for those within two spacings of the boundary, moved the injector's
    // pressure farther from the fine uniform lattice's than these
    let mut volumes: Vec<f64> = (0..total)
        .map(|i| own[i].powi(D as i32) * if i < nb { 0.5 } else { 1.0 })
        .collect();
    let scale = volume / volumes.iter().sum::<f64>();
    volumes.iter_mut().for_each(|v| *v *= scale);
    let largest = own.iter().cloned().fold(0.0, f64::max);
    let cloud = ParticleCloud {
        kinds: (0..total)
            .map(|i| match i < nb {
                true => ParticleKind::Dirichlet,
                false => ParticleKind::Interior,
            })
            .collect(),
        faces: (0..total)
            .map(|i| if i < nb { 1u8 << boundary[i].part } else { 0 })
            .collect(),
        volumes,
        domain: *geometry.bounds(),
        spacing: largest,
        smoothing_length: kappa * largest,
        smoothing_lengths: Some(own.iter().map(|s| kappa * s).collect()),
        surface: Some(Surface::of_boundary(geometry, boundary, total)),
        positions: nodes,
    };
    cloud.permuted(&super::morton_order(&cloud.positions))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::domain::{Operation, Shape};
    use crate::geometry::{norm, sub, Aabb};
    use rand::Rng;

    /// The unit box less a ball of radius 0.25 at its corner `(1, ..., 1)`, refined 4:1
    /// towards the hole.
    fn box_less_a_corner_ball<const D: usize>() -> (Geometry<D>, Grading) {
        let g = Geometry::new(
            vec![
                (
                    Shape::cuboid(Aabb::<D>::unit()),
                    Operation::Union,
                    "sides".into(),
                ),
                (
                    Shape::ball([1.0; D], 0.25).unwrap(),
                    Operation::Difference,
                    "hole".into(),
                ),
            ],
            vec![],
        )
        .unwrap();
        let grading = Grading::new("1 - 0.75 exp(-(|x - 1| - 0.25)^2 / 0.04)", 7, |x| {
            let r = x.iter().map(|v| (v - 1.0).powi(2)).sum::<f64>().sqrt();
            1.0 - 0.75 * (-(r - 0.25).powi(2) / 0.04).exp()
        });
        (g, grading)
    }

    /// Measured (2D n = 40, 2365 particles; 3D n = 12, 3022): nearest neighbours 0.91-1.07
    /// (2D) and 0.73-1.12 (3D) of the local spacing, mean 1.00 and 0.97; no point of the domain
    /// farther than 0.90 (0.97) spacings from a particle; volumes sum to the domain's to 1e-5.
    #[test]
    fn a_graded_fill_of_a_shaped_domain_follows_its_spacing_and_its_boundary() {
        fn check<const D: usize>(n: usize) {
            let (geometry, grading) = box_less_a_corner_ball::<D>();
            let c = graded_shaped_fill(&geometry, n, 1.3, &grading).unwrap();
            let s = |x: &Point<D>| grading.relative_spacing(x) / n as f64;
            let surface = c.surface.as_ref().unwrap();
            for (i, x) in c.positions.iter().enumerate() {
                let phi = geometry.distance(x);
                match c.kinds[i] {
                    ParticleKind::Dirichlet => assert!(phi.abs() < 1e-9, "{D}D {x:?} {phi}"),
                    _ => assert!(phi <= -FACE_MARGIN * s(x) * (1.0 - 1e-9), "{D}D {x:?}"),
                }
                assert_eq!(c.faces[i] != 0, c.kinds[i] == ParticleKind::Dirichlet);
            }
            // the box's corners outside the hole stay
            for corner in 0..(1usize << D) - 1 {
                let x: Point<D> = std::array::from_fn(|k| (corner >> k & 1) as f64);
                assert!(c.positions.contains(&x), "{D}D corner {x:?}");
            }
            let nearest: Vec<f64> = (0..c.len())
                .map(|i| {
                    let x = &c.positions[i];
                    let d = (0..c.len())
                        .filter(|&j| j != i)
                        .map(|j| norm(&sub(&c.positions[j], x)))
                        .fold(f64::INFINITY, f64::min);
                    d / s(x)
                })
                .collect();
            let mean = nearest.iter().sum::<f64>() / nearest.len() as f64;
            let (min, max) = nearest
                .iter()
                .fold((f64::INFINITY, 0.0f64), |(a, b), &v| (a.min(v), b.max(v)));
            assert!(
                min >= 0.65 && max <= 1.3 && (mean - 1.0).abs() <= 0.05,
                "{D}D nearest {min} {mean} {max}"
            );
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
            let empty = (0..2000)
                .map(|_| std::array::from_fn(|_| rng.random::<f64>()))
                .filter(|x: &Point<D>| geometry.distance(x) < 0.0)
                .map(|x| {
                    let d = c
                        .positions
                        .iter()
                        .map(|p| norm(&sub(p, &x)))
                        .fold(f64::INFINITY, f64::min);
                    d / s(&x)
                })
                .fold(0.0, f64::max);
            assert!(empty <= 1.1, "{D}D empty ball {empty}");
            let quarter_ball = match D {
                2 => std::f64::consts::PI * 0.25f64.powi(2) / 4.0,
                _ => 4.0 / 3.0 * std::f64::consts::PI * 0.25f64.powi(3) / 8.0,
            };
            let volume: f64 = c.volumes.iter().sum();
            assert!(
                (volume - (1.0 - quarter_ball)).abs() < 1e-4,
                "{D}D volume {volume}"
            );
            let measure = |part: usize| -> f64 {
                (0..c.len())
                    .filter(|&i| c.faces[i] == 1 << part)
                    .map(|i| surface.areas[i])
                    .sum()
            };
            let (sides, hole) = match D {
                2 => (4.0 - 0.5, std::f64::consts::PI * 0.25 / 2.0),
                _ => (
                    6.0 - 3.0 * std::f64::consts::PI * 0.25f64.powi(2) / 4.0,
                    4.0 * std::f64::consts::PI * 0.25f64.powi(2) / 8.0,
                ),
            };
            assert!(
                (measure(0) - sides).abs() < 0.01 * sides,
                "{D}D sides {}",
                measure(0)
            );
            assert!(
                (measure(1) - hole).abs() < 0.01 * hole,
                "{D}D hole {}",
                measure(1)
            );
            let h = c.smoothing_lengths.as_ref().unwrap();
            let (lo, hi) = h
                .iter()
                .fold((f64::INFINITY, 0.0f64), |(a, b), &v| (a.min(v), b.max(v)));
            assert!(
                hi / lo > 3.5 && hi == c.smoothing_length,
                "{D}D h {lo} {hi}"
            );
            let again = graded_shaped_fill(&geometry, n, 1.3, &grading).unwrap();
            assert_eq!(again.positions, c.positions, "reproducible");
        }
        check::<2>(40);
        check::<3>(12);
    }

    #[test]
    fn a_spacing_that_is_not_positive_in_the_domain_is_an_error_naming_the_point() {
        let (geometry, _) = box_less_a_corner_ball::<2>();
        // negative only inside the hole, where it is never evaluated
        let g = Grading::new("|x - 1| - 0.2", 7, |x| {
            ((x[0] - 1.0).powi(2) + (x[1] - 1.0).powi(2)).sqrt() - 0.2
        });
        assert!(graded_shaped_fill(&geometry, 20, 1.3, &g).is_ok());
        let g = Grading::new("x - 0.5", 7, |x| x[0] - 0.5);
        let e = graded_shaped_fill(&geometry, 10, 1.3, &g)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("particles.spacing") && e.contains("x - 0.5"),
            "{e}"
        );
    }
}
