//! Domains other than a box (docs/method.md §8.5): primitives (box, ball, ellipsoid, cylinder,
//! half-space, an implicit formula) combined in order by union, difference and intersection,
//! each part with the name of its boundary.
//!
//! A domain answers two questions: a signed distance (negative inside; exact for the box, the
//! ball, the cylinder and the half-space, a first-order estimate $\phi/|\nabla\phi|$ for the
//! ellipsoid and a formula) and the samples of its boundary at a spacing $\Delta x$ with their
//! outward normals, their surface measure and their part ([`Geometry::boundary`]).

pub mod files;
mod polygon;
mod shapes;

pub use polygon::{Polygon, Surface};
pub use shapes::Shape;

use crate::error::{Error, Result};
use crate::geometry::{lattice_index, norm, sub, Aabb, Point, Vector};
use std::collections::HashMap;
use std::sync::Arc;

/// How a part combines with the domain built from the parts before it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Operation {
    /// $\Omega \cup P$ (the first part is the base).
    Union,
    /// $\Omega \setminus P$.
    Difference,
    /// $\Omega \cap P$.
    Intersection,
}

impl std::str::FromStr for Operation {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "union" => Ok(Operation::Union),
            "difference" | "subtract" => Ok(Operation::Difference),
            "intersection" | "intersect" => Ok(Operation::Intersection),
            other => Err(format!(
                "`{other}`: expected union, difference or intersection"
            )),
        }
    }
}

/// A predicate on boundary points (a `[[domain.label]]`'s `where`).
pub type Predicate<const D: usize> = Arc<dyn Fn(&Point<D>) -> bool + Send + Sync>;

/// One part of a domain: a shape, how it combines, the index of its boundary's name.
#[derive(Clone)]
struct Part<const D: usize> {
    shape: Shape<D>,
    operation: Operation,
    name: usize,
    /// The shape's bounding box, for a polygon, a surface or a formula (whose distances cost a
    /// tree search or a formula): outside it, its distance is at least the box's.
    costly_bounds: Option<Aabb<D>>,
}

impl<const D: usize> Part<D> {
    /// The outward normal of the whole at a sample of this part's surface with normal `n`
    /// (reversed where the part is subtracted).
    fn outward(&self, n: Vector<D>) -> Vector<D> {
        match self.operation {
            Operation::Difference => n.map(|v| -v),
            _ => n,
        }
    }
}

/// A boundary sample: a point on $\partial\Omega$ with its outward unit normal, the surface
/// measure it stands for and the index of its part's name.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoundarySample<const D: usize> {
    /// The point.
    pub position: Point<D>,
    /// Outward unit normal (at a corner or edge of a primitive: the normalised sum of the
    /// adjacent faces' normals).
    pub normal: Vector<D>,
    /// Length (2D) or area (3D) it stands for.
    pub area: f64,
    /// Index into [`Geometry::names`].
    pub part: usize,
}

/// The most boundary names a domain may have (bits of the particles' face tags).
pub const MAX_PARTS: usize = 8;

/// A domain: parts applied in order, optional relabelling of boundary regions.
#[derive(Clone)]
pub struct Geometry<const D: usize> {
    parts: Vec<Part<D>>,
    names: Vec<String>,
    labels: Vec<(usize, Predicate<D>)>,
    bounds: Aabb<D>,
}

impl<const D: usize> std::fmt::Debug for Geometry<D> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Geometry({})", self.describe())
    }
}

impl<const D: usize> Geometry<D> {
    /// Parts `(shape, operation, name)` applied in order (the first one's operation must be
    /// union), then `labels` `(name, where)`: a boundary sample where `where` holds takes that
    /// name (the last label that holds wins).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for no parts, a first part that is not a union, more than
    /// [`MAX_PARTS`] names, or a domain that is unbounded or empty.
    pub fn new(
        parts: Vec<(Shape<D>, Operation, String)>,
        labels: Vec<(String, Predicate<D>)>,
    ) -> Result<Self> {
        if parts.is_empty() {
            return Err(Error::parameter(
                "domain.part",
                "a domain needs at least one part",
            ));
        }
        if parts[0].1 != Operation::Union {
            return Err(Error::parameter(
                "domain.part",
                "the first part is the base of the domain: its operation must be union",
            ));
        }
        let mut names: Vec<String> = Vec::new();
        let mut index = |name: String| match names.iter().position(|n| *n == name) {
            Some(k) => k,
            None => {
                names.push(name);
                names.len() - 1
            }
        };
        let parts: Vec<Part<D>> = parts
            .into_iter()
            .map(|(shape, operation, name)| Part {
                costly_bounds: match shape {
                    Shape::Polygon(_) | Shape::Mesh(_) | Shape::Implicit { .. } => shape.bounds(),
                    _ => None,
                },
                shape,
                operation,
                name: index(name),
            })
            .collect();
        let labels: Vec<(usize, Predicate<D>)> =
            labels.into_iter().map(|(n, p)| (index(n), p)).collect();
        if names.len() > MAX_PARTS {
            return Err(Error::parameter(
                "domain",
                format!(
                    "{} boundary names ({}): at most {MAX_PARTS}; give parts that share a condition the same name",
                    names.len(),
                    names.join(", ")
                ),
            ));
        }
        let bounds = bounds_of(&parts)?;
        Ok(Self {
            parts,
            names,
            labels,
            bounds,
        })
    }

    /// The names of the boundary parts, in part order (labels last).
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// A bounding box of the domain.
    pub fn bounds(&self) -> &Aabb<D> {
        &self.bounds
    }

    /// E.g. `box - ball(hole)`.
    pub fn describe(&self) -> String {
        let mut s = String::new();
        for (k, p) in self.parts.iter().enumerate() {
            if k > 0 {
                s.push_str(match p.operation {
                    Operation::Union => " + ",
                    Operation::Difference => " - ",
                    Operation::Intersection => " & ",
                });
            }
            s.push_str(&format!("{}({})", p.shape.name(), self.names[p.name]));
        }
        s
    }

    /// Signed distance (estimate) to the boundary, negative inside.
    pub fn distance(&self, x: &Point<D>) -> f64 {
        let mut phi = self.parts[0].shape.distance(x);
        for p in &self.parts[1..] {
            // a union or difference with a costly part far from x is decided by its box
            let far = p.costly_bounds.as_ref().map_or(0.0, |b| outside(b, x));
            phi = match p.operation {
                Operation::Union if far >= phi => phi,
                Operation::Difference if -far <= phi => phi,
                Operation::Union => phi.min(p.shape.distance(x)),
                Operation::Difference => phi.max(-p.shape.distance(x)),
                Operation::Intersection => phi.max(p.shape.distance(x)),
            };
        }
        phi
    }

    /// The boundary sampled at spacing `dx`: each part's surface samples that lie on the
    /// boundary of the whole (inside just behind them, outside just ahead), normals of
    /// subtracted parts reversed, samples closer than `dx / 2` to an earlier one dropped, then
    /// the labels applied. The measure of each sample is that of the boundary it stands for
    /// (docs/method.md §8.5): where a part's surface is cut by another part, only its piece
    /// on the boundary counts.
    pub fn boundary(&self, dx: f64) -> Vec<BoundarySample<D>> {
        let eps = 1e-6 * dx;
        let mut kept: Vec<BoundarySample<D>> = Vec::new();
        let mut shape_of = Vec::new();
        let mut rejected = vec![Vec::new(); self.parts.len()];
        let mut grid = SampleGrid::new(0.5 * dx);
        for (k, part) in self.parts.iter().enumerate() {
            for (position, normal, area) in part.shape.surface(dx, &self.bounds) {
                let normal = part.outward(normal);
                // the grid lookup first: the probes cost 2(2D + 1) distances
                if grid.has_near(&position) {
                    continue;
                }
                if !self.on_boundary(&position, &normal, eps) {
                    rejected[k].push(position);
                    continue;
                }
                grid.insert(position);
                shape_of.push(k);
                kept.push(BoundarySample {
                    position,
                    normal,
                    area,
                    part: part.name,
                });
            }
        }
        let measures = self.measures(dx, &kept, &shape_of, &rejected);
        for (s, a) in kept.iter_mut().zip(measures) {
            s.area = a;
        }
        for s in &mut kept {
            if let Some((name, _)) = self.labels.iter().rev().find(|(_, w)| w(&s.position)) {
                s.part = *name;
            }
        }
        kept
    }

    /// The surface measure each of `kept` (from part `shape_of[k]`) stands for. A sample within
    /// 3 `dx` of a sample of its part that is not on the boundary (`rejected`) or of another
    /// part's kept one is cut: its part's surface is sampled [`MEASURE_REFINEMENT`] times finer
    /// (not a triangle surface or a formula, whose samples keep their own measures), and each
    /// fine sample on the boundary of the whole whose nearest kept sample of its own part
    /// (within 2 `dx`; else of any part) is cut gives it its measure. The other samples keep
    /// their own. So the pieces of a surface cut by another part,
    /// and the samples dropped beside an earlier one, are measured to within a fraction
    /// of the spacing, not by whole samples. Only the fine samples within 2 `dx` of a sample
    /// of their part that is not on the boundary (`rejected`) or of another part's kept one
    /// are probed: elsewhere the part's surface is on the boundary as its coarse samples are.
    fn measures(
        &self,
        dx: f64,
        kept: &[BoundarySample<D>],
        shape_of: &[usize],
        rejected: &[Vec<Point<D>>],
    ) -> Vec<f64> {
        let fine = dx / MEASURE_REFINEMENT[D - 1] as f64;
        let eps = 1e-6 * fine;
        let members = |k: usize| (0..kept.len()).filter(move |&i| shape_of[i] == k);
        let any = NearestSample::new(dx, kept.iter().map(|s| s.position).enumerate());
        // a sample is cut when the boundary may end or turn within 3 dx of it: only those are
        // measured from the fine samples, the others keep their own (exact on a whole circle)
        let mut cut = vec![false; kept.len()];
        let mut unsure = Vec::new();
        for (k, part) in self.parts.iter().enumerate() {
            // the samples where the boundary may end or turn: the part's rejected ones and the
            // other parts' kept ones
            let mut near = SampleGrid::new(3.0 * dx);
            let others = (0..kept.len()).filter(|&i| shape_of[i] != k);
            rejected[k]
                .iter()
                .copied()
                .chain(others.map(|i| kept[i].position))
                .for_each(|x| near.insert(x));
            if part.shape.is_sampled_finely() {
                members(k).for_each(|i| cut[i] = near.has_near(&kept[i].position));
            }
            unsure.push(near);
        }
        let mut measure: Vec<f64> = (kept.iter().zip(&cut))
            .map(|(s, &c)| if c { 0.0 } else { s.area })
            .collect();
        for (k, part) in self.parts.iter().enumerate() {
            if !members(k).any(|i| cut[i]) {
                continue;
            }
            let nearest = NearestSample::new(dx, members(k).map(|i| (i, kept[i].position)));
            for (position, normal, area) in part.shape.surface(fine, &self.bounds) {
                let probe = unsure[k].has_within(&position, 2.0 * dx);
                if probe && !self.on_boundary(&position, &part.outward(normal), eps) {
                    continue;
                }
                let to = nearest.find(&position).or_else(|| any.find(&position));
                if let Some(i) = to.filter(|&i| cut[i]) {
                    measure[i] += area;
                }
            }
        }
        measure
    }

    /// Inside at some point just behind `x` (along $-n$, and tilted by $\pm\varepsilon$ along
    /// each axis) and outside at some point just ahead: `x` is on the boundary of the whole,
    /// not inside a part added later or in a removed region.
    fn on_boundary(&self, x: &Point<D>, n: &Vector<D>, eps: f64) -> bool {
        let probe = |side: f64, tilt: Option<(usize, f64)>| {
            let mut p: Point<D> = std::array::from_fn(|k| x[k] + side * eps * n[k]);
            if let Some((k, s)) = tilt {
                p[k] += s * eps;
            }
            self.distance(&p)
        };
        let tilts =
            std::iter::once(None).chain((0..D).flat_map(|k| [Some((k, 1.0)), Some((k, -1.0))]));
        let inside = tilts.clone().any(|t| probe(-1.0, t) < 0.0);
        let outside = tilts.into_iter().any(|t| probe(1.0, t) > 0.0);
        inside && outside
    }
}

/// The distance from `x` to the box `b` (0 inside it).
fn outside<const D: usize>(b: &Aabb<D>, x: &Point<D>) -> f64 {
    norm::<D>(&std::array::from_fn(|k| {
        (b.min[k] - x[k]).max(x[k] - b.max[k]).max(0.0)
    }))
}

/// The bounding box of the parts applied in order (half-spaces and intersections clip).
fn bounds_of<const D: usize>(parts: &[Part<D>]) -> Result<Aabb<D>> {
    let mut bounds: Option<([f64; D], [f64; D])> = None;
    for p in parts {
        let b = p.shape.bounds();
        bounds = match (p.operation, bounds, b) {
            (Operation::Union, None, b) => b.map(|b| (b.min, b.max)),
            (Operation::Union, Some(_), None) => {
                return Err(Error::parameter(
                    "domain.part",
                    format!(
                        "the union with an unbounded {} is unbounded: intersect it instead",
                        p.shape.name()
                    ),
                ))
            }
            (Operation::Union, Some((lo, hi)), Some(b)) => Some((
                std::array::from_fn(|k| lo[k].min(b.min[k])),
                std::array::from_fn(|k| hi[k].max(b.max[k])),
            )),
            (Operation::Intersection, Some((lo, hi)), Some(b)) => Some((
                std::array::from_fn(|k| lo[k].max(b.min[k])),
                std::array::from_fn(|k| hi[k].min(b.max[k])),
            )),
            (Operation::Intersection, None, Some(b)) => Some((b.min, b.max)),
            (_, current, _) => current,
        };
    }
    let Some((lo, hi)) = bounds else {
        return Err(Error::parameter(
            "domain.part",
            "the domain is unbounded: intersect the half-space with a bounded part",
        ));
    };
    if (0..D).any(|k| lo[k] >= hi[k]) {
        return Err(Error::parameter(
            "domain.part",
            "the domain is empty: its parts' bounding boxes do not overlap",
        ));
    }
    Aabb::new(lo, hi)
}

/// How many times finer than the particle spacing the boundary measures sample the
/// surfaces, by dimension (in 3D the samples grow with its square).
const MEASURE_REFINEMENT: [usize; 3] = [1, 8, 4];

/// Indexed points hashed into cells of side `2 dx`, for "which is nearest to `x`, within
/// `2 dx`?".
struct NearestSample<const D: usize> {
    /// The reach, 2 `dx`, and the side of the cells.
    reach: f64,
    cells: HashMap<[i64; D], Vec<(usize, Point<D>)>>,
}

impl<const D: usize> NearestSample<D> {
    fn new(dx: f64, points: impl Iterator<Item = (usize, Point<D>)>) -> Self {
        let reach = 2.0 * dx;
        let mut cells: HashMap<[i64; D], Vec<(usize, Point<D>)>> = HashMap::new();
        for (i, x) in points {
            cells.entry(cell_of(&x, reach)).or_default().push((i, x));
        }
        Self { reach, cells }
    }

    fn find(&self, x: &Point<D>) -> Option<usize> {
        let centre = cell_of(x, self.reach);
        let near = neighbourhood(&centre, 1)
            .filter_map(|key| self.cells.get(&key))
            .flatten()
            .map(|(i, p)| (norm(&sub(p, x)), *i))
            .filter(|(d, _)| *d <= self.reach);
        near.min_by(|a, b| a.0.total_cmp(&b.0)).map(|(_, i)| i)
    }
}

/// The cell of side `side` that holds `x`.
fn cell_of<const D: usize>(x: &Point<D>, side: f64) -> [i64; D] {
    std::array::from_fn(|k| (x[k] / side).floor() as i64)
}

/// Points hashed into cells of side `radius`, for "is any point within `radius`?".
pub(crate) struct SampleGrid<const D: usize> {
    radius: f64,
    cells: HashMap<[i64; D], Vec<Point<D>>>,
}

impl<const D: usize> SampleGrid<D> {
    pub(crate) fn new(radius: f64) -> Self {
        Self {
            radius,
            cells: HashMap::new(),
        }
    }

    fn cell(&self, x: &Point<D>) -> [i64; D] {
        cell_of(x, self.radius)
    }

    pub(crate) fn insert(&mut self, x: Point<D>) {
        self.cells.entry(self.cell(&x)).or_default().push(x);
    }

    /// Some point closer than `radius` to `x`.
    pub(crate) fn has_near(&self, x: &Point<D>) -> bool {
        self.has_within(x, self.radius)
    }

    /// Some point closer than `r` (at most `radius`) to `x`.
    pub(crate) fn has_within(&self, x: &Point<D>, r: f64) -> bool {
        debug_assert!(
            r <= self.radius,
            "has_within: {r} beyond the cells' {}",
            self.radius
        );
        neighbourhood(&self.cell(x), 1).any(|key| {
            self.cells
                .get(&key)
                .is_some_and(|v| v.iter().any(|p| norm(&sub(p, x)) < r))
        })
    }
}

/// The cells up to `reach` steps from cell `c` along every axis (axis 0 fastest).
pub(crate) fn neighbourhood<const D: usize>(
    c: &[i64; D],
    reach: i64,
) -> impl Iterator<Item = [i64; D]> + '_ {
    let width = (2 * reach + 1) as usize;
    (0..width.pow(D as u32)).map(move |o| {
        let i = lattice_index(o, &[width; D]);
        std::array::from_fn(|a| c[a] + i[a] as i64 - reach)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn disk(radius: f64) -> Shape<2> {
        Shape::ball([0.0, 0.0], radius).unwrap()
    }

    /// A hole cut at a corner of the square: the quarter circle on the boundary and the sides
    /// left of the square are measured to a fraction of the spacing. Measured: arc within
    /// 0.2-0.7 % at dx = 1/80 to 1/640; with whole coarse samples it was 3-4 % off.
    #[test]
    fn a_part_cut_by_another_is_measured_by_its_piece_on_the_boundary() {
        let square = Shape::Cuboid(Aabb::new([0.0, 0.0], [1.0, 1.0]).unwrap());
        let hole = Shape::ball([1.0, 1.0], 0.05).unwrap();
        let g = Geometry::new(
            vec![
                (square, Operation::Union, "sides".into()),
                (hole, Operation::Difference, "hole".into()),
            ],
            vec![],
        )
        .unwrap();
        for n in [80.0, 160.0, 320.0] {
            let b = g.boundary(1.0 / n);
            let length =
                |part: usize| -> f64 { b.iter().filter(|s| s.part == part).map(|s| s.area).sum() };
            let arc = 0.25 * std::f64::consts::TAU * 0.05;
            assert!(
                (length(1) - arc).abs() < 0.01 * arc,
                "n = {n}: arc {}",
                length(1)
            );
            assert!(
                (length(0) - 3.9).abs() < 0.5 / n,
                "n = {n}: sides {}",
                length(0)
            );
        }
    }

    #[test]
    fn an_annulus_keeps_both_circles_with_outward_normals() {
        let g = Geometry::new(
            vec![
                (disk(1.0), Operation::Union, "outer".into()),
                (disk(0.4), Operation::Difference, "hole".into()),
            ],
            vec![],
        )
        .unwrap();
        let b = g.boundary(0.05);
        let (outer, hole): (Vec<_>, Vec<_>) = b.iter().partition(|s| s.part == 0);
        assert_eq!(
            outer.len(),
            (2.0 * std::f64::consts::PI / 0.05).round() as usize
        );
        for s in &b {
            let r = norm(&s.position);
            let radial = s.position.map(|v| v / r);
            let sign = if s.part == 0 { 1.0 } else { -1.0 };
            for k in 0..2 {
                assert!((s.normal[k] - sign * radial[k]).abs() < 1e-12);
            }
        }
        let length: f64 = hole.iter().map(|s: &&BoundarySample<2>| s.area).sum();
        assert!((length - 0.8 * std::f64::consts::PI).abs() < 1e-12);
        assert!(g.distance(&[0.0, 0.0]) > 0.0 && g.distance(&[0.7, 0.0]) < 0.0);
    }

    #[test]
    fn an_l_shape_from_two_boxes_has_no_sample_on_the_removed_edges() {
        let unit = Shape::cuboid(Aabb::<2>::unit());
        let corner = Shape::cuboid(Aabb::new([0.5, 0.5], [1.0, 1.0]).unwrap());
        let g = Geometry::new(
            vec![
                (unit, Operation::Union, "outer".into()),
                (corner, Operation::Difference, "notch".into()),
            ],
            vec![],
        )
        .unwrap();
        let b = g.boundary(0.1);
        // the removed square's right and top edges coincide with the box's: not a boundary
        assert!(b
            .iter()
            .all(|s| !(s.position[0] > 0.55 && s.position[1] > 0.55)));
        // the re-entrant corner and the L's corners at (1, 0.5) and (0.5, 1) are there
        for c in [[0.5, 0.5], [1.0, 0.5], [0.5, 1.0], [0.0, 0.0]] {
            assert!(
                b.iter()
                    .any(|s| norm(&[s.position[0] - c[0], s.position[1] - c[1]]) < 1e-12),
                "{c:?}"
            );
        }
        let perimeter: f64 = b.iter().map(|s| s.area).sum();
        assert!((perimeter - 4.0).abs() < 0.15, "{perimeter}");
    }

    /// The largest distance between a sample's normal and `exact` at its position, over the
    /// samples `keep` selects.
    fn worst_normal<const D: usize>(
        g: &Geometry<D>,
        dx: f64,
        keep: impl Fn(&Point<D>) -> bool,
        exact: impl Fn(&Point<D>) -> Vector<D>,
    ) -> (f64, usize) {
        let samples: Vec<_> = g
            .boundary(dx)
            .into_iter()
            .filter(|s| keep(&s.position))
            .collect();
        let worst = samples
            .iter()
            .map(|s| {
                let e = exact(&s.position);
                norm::<D>(&std::array::from_fn(|k| s.normal[k] - e[k]))
            })
            .fold(0.0, f64::max);
        (worst, samples.len())
    }

    fn one<const D: usize>(shape: Shape<D>) -> Geometry<D> {
        Geometry::new(vec![(shape, Operation::Union, "b".into())], vec![]).unwrap()
    }

    #[test]
    fn normals_are_exact_on_analytic_shapes_away_from_corners_and_edges() {
        let radial2 = |c: [f64; 2]| {
            move |x: &Point<2>| {
                let d = [x[0] - c[0], x[1] - c[1]];
                d.map(|v| v / norm(&d))
            }
        };
        let all = |_: &Point<2>| true;
        let (e, n) = worst_normal(
            &one(Shape::ball([0.3, -0.2], 0.7).unwrap()),
            0.02,
            all,
            radial2([0.3, -0.2]),
        );
        assert!(e < 1e-8 && n > 200, "disk: {e} over {n}");
        let (a, b) = (0.9, 0.3);
        let (e, n) = worst_normal(
            &one(Shape::ellipsoid([0.0, 0.0], [a, b]).unwrap()),
            0.02,
            all,
            |x| {
                let g = [x[0] / (a * a), x[1] / (b * b)];
                g.map(|v| v / norm(&g))
            },
        );
        assert!(e < 1e-8 && n > 100, "ellipse: {e} over {n}");
        // an implicit circle: normals from the formula's gradient
        let sdf = Shape::Implicit {
            value: Arc::new(|x: &Point<2>| x[0] * x[0] + x[1] * x[1] - 0.25),
            gradient: Arc::new(|x: &Point<2>| [2.0 * x[0], 2.0 * x[1]]),
            bounds: Aabb::new([-1.0, -1.0], [1.0, 1.0]).unwrap(),
        };
        let (e, n) = worst_normal(&one(sdf), 0.02, all, radial2([0.0, 0.0]));
        assert!(e < 1e-8 && n > 100, "implicit circle: {e} over {n}");
        // box faces, corners excepted (their normal is the bisector, checked apart)
        let b = Aabb::new([0.0, 0.0], [2.0, 1.0]).unwrap();
        let face = |x: &Point<2>| {
            let on = [x[0] == 0.0 || x[0] == 2.0, x[1] == 0.0 || x[1] == 1.0];
            on[0] != on[1]
        };
        let (e, n) = worst_normal(&one(Shape::cuboid(b)), 0.1, face, |x| {
            if x[0] == 0.0 {
                [-1.0, 0.0]
            } else if x[0] == 2.0 {
                [1.0, 0.0]
            } else if x[1] == 0.0 {
                [0.0, -1.0]
            } else {
                [0.0, 1.0]
            }
        });
        assert!(e < 1e-12 && n == 56, "box faces: {e} over {n}");
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let (e, n) = worst_normal(
            &one(Shape::cuboid(b)),
            0.1,
            |x| !face(x),
            |x| {
                [
                    if x[0] == 0.0 { -h } else { h },
                    if x[1] == 0.0 { -h } else { h },
                ]
            },
        );
        assert!(e < 1e-12 && n == 4, "box corners: {e} over {n}");
        // 3D: a sphere, and a cylinder's side away from its end rings
        let radial3 = |x: &Point<3>| x.map(|v| v / norm(x));
        let (e, n) = worst_normal(
            &one(Shape::ball([0.0; 3], 1.0).unwrap()),
            0.1,
            |_| true,
            radial3,
        );
        assert!(e < 1e-8 && n > 1000, "sphere: {e} over {n}");
        let cyl = Shape::cylinder([0.0, 0.0, -1.0], [0.0, 0.0, 1.0], 0.5).unwrap();
        let side = |x: &Point<3>| x[2].abs() < 1.0 - 1e-9 && (x[0].hypot(x[1]) - 0.5).abs() < 1e-9;
        let (e, n) = worst_normal(&one(cyl.clone()), 0.1, side, |x| {
            let r = x[0].hypot(x[1]);
            [x[0] / r, x[1] / r, 0.0]
        });
        assert!(e < 1e-8 && n > 500, "cylinder side: {e} over {n}");
        let cap = |x: &Point<3>| x[2].abs() == 1.0 && x[0].hypot(x[1]) < 0.5 - 1e-9;
        let (e, n) = worst_normal(&one(cyl), 0.1, cap, |x| [0.0, 0.0, x[2].signum()]);
        assert!(e < 1e-12 && n > 50, "cylinder caps: {e} over {n}");
    }

    #[test]
    fn polygons_and_surfaces_from_files_have_their_edges_and_facets_normals() {
        let shipped = |f: &str| {
            std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../../cases/geometry")
                .join(f)
        };
        // the GeoJSON plate: samples on edges carry the edge's outward normal
        let plate = files::read_polygon(&shipped("plate_holes.geojson")).unwrap();
        let g = one(Shape::polygon(Arc::new(plate)).unwrap());
        assert!(
            g.distance(&[0.5, 0.5]) > 0.0
                && g.distance(&[1.0, 0.5]) < 0.0
                && g.distance(&[1.4, 0.5]) > 0.0
        );
        let b = g.boundary(0.02);
        for s in &b {
            let [x, y] = s.position;
            let on_outline = x == 0.0 || x == 2.0 || y == 0.0 || y == 1.0;
            let corner = (x == 0.0 || x == 2.0) && (y == 0.0 || y == 1.0);
            if on_outline && !corner {
                let n = if x == 0.0 {
                    [-1.0, 0.0]
                } else if x == 2.0 {
                    [1.0, 0.0]
                } else if y == 0.0 {
                    [0.0, -1.0]
                } else {
                    [0.0, 1.0]
                };
                assert_eq!(s.normal, n, "{:?}", s.position);
            }
            // a step along the normal leaves the domain, a step back enters it
            let step = |t: f64| [x + t * s.normal[0], y + t * s.normal[1]];
            assert!(
                g.distance(&step(1e-6)) > 0.0 && g.distance(&step(-1e-6)) < 0.0,
                "{:?}",
                s.position
            );
        }
        // the STL bore: every sample's normal is its facet's, horizontal on the side
        let bore = files::read_stl(&shipped("bore.stl")).unwrap();
        let g = one(Shape::mesh(Arc::new(bore)).unwrap());
        assert!(g.distance(&[0.5, 0.5, 0.5]) < 0.0 && g.distance(&[0.9, 0.5, 0.5]) > 0.0);
        let b = g.boundary(0.05);
        let side: Vec<_> = b
            .iter()
            .filter(|s| s.position[2] > -0.5 + 1e-6 && s.position[2] < 1.5 - 1e-6)
            .collect();
        assert!(side.len() > 500);
        for s in side {
            let r = [s.position[0] - 0.5, s.position[1] - 0.5];
            let radial = r.map(|v| v / r[0].hypot(r[1]));
            // a facet's normal is within half a facet's angle (pi/128) of the radial direction
            assert!(s.normal[2].abs() < 1e-6, "{:?}", s.normal);
            let cos = radial[0] * s.normal[0] + radial[1] * s.normal[1];
            assert!(cos > (std::f64::consts::PI / 128.0).cos() - 1e-6, "{cos}");
        }
    }

    #[test]
    fn bad_polygons_and_surfaces_are_errors() {
        // found by the fuzzer: an empty position indexed out of bounds
        let text = r#"{"type": "Polygon", "coordinates": [[[0, 0], [1, 0], [], [0, 0]]]}"#;
        let e = files::polygon_from_geojson(text, std::path::Path::new("p.geojson")).unwrap_err();
        assert!(e.to_string().contains("not finite"), "{e}");
        let bowtie = vec![[0.0, 0.0], [3.0, 1.0], [3.0, 0.0], [0.0, 2.0]];
        let e = Polygon::new(vec![(bowtie, vec![])]).unwrap_err();
        assert!(e.to_string().contains("crosses itself"), "{e}");
        let square = vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        let outside = vec![[2.0, 2.0], [3.0, 2.0], [3.0, 3.0]];
        let e = Polygon::new(vec![(square.clone(), vec![outside])]).unwrap_err();
        assert!(e.to_string().contains("not inside"), "{e}");
        let e = Polygon::new(vec![(vec![[0.0, 0.0], [1.0, 0.0]], vec![])]).unwrap_err();
        assert!(e.to_string().contains("at least 3"), "{e}");
        // a tetrahedron, then without one face
        let v = vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
        ];
        let t = vec![[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]];
        assert!(Surface::new(v.clone(), t.clone(), "t").is_ok());
        let e = Surface::new(v.clone(), t[..3].to_vec(), "t").unwrap_err();
        assert!(e.to_string().contains("not closed"), "{e}");
        let e = Surface::new(v.clone(), vec![], "t").unwrap_err();
        assert!(e.to_string().contains("no triangles"), "{e}");
        let mut flipped = t.clone();
        flipped[0] = [0, 1, 2];
        let e = Surface::new(v, flipped, "t").unwrap_err();
        assert!(e.to_string().contains("consistently oriented"), "{e}");
    }

    #[test]
    fn unbounded_and_empty_domains_are_errors() {
        let half = Shape::half_space([0.0, 0.0], [1.0, 0.0]).unwrap();
        let e = Geometry::new(vec![(half, Operation::Union, "h".into())], vec![]).unwrap_err();
        assert!(e.to_string().contains("unbounded"), "{e}");
        let far = Shape::ball([5.0, 5.0], 1.0).unwrap();
        let e = Geometry::new(
            vec![
                (disk(1.0), Operation::Union, "a".into()),
                (far, Operation::Intersection, "b".into()),
            ],
            vec![],
        )
        .unwrap_err();
        assert!(e.to_string().contains("empty"), "{e}");
    }
}
