//! Graded clouds on a box: particles whose spacing follows a function of position, placed by an
//! advancing-front fill (docs/method.md §2.1).
//!
//! The edges of the box get points at equal steps of $\int \mathrm dt/\Delta x$ (so their
//! spacing is $\Delta x$ to within the rounding of the count), the faces of a 3D box and then
//! the interior are filled from what is already placed: each particle $p$ in turn proposes
//! candidates on the sphere of radius $\Delta x(p)$ around it, and a candidate is kept if no
//! particle is closer to it than its own $\Delta x$. The result is irregular (no lattice
//! direction), with every particle's nearest neighbour at about its own spacing.

use super::{ParticleCloud, ParticleKind};
use crate::error::{Error, Result};
use crate::geometry::{Aabb, Point};
use rand::{Rng, SeedableRng};

/// A relative spacing as a function of the coordinates.
type RelativeSpacing = dyn Fn(&[f64]) -> f64 + Send + Sync;

/// A spacing that varies over the domain: $\Delta x(r) = (L/n)\, s(r)$ at level $n$, $L$ the
/// longest side of the box and $s$ the relative spacing (a case file's `particles.spacing`), so
/// that every level refines the whole graded cloud by the same factor.
#[derive(Clone)]
pub struct Grading {
    relative: std::sync::Arc<RelativeSpacing>,
    /// The relative spacing as the user wrote it (for summaries).
    pub formula: String,
    /// Seed of the fill's random candidate directions.
    pub seed: u64,
}

impl std::fmt::Debug for Grading {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Grading({}, seed {})", self.formula, self.seed)
    }
}

impl Grading {
    /// A grading with relative spacing `relative` (a function of the coordinates).
    pub fn new(
        formula: impl Into<String>,
        seed: u64,
        relative: impl Fn(&[f64]) -> f64 + Send + Sync + 'static,
    ) -> Self {
        Self {
            relative: std::sync::Arc::new(relative),
            formula: formula.into(),
            seed,
        }
    }

    /// The same spacing with another seed.
    pub fn with_seed(&self, seed: u64) -> Self {
        Self {
            seed,
            ..self.clone()
        }
    }

    /// $s(r)$ at `x`.
    pub fn relative_spacing(&self, x: &[f64]) -> f64 {
        (self.relative)(x)
    }
}

impl std::fmt::Display for Grading {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "graded(spacing = {}, seed = {})",
            self.formula, self.seed
        )
    }
}

/// Candidates per particle: on a circle in 2D, a Fibonacci sphere in 3D.
const CANDIDATES: [usize; 3] = [2, 16, 48];
/// A candidate closer to a face than this fraction of its spacing is dropped (the face's own
/// particles stand there).
pub(super) const FACE_MARGIN: f64 = 0.7;

/// A graded cloud on `domain` at level `n`: spacing $\Delta x(r) = (L/n)\,s(r)$, boundary
/// particles on every face (all Dirichlet), $h_I = \kappa\,\Delta x(r_I)$, numbered along a
/// Morton curve. `smoothing_length` and `spacing` are the largest of the particles'.
///
/// Volumes are $V_I \propto \Delta x(r_I)^D$, halved on a face (a quarter on an edge, an
/// eighth at a corner) and scaled so that they sum to the box's volume.
///
/// # Errors
/// [`Error::InvalidParameter`] for `n < 2`, $\kappa \le 0$, a relative spacing that is not
/// positive and finite somewhere (naming the point), or a cloud too large to index or to fit.
pub fn graded_fill<const D: usize>(
    domain: &Aabb<D>,
    n: usize,
    kappa: f64,
    grading: &Grading,
) -> Result<ParticleCloud<D>> {
    super::generate::check_resolution(n, kappa)?;
    let base = domain.lengths().iter().cloned().fold(0.0, f64::max) / n as f64;
    let spacing = |x: &Point<D>| absolute_spacing(grading, base, x);
    let survey = survey(domain, base, &spacing)?;
    check_estimate::<D>(survey.estimate, kappa)?;
    let smallest = survey.smallest;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(grading.seed);
    let mut nodes = corners(domain);
    for (axis, fixed) in edges::<D>() {
        nodes.extend(edge(domain, axis, fixed, smallest, &spacing)?);
    }
    let own = nodes.iter().map(&spacing).collect::<Result<_>>()?;
    let mut placed = Placed { nodes, own };
    if D == 3 {
        for face in 0..2 * D {
            let on = (0..placed.nodes.len()).filter(|&i| on_face(domain, &placed.nodes[i], face));
            let seeds = Placed {
                nodes: on.clone().map(|i| placed.nodes[i]).collect(),
                own: on.map(|i| placed.own[i]).collect(),
            };
            let first_new = seeds.nodes.len();
            let axes: Vec<usize> = (0..D).filter(|&k| k != face / 2).collect();
            let admit = in_box(domain, &axes, &spacing);
            let filled = fill(domain, seeds, &axes, &survey, admit, &mut rng)?;
            placed.nodes.extend_from_slice(&filled.nodes[first_new..]);
            placed.own.extend_from_slice(&filled.own[first_new..]);
        }
    }
    let axes: Vec<usize> = (0..D).collect();
    let admit = in_box(domain, &axes, &spacing);
    let placed = fill(domain, placed, &axes, &survey, admit, &mut rng)?;
    Ok(assemble(domain, placed, kappa))
}

/// $\Delta x(x) = $ `base` $\cdot s(x)$.
///
/// # Errors
/// [`Error::InvalidParameter`] at `particles.spacing` where it is not positive and finite,
/// naming the point.
pub(super) fn absolute_spacing<const D: usize>(
    grading: &Grading,
    base: f64,
    x: &Point<D>,
) -> Result<f64> {
    let s = base * grading.relative_spacing(x);
    match s.is_finite() && s > 0.0 {
        true => Ok(s),
        false => Err(Error::parameter(
            "particles.spacing",
            format!(
                "`{}` is {} at {x:?}: the relative spacing must be positive and finite over the whole domain",
                grading.formula,
                s / base
            ),
        )),
    }
}

/// Refuses a cloud of about `estimate` particles that one run cannot index or that would not
/// fit in memory.
pub(super) fn check_estimate<const D: usize>(estimate: f64, kappa: f64) -> Result<()> {
    if estimate >= (u32::MAX / 2) as f64 {
        return Err(Error::parameter(
            "particles.spacing",
            format!("about {estimate:.2e} particles: more than one run can index"),
        ));
    }
    super::check_memory::<D>(estimate as usize, kappa)
}

/// Particles placed so far and the spacing at each.
pub(super) struct Placed<const D: usize> {
    pub(super) nodes: Vec<Point<D>>,
    pub(super) own: Vec<f64>,
}

/// A survey of the spacing over a region: its smallest value and the expected number of
/// particles $\int \mathrm dV / \Delta x^D$ (a packing factor aside).
pub(super) struct Survey {
    pub(super) smallest: f64,
    pub(super) estimate: f64,
}

/// The smallest spacing on a lattice of step `base`/2 over the box, and the expected number of
/// particles.
fn survey<const D: usize>(
    domain: &Aabb<D>,
    base: f64,
    spacing: &impl Fn(&Point<D>) -> Result<f64>,
) -> Result<Survey> {
    let (survey, _) = survey_where(domain, base, spacing, |_, _| 1.0)?;
    // each of the (c + 1)^D nodes stood for a whole cell: scale the sum to the c^D cells
    let cells = survey_cells(domain, base);
    let total: usize = cells.iter().map(|c| c + 1).product();
    Ok(Survey {
        estimate: survey.estimate * cells.iter().product::<usize>() as f64 / total as f64,
        ..survey
    })
}

fn survey_cells<const D: usize>(domain: &Aabb<D>, base: f64) -> [usize; D] {
    std::array::from_fn(|k| ((2.0 * domain.lengths()[k] / base).ceil() as usize).max(1))
}

/// [`survey`] of the part of the box where `fraction(x, step)` (the share of the node's cell,
/// of side `step`, that belongs to the region) is positive; the spacing is evaluated there
/// only. Also returns the region's volume, $\sum$ fraction × cell volume.
pub(super) fn survey_where<const D: usize>(
    domain: &Aabb<D>,
    base: f64,
    spacing: &impl Fn(&Point<D>) -> Result<f64>,
    fraction: impl Fn(&Point<D>, f64) -> f64,
) -> Result<(Survey, f64)> {
    let lengths = domain.lengths();
    let cells = survey_cells(domain, base);
    let counts: [usize; D] = std::array::from_fn(|k| cells[k] + 1);
    let steps: [f64; D] = std::array::from_fn(|k| lengths[k] / cells[k] as f64);
    let step = steps.iter().cloned().fold(f64::INFINITY, f64::min);
    let cell_volume: f64 = steps.iter().product();
    let (mut smallest, mut count, mut volume) = (f64::INFINITY, 0.0, 0.0);
    for idx in 0..counts.iter().product() {
        let at = crate::geometry::lattice_index(idx, &counts);
        let x: Point<D> = std::array::from_fn(|k| domain.min[k] + steps[k] * at[k] as f64);
        let share = fraction(&x, step);
        if share <= 0.0 {
            continue;
        }
        let s = spacing(&x)?;
        smallest = smallest.min(s);
        count += share * cell_volume / s.powi(D as i32);
        volume += share * cell_volume;
    }
    let survey = Survey {
        smallest,
        estimate: count,
    };
    Ok((survey, volume))
}

fn corners<const D: usize>(domain: &Aabb<D>) -> Vec<Point<D>> {
    (0..1usize << D)
        .map(|c| {
            std::array::from_fn(|k| {
                if c >> k & 1 == 0 {
                    domain.min[k]
                } else {
                    domain.max[k]
                }
            })
        })
        .collect()
}

/// The box's edges: the axis each runs along and the bit pattern (min/max) of the other axes.
fn edges<const D: usize>() -> Vec<(usize, usize)> {
    if D == 1 {
        return vec![(0, 0)];
    }
    (0..D)
        .flat_map(|axis| {
            (0..1usize << D)
                .filter(move |c| c >> axis & 1 == 0)
                .map(move |c| (axis, c))
        })
        .collect()
}

/// The points strictly inside one edge, at equal steps of $\int \mathrm dt/\Delta x$ (the
/// trapezoid rule on a table 16 times finer than the `smallest` spacing).
fn edge<const D: usize>(
    domain: &Aabb<D>,
    axis: usize,
    fixed: usize,
    smallest: f64,
    spacing: &impl Fn(&Point<D>) -> Result<f64>,
) -> Result<Vec<Point<D>>> {
    let at = |t: f64| -> Point<D> {
        std::array::from_fn(|k| match (k == axis, fixed >> k & 1) {
            (true, _) => domain.min[k] + t,
            (false, 0) => domain.min[k],
            (false, _) => domain.max[k],
        })
    };
    let length = domain.max[axis] - domain.min[axis];
    let steps = ((16.0 * length / smallest).ceil() as usize).clamp(64, 1 << 24);
    let mut table = Vec::with_capacity(steps + 1);
    table.push((0.0, 0.0));
    let mut previous = 1.0 / spacing(&at(0.0))?;
    for k in 1..=steps {
        let (t0, f0) = table[k - 1];
        let t = length * k as f64 / steps as f64;
        let here = 1.0 / spacing(&at(t))?;
        table.push((t, f0 + 0.5 * (t - t0) * (here + previous)));
        previous = here;
    }
    let total = table[table.len() - 1].1;
    let intervals = total.round().max(1.0) as usize;
    let mut out = Vec::with_capacity(intervals);
    let mut row = 1;
    for m in 1..intervals {
        let target = total * m as f64 / intervals as f64;
        while table[row].1 < target {
            row += 1;
        }
        let ((t0, f0), (t1, f1)) = (table[row - 1], table[row]);
        out.push(at(t0 + (t1 - t0) * (target - f0) / (f1 - f0)));
    }
    Ok(out)
}

fn on_face<const D: usize>(domain: &Aabb<D>, p: &Point<D>, face: usize) -> bool {
    let k = face / 2;
    p[k] == if face.is_multiple_of(2) {
        domain.min[k]
    } else {
        domain.max[k]
    }
}

/// Unit directions in the plane or space of `axes`, for `count` candidates.
fn directions<const D: usize>(axes: &[usize], rng: &mut impl Rng) -> Vec<Point<D>> {
    let count = CANDIDATES[axes.len() - 1];
    let unit = |c: [f64; 3]| -> Point<D> {
        let mut p = [0.0; D];
        for (a, &k) in axes.iter().enumerate() {
            p[k] = c[a];
        }
        p
    };
    match axes.len() {
        1 => vec![unit([1.0, 0.0, 0.0]), unit([-1.0, 0.0, 0.0])],
        2 => {
            let phase: f64 = rng.random_range(0.0..std::f64::consts::TAU);
            (0..count)
                .map(|m| {
                    let a = phase + std::f64::consts::TAU * m as f64 / count as f64;
                    unit([a.cos(), a.sin(), 0.0])
                })
                .collect()
        }
        _ => {
            let rotation = random_rotation(rng);
            let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
            (0..count)
                .map(|m| {
                    let z = 1.0 - (2 * m + 1) as f64 / count as f64;
                    let r = (1.0 - z * z).sqrt();
                    let a = golden * m as f64;
                    let v = [r * a.cos(), r * a.sin(), z];
                    unit(std::array::from_fn(|i| {
                        (0..3).map(|j| rotation[i][j] * v[j]).sum()
                    }))
                })
                .collect()
        }
    }
}

/// A uniformly random rotation of 3D space (from a random unit quaternion).
fn random_rotation(rng: &mut impl Rng) -> [[f64; 3]; 3] {
    let (u1, u2, u3): (f64, f64, f64) = (rng.random(), rng.random(), rng.random());
    let tau = std::f64::consts::TAU;
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    let (w, x, y, z) = (
        a * (tau * u2).sin(),
        a * (tau * u2).cos(),
        b * (tau * u3).sin(),
        b * (tau * u3).cos(),
    );
    [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - z * w),
            2.0 * (x * z + y * w),
        ],
        [
            2.0 * (x * y + z * w),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - x * w),
        ],
        [
            2.0 * (x * z - y * w),
            2.0 * (y * z + x * w),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ]
}

/// Where a candidate may stand in a box, growing in the space of `axes`: strictly inside the
/// box and at least [`FACE_MARGIN`] of its spacing from its faces along `axes`. Returns its
/// spacing if it may.
fn in_box<'a, const D: usize>(
    domain: &'a Aabb<D>,
    axes: &'a [usize],
    spacing: &'a impl Fn(&Point<D>) -> Result<f64>,
) -> impl Fn(&Point<D>) -> Result<Option<f64>> + 'a {
    move |c| {
        let inside = axes
            .iter()
            .all(|&k| c[k] > domain.min[k] && c[k] < domain.max[k]);
        if !inside {
            return Ok(None);
        }
        let sc = spacing(c)?;
        let clear = axes
            .iter()
            .all(|&k| (c[k] - domain.min[k]).min(domain.max[k] - c[k]) >= FACE_MARGIN * sc);
        Ok(clear.then_some(sc))
    }
}

/// Grows `nodes` from every node in turn (the advancing front) in the space of `axes` within
/// `bounds`: each node proposes candidates at its own spacing in [`CANDIDATES`] directions,
/// or, where the spacing there is larger, at that spacing; a candidate is kept if `admit` gives
/// it a spacing (see [`in_box`]) and no node lies closer than that spacing.
pub(super) fn fill<const D: usize>(
    bounds: &Aabb<D>,
    placed: Placed<D>,
    axes: &[usize],
    survey: &Survey,
    admit: impl Fn(&Point<D>) -> Result<Option<f64>>,
    rng: &mut impl Rng,
) -> Result<Placed<D>> {
    let Placed { mut nodes, mut own } = placed;
    let mut index = Index::new(bounds, survey.smallest, survey.estimate);
    for (i, p) in nodes.iter().enumerate() {
        index.insert(p, i as u32);
    }
    let mut next = 0;
    while next < nodes.len() {
        let p = nodes[next];
        let s = own[next];
        for d in directions::<D>(axes, rng) {
            let at = |r: f64| -> Point<D> { std::array::from_fn(|k| p[k] + r * d[k]) };
            let Some(first) = admit(&at(s))? else {
                continue;
            };
            // towards a coarser spacing the candidate steps out to the spacing it finds (at
            // distance s, p itself would be too close to it, and the front would never reach a
            // place where the spacing is largest)
            let (c, sc, clear) = match first <= s {
                true => (at(s), first, first),
                false => match admit(&at(first))? {
                    Some(sc) => (at(first), sc, sc.min(first)),
                    None => continue,
                },
            };
            if !index.any_within(&nodes, &c, (1.0 - 1e-10) * clear) {
                index.insert(&c, nodes.len() as u32);
                nodes.push(c);
                own.push(sc);
            }
        }
        next += 1;
        if next % 65536 == 0 {
            crate::error::check_interrupt()?;
        }
    }
    Ok(Placed { nodes, own })
}

/// A uniform grid of cells over the box, each a linked list of the nodes inside.
pub(super) struct Index<const D: usize> {
    origin: Point<D>,
    cell: f64,
    counts: [usize; D],
    head: Vec<u32>,
    next: Vec<u32>,
}

impl<const D: usize> Index<D> {
    /// Cells of the smallest spacing, or larger so that there are at most about 8 per expected
    /// particle.
    pub(super) fn new(domain: &Aabb<D>, smallest: f64, estimate: f64) -> Self {
        let volume: f64 = domain.lengths().iter().product();
        let cell = smallest.max((volume / (8.0 * estimate.max(1.0))).powf(1.0 / D as f64));
        let counts = std::array::from_fn(|k| ((domain.lengths()[k] / cell).ceil() as usize).max(1));
        Self {
            origin: domain.min,
            cell,
            counts,
            head: vec![u32::MAX; counts.iter().product()],
            next: Vec::new(),
        }
    }

    fn cell_of(&self, p: &Point<D>) -> [usize; D] {
        std::array::from_fn(|k| {
            (((p[k] - self.origin[k]) / self.cell).max(0.0) as usize).min(self.counts[k] - 1)
        })
    }

    fn flat(&self, c: &[usize; D]) -> usize {
        (0..D).rev().fold(0, |a, k| a * self.counts[k] + c[k])
    }

    pub(super) fn insert(&mut self, p: &Point<D>, id: u32) {
        let slot = self.flat(&self.cell_of(p));
        if self.next.len() <= id as usize {
            self.next.resize(id as usize + 1, u32::MAX);
        }
        self.next[id as usize] = self.head[slot];
        self.head[slot] = id;
    }

    /// True if a node lies closer to `p` than `r`.
    pub(super) fn any_within(&self, nodes: &[Point<D>], p: &Point<D>, r: f64) -> bool {
        self.find_within(nodes, p, r, |_, _| true)
    }

    /// Calls `visit(id, squared distance)` for the nodes closer to `p` than `r` until it
    /// returns true; true if it did.
    pub(super) fn find_within(
        &self,
        nodes: &[Point<D>],
        p: &Point<D>,
        r: f64,
        mut visit: impl FnMut(u32, f64) -> bool,
    ) -> bool {
        let reach = (r / self.cell).ceil() as usize;
        let centre = self.cell_of(p);
        let lo: [usize; D] = std::array::from_fn(|k| centre[k].saturating_sub(reach));
        let hi: [usize; D] = std::array::from_fn(|k| (centre[k] + reach).min(self.counts[k] - 1));
        let span: [usize; D] = std::array::from_fn(|k| hi[k] - lo[k] + 1);
        let cells: usize = span.iter().product();
        (0..cells).any(|m| {
            let off = crate::geometry::lattice_index(m, &span);
            let c: [usize; D] = std::array::from_fn(|k| lo[k] + off[k]);
            let mut id = self.head[self.flat(&c)];
            while id != u32::MAX {
                let q = &nodes[id as usize];
                let d2 = (0..D).map(|k| (q[k] - p[k]).powi(2)).sum::<f64>();
                if d2 < r * r && visit(id, d2) {
                    return true;
                }
                id = self.next[id as usize];
            }
            false
        })
    }
}

/// The cloud of the filled `nodes`: face tags, kinds, volumes, smoothing lengths, Morton order.
fn assemble<const D: usize>(domain: &Aabb<D>, placed: Placed<D>, kappa: f64) -> ParticleCloud<D> {
    let Placed { nodes, own } = placed;
    let faces: Vec<u8> = nodes
        .iter()
        .map(|p| {
            (0..2 * D)
                .filter(|&f| on_face(domain, p, f))
                .fold(0u8, |t, f| t | 1 << f)
        })
        .collect();
    let mut volumes: Vec<f64> = own
        .iter()
        .zip(&faces)
        .map(|(s, t)| s.powi(D as i32) * 0.5f64.powi(t.count_ones() as i32))
        .collect();
    let scale = domain.lengths().iter().product::<f64>() / volumes.iter().sum::<f64>();
    volumes.iter_mut().for_each(|v| *v *= scale);
    let largest = own.iter().cloned().fold(0.0, f64::max);
    let cloud = ParticleCloud {
        kinds: faces
            .iter()
            .map(|&t| {
                if t == 0 {
                    ParticleKind::Interior
                } else {
                    ParticleKind::Dirichlet
                }
            })
            .collect(),
        faces,
        volumes,
        domain: *domain,
        spacing: largest,
        smoothing_length: kappa * largest,
        smoothing_lengths: Some(own.iter().map(|s| kappa * s).collect()),
        surface: None,
        positions: nodes,
    };
    cloud.permuted(&super::morton_order(&cloud.positions))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn refined_at_a_point<const D: usize>() -> Grading {
        Grading::new("1 - 0.75 exp(-|x - 0.3|^2 / 0.04)", 7, |x| {
            1.0 - 0.75 * (-x.iter().map(|v| (v - 0.3).powi(2)).sum::<f64>() / 0.04).exp()
        })
    }

    /// Each particle's nearest neighbour and the largest empty ball, in units of the local
    /// spacing: (min, mean, max) of the first, the largest of the second.
    fn quality<const D: usize>(
        cloud: &ParticleCloud<D>,
        grading: &Grading,
        n: usize,
    ) -> ([f64; 3], f64) {
        let base = 1.0 / n as f64;
        let s = |x: &Point<D>| base * grading.relative_spacing(x);
        let nearest: Vec<f64> = (0..cloud.len())
            .map(|i| {
                let x = &cloud.positions[i];
                let d = (0..cloud.len())
                    .filter(|&j| j != i)
                    .map(|j| crate::geometry::norm(&crate::geometry::sub(&cloud.positions[j], x)))
                    .fold(f64::INFINITY, f64::min);
                d / s(x)
            })
            .collect();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let empty = (0..2000)
            .map(|_| {
                let x: Point<D> = std::array::from_fn(|_| rng.random::<f64>());
                let d = cloud
                    .positions
                    .iter()
                    .map(|p| crate::geometry::norm(&crate::geometry::sub(p, &x)))
                    .fold(f64::INFINITY, f64::min);
                d / s(&x)
            })
            .fold(0.0, f64::max);
        let mean = nearest.iter().sum::<f64>() / nearest.len() as f64;
        let min = nearest.iter().cloned().fold(f64::INFINITY, f64::min);
        let max = nearest.iter().cloned().fold(0.0, f64::max);
        ([min, mean, max], empty)
    }

    /// Measured: nearest neighbours 0.93 to 1.08 of the local spacing (mean 1.00) in 2D, 0.81
    /// to 1.24 (mean 0.99) in 3D; no point of the box farther than 0.97 (0.96) spacings from a
    /// particle.
    #[test]
    fn a_graded_fill_follows_its_spacing_in_2d_and_3d() {
        fn check<const D: usize>(n: usize) {
            let g = refined_at_a_point::<D>();
            let c = graded_fill(&Aabb::<D>::unit(), n, 1.3, &g).unwrap();
            let ([min, mean, max], empty) = quality(&c, &g, n);
            assert!(
                min >= 0.75 && max <= 1.25 && (mean - 1.0).abs() <= 0.05,
                "{D}D nearest {min} {mean} {max}"
            );
            assert!(empty <= 1.1, "{D}D empty ball {empty}");
            assert!((c.volumes.iter().sum::<f64>() - 1.0).abs() < 1e-12);
            let h = c.smoothing_lengths.as_ref().unwrap();
            let (lo, hi) = h
                .iter()
                .fold((f64::INFINITY, 0.0f64), |(a, b), &v| (a.min(v), b.max(v)));
            assert!(hi / lo > 3.5 && hi == c.smoothing_length, "{lo} {hi}");
            for (i, p) in c.positions.iter().enumerate() {
                let on = (0..2 * D)
                    .filter(|&f| on_face(&c.domain, p, f))
                    .fold(0u8, |t, f| t | 1 << f);
                assert_eq!(on, c.faces[i]);
                assert_eq!(on == 0, c.kinds[i] == ParticleKind::Interior);
            }
            let again = graded_fill(&Aabb::<D>::unit(), n, 1.3, &g).unwrap();
            assert_eq!(again.positions, c.positions, "reproducible");
            let other = Grading::new("", 8, move |x| g.relative_spacing(x));
            let moved = graded_fill(&Aabb::<D>::unit(), n, 1.3, &other).unwrap();
            assert_ne!(moved.positions, c.positions, "the seed moves the particles");
        }
        check::<2>(40);
        check::<3>(12);
    }

    /// A 2D box's edges carry $\int \mathrm dt / \Delta x$ intervals, rounded.
    #[test]
    fn an_edge_has_as_many_intervals_as_its_spacing_integral() {
        let g = Grading::new("1 + x", 7, |x| 1.0 + x[0]);
        let c = graded_fill(&Aabb::<2>::unit(), 20, 1.3, &g).unwrap();
        let bottom = c.faces.iter().filter(|&&t| t & 0b100 != 0).count();
        // 20 * ln 2 = 13.86 intervals: 14, and 15 points
        assert_eq!(bottom, 15);
        let left = c.faces.iter().filter(|&&t| t & 0b1 != 0).count();
        assert_eq!(left, 21);
    }

    #[test]
    fn a_spacing_that_is_not_positive_is_an_error_naming_the_point() {
        let g = Grading::new("x - 0.5", 7, |x| x[0] - 0.5);
        let e = graded_fill(&Aabb::<2>::unit(), 10, 1.3, &g)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("particles.spacing") && e.contains("x - 0.5") && e.contains("[0.0, 0.0]"),
            "{e}"
        );
        let nan = Grading::new("log(x - 0.5)", 7, |x| (x[0] - 0.5).ln());
        assert!(graded_fill(&Aabb::<2>::unit(), 10, 1.3, &nan).is_err());
    }
}
