//! The primitives: signed distance, bounding box and surface samples of each.

use crate::error::{Error, Result};
use crate::geometry::{cross, dot, lattice_index, norm, sub, Aabb, Point, Vector};
use std::f64::consts::PI;
use std::sync::Arc;

/// A scalar field on points (an implicit domain's formula).
pub type Field<const D: usize> = Arc<dyn Fn(&Point<D>) -> f64 + Send + Sync>;
/// Its gradient.
pub type GradientField<const D: usize> = Arc<dyn Fn(&Point<D>) -> Vector<D> + Send + Sync>;

/// A primitive domain.
#[derive(Clone)]
pub enum Shape<const D: usize> {
    /// An axis-aligned box.
    Cuboid(Aabb<D>),
    /// A disk (2D) or ball (3D).
    Ball {
        /// Centre.
        centre: Point<D>,
        /// Radius.
        radius: f64,
    },
    /// An axis-aligned ellipse or ellipsoid.
    Ellipsoid {
        /// Centre.
        centre: Point<D>,
        /// Semi-axes along x, y (, z).
        semi_axes: Vector<D>,
    },
    /// A finite circular cylinder (3D) between two points.
    Cylinder {
        /// Centre of one end.
        from: Point<D>,
        /// Centre of the other end.
        to: Point<D>,
        /// Radius.
        radius: f64,
    },
    /// $\{x : n\cdot(x - p) \le 0\}$, $n$ the outward unit normal.
    HalfSpace {
        /// A point on the plane.
        point: Point<D>,
        /// Outward unit normal.
        normal: Vector<D>,
    },
    /// A 2D polygon region (holes allowed), from vertices, CSV or GeoJSON.
    Polygon(Arc<super::polygon::Polygon>),
    /// A region bounded by a closed triangle surface (3D, from STL).
    Mesh(Arc<super::polygon::Surface>),
    /// $\{x : f(x) < 0\}$ inside a given box.
    Implicit {
        /// $f$.
        value: Field<D>,
        /// $\nabla f$.
        gradient: GradientField<D>,
        /// A box that contains the domain.
        bounds: Aabb<D>,
    },
}

fn positive(what: &str, v: f64) -> Result<f64> {
    match v.is_finite() && v > 0.0 {
        true => Ok(v),
        false => Err(Error::parameter(what, format!("must be positive, got {v}"))),
    }
}

impl<const D: usize> Shape<D> {
    /// A box.
    pub fn cuboid(b: Aabb<D>) -> Self {
        Shape::Cuboid(b)
    }

    /// A disk or ball.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for a radius that is not positive.
    pub fn ball(centre: Point<D>, radius: f64) -> Result<Self> {
        Ok(Shape::Ball {
            centre,
            radius: positive("radius", radius)?,
        })
    }

    /// An axis-aligned ellipse or ellipsoid.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for a semi-axis that is not positive.
    pub fn ellipsoid(centre: Point<D>, semi_axes: Vector<D>) -> Result<Self> {
        for a in semi_axes {
            positive("semi_axes", a)?;
        }
        Ok(Shape::Ellipsoid { centre, semi_axes })
    }

    /// A cylinder (3D only).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] outside 3D, for equal ends or a radius that is not positive.
    pub fn cylinder(from: Point<D>, to: Point<D>, radius: f64) -> Result<Self> {
        if D != 3 {
            return Err(Error::parameter(
                "shape",
                "a cylinder is 3D; in 2D use a box",
            ));
        }
        positive(
            "length of the cylinder (|to - from|)",
            norm(&sub(&to, &from)),
        )?;
        Ok(Shape::Cylinder {
            from,
            to,
            radius: positive("radius", radius)?,
        })
    }

    /// A half-space; `normal` (outward) need not be of unit length.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for a zero or non-finite normal.
    pub fn half_space(point: Point<D>, normal: Vector<D>) -> Result<Self> {
        let l = norm(&normal);
        if !(l.is_finite() && l > 0.0) {
            return Err(Error::parameter("normal", "must be a non-zero vector"));
        }
        Ok(Shape::HalfSpace {
            point,
            normal: normal.map(|v| v / l),
        })
    }

    /// A polygon region (2D only).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] outside 2D.
    pub fn polygon(p: Arc<super::polygon::Polygon>) -> Result<Self> {
        match D {
            2 => Ok(Shape::Polygon(p)),
            _ => Err(Error::parameter("shape", "a polygon is 2D; in 3D use stl")),
        }
    }

    /// A region bounded by a closed triangle surface (3D only).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] outside 3D.
    pub fn mesh(m: Arc<super::polygon::Surface>) -> Result<Self> {
        match D {
            3 => Ok(Shape::Mesh(m)),
            _ => Err(Error::parameter(
                "shape",
                "an STL surface is 3D; in 2D use a polygon",
            )),
        }
    }

    /// The shape's name in case files.
    pub fn name(&self) -> &'static str {
        match self {
            Shape::Cuboid(_) => "box",
            Shape::Ball { .. } => "ball",
            Shape::Ellipsoid { .. } => "ellipsoid",
            Shape::Cylinder { .. } => "cylinder",
            Shape::HalfSpace { .. } => "half-space",
            Shape::Polygon(_) => "polygon",
            Shape::Mesh(_) => "stl",
            Shape::Implicit { .. } => "sdf",
        }
    }

    /// The bounding box; `None` for a half-space.
    pub fn bounds(&self) -> Option<Aabb<D>> {
        let around = |c: &Point<D>, r: &Vector<D>| Aabb {
            min: std::array::from_fn(|k| c[k] - r[k]),
            max: std::array::from_fn(|k| c[k] + r[k]),
        };
        match self {
            Shape::Cuboid(b) | Shape::Implicit { bounds: b, .. } => Some(*b),
            Shape::Ball { centre, radius } => Some(around(centre, &[*radius; D])),
            Shape::Ellipsoid { centre, semi_axes } => Some(around(centre, semi_axes)),
            Shape::Cylinder { from, to, radius } => Some(Aabb {
                min: std::array::from_fn(|k| from[k].min(to[k]) - radius),
                max: std::array::from_fn(|k| from[k].max(to[k]) + radius),
            }),
            Shape::Polygon(p) => Some(in_dimension_box(p.bounds())),
            Shape::Mesh(m) => Some(in_dimension_box(m.bounds())),
            Shape::HalfSpace { .. } => None,
        }
    }

    /// Signed distance to the surface, negative inside (an estimate for the ellipsoid and the
    /// implicit shape: $f/|\nabla f|$).
    pub fn distance(&self, x: &Point<D>) -> f64 {
        match self {
            Shape::Cuboid(b) => {
                let q: Vector<D> = std::array::from_fn(|k| {
                    (x[k] - 0.5 * (b.min[k] + b.max[k])).abs() - 0.5 * (b.max[k] - b.min[k])
                });
                let outside = norm(&q.map(|v| v.max(0.0)));
                let inside = q.iter().cloned().fold(f64::NEG_INFINITY, f64::max).min(0.0);
                outside + inside
            }
            Shape::Ball { centre, radius } => norm(&sub(x, centre)) - radius,
            Shape::Ellipsoid { centre, semi_axes } => {
                let d = sub(x, centre);
                let f = (0..D)
                    .map(|k| (d[k] / semi_axes[k]).powi(2))
                    .sum::<f64>()
                    .sqrt();
                let g: Vector<D> = std::array::from_fn(|k| d[k] / semi_axes[k].powi(2));
                // f - 1 over |grad f| = |g| / f
                match f > 0.0 {
                    true => (f - 1.0) * f / norm(&g),
                    false => -semi_axes.iter().cloned().fold(f64::INFINITY, f64::min),
                }
            }
            Shape::Cylinder { from, to, radius } => {
                let axis = sub(to, from);
                let length = norm(&axis);
                let a = axis.map(|v| v / length);
                let d = sub(x, from);
                let t = dot(&d, &a);
                let radial = norm::<D>(&std::array::from_fn(|k| d[k] - t * a[k]));
                let q = [radial - radius, (t - 0.5 * length).abs() - 0.5 * length];
                norm(&q.map(|v| v.max(0.0))) + q[0].max(q[1]).min(0.0)
            }
            Shape::HalfSpace { point, normal } => dot(&sub(x, point), normal),
            Shape::Polygon(p) => p.distance([x[0], x[1]]),
            Shape::Mesh(m) => m.distance([x[0], x[1], x[2]]),
            Shape::Implicit {
                value, gradient, ..
            } => {
                let f = value(x);
                f / norm(&gradient(x)).max(1e-300)
            }
        }
    }

    /// False for a triangle surface and a formula, whose samples follow the triangles and the
    /// lattice: sampling them finer than the particle spacing costs more than it measures
    /// (a finely triangulated surface already has many samples per particle spacing).
    pub(super) fn is_sampled_finely(&self) -> bool {
        !matches!(self, Shape::Mesh(_) | Shape::Implicit { .. })
    }

    /// Samples of the surface at spacing about `dx`: (point, outward unit normal, measure).
    /// A half-space is sampled inside `domain` only.
    pub(super) fn surface(&self, dx: f64, domain: &Aabb<D>) -> Vec<(Point<D>, Vector<D>, f64)> {
        match self {
            Shape::Cuboid(b) => cuboid_surface(b, dx),
            Shape::Ball { centre, radius } => ellipsoid_surface(centre, &[*radius; D], dx),
            Shape::Ellipsoid { centre, semi_axes } => ellipsoid_surface(centre, semi_axes, dx),
            Shape::Cylinder { from, to, radius } => cylinder_surface(from, to, *radius, dx),
            Shape::HalfSpace { point, normal } => plane_surface(point, normal, domain, dx),
            Shape::Polygon(p) => in_dimension(p.samples(dx)),
            Shape::Mesh(m) => in_dimension(m.samples(dx)),
            Shape::Implicit {
                value,
                gradient,
                bounds,
            } => implicit_surface(value, gradient, bounds, dx),
        }
    }
}

/// Bounds computed in dimension `E` (the shape's, which is `D`) as a `D`-box.
fn in_dimension_box<const D: usize, const E: usize>((lo, hi): ([f64; E], [f64; E])) -> Aabb<D> {
    Aabb {
        min: std::array::from_fn(|k| lo[k]),
        max: std::array::from_fn(|k| hi[k]),
    }
}

/// Samples computed in dimension `E` (the shape's, which is `D`) as `D`-arrays.
fn in_dimension<const D: usize, const E: usize>(
    samples: Vec<([f64; E], [f64; E], f64)>,
) -> Vec<(Point<D>, Vector<D>, f64)> {
    samples
        .into_iter()
        .map(|(x, n, a)| {
            (
                std::array::from_fn(|k| x[k]),
                std::array::from_fn(|k| n[k]),
                a,
            )
        })
        .collect()
}

fn unit<const D: usize>(v: Vector<D>) -> Vector<D> {
    let l = norm(&v);
    v.map(|x| x / l)
}

/// The nodes of the box's lattice (about `dx` per cell) that lie on its faces; the normal at an
/// edge or corner is the normalised sum of its faces' normals, the measure the sum of its
/// faces' trapezoid weights.
fn cuboid_surface<const D: usize>(b: &Aabb<D>, dx: f64) -> Vec<(Point<D>, Vector<D>, f64)> {
    let lengths = b.lengths();
    let cells: [usize; D] = std::array::from_fn(|k| ((lengths[k] / dx).round() as usize).max(1));
    let h: [f64; D] = std::array::from_fn(|k| lengths[k] / cells[k] as f64);
    let nodes: [usize; D] = cells.map(|c| c + 1);
    // the face nodes in lattice order (axis 0 fastest) without visiting the inside: a row along
    // axis 0 lies on a face whole if another axis is at its end, else only its two ends do
    let face_nodes = (0..nodes[1..].iter().product::<usize>()).flat_map(|row| {
        let start = row * nodes[0];
        let at = lattice_index(start, &nodes);
        let whole = (1..D).any(|k| at[k] == 0 || at[k] == cells[k]);
        let ends = [0, cells[0]].into_iter().filter(move |_| !whole);
        (0..nodes[0])
            .filter(move |_| whole)
            .chain(ends)
            .map(move |i0| start + i0)
    });
    let mut out = Vec::new();
    for idx in face_nodes {
        let i = lattice_index(idx, &nodes);
        let side: [f64; D] = std::array::from_fn(|k| match i[k] {
            0 => -1.0,
            ik if ik == cells[k] => 1.0,
            _ => 0.0,
        });
        if side.iter().all(|&s| s == 0.0) {
            continue;
        }
        let p: Point<D> = std::array::from_fn(|k| match i[k] {
            ik if ik == cells[k] => b.max[k],
            ik => b.min[k] + ik as f64 * h[k],
        });
        // the trapezoid weight of the node on each face it lies on
        let weight = |face_axis: usize| {
            (0..D)
                .filter(|&k| k != face_axis)
                .map(|k| if side[k] != 0.0 { 0.5 * h[k] } else { h[k] })
                .product::<f64>()
        };
        let area: f64 = (0..D).filter(|&k| side[k] != 0.0).map(weight).sum();
        out.push((p, unit(side), area));
    }
    out
}

/// A circle by equal angles (a ball), an ellipse by equal arclength; a sphere or ellipsoid by
/// a Fibonacci lattice of the unit sphere (area $4\pi r^2/N$ each; an ellipsoid's points are
/// the sphere's, stretched); an interval's two ends.
fn ellipsoid_surface<const D: usize>(
    centre: &Point<D>,
    a: &Vector<D>,
    dx: f64,
) -> Vec<(Point<D>, Vector<D>, f64)> {
    let point = |s: &Vector<D>| -> (Point<D>, Vector<D>) {
        let p = std::array::from_fn(|k| centre[k] + a[k] * s[k]);
        (p, unit(std::array::from_fn(|k| s[k] / a[k])))
    };
    match D {
        1 => [-1.0, 1.0]
            .iter()
            .map(|&s| {
                let (p, n) = point(&[s; D]);
                (p, n, 1.0)
            })
            .collect(),
        2 => ellipse_arclength(a[0], a[1], dx)
            .into_iter()
            .map(|(t, ds)| {
                let mut s = [0.0; D];
                s[0] = t.cos();
                s[1] = t.sin();
                let (p, n) = point(&s);
                (p, n, ds)
            })
            .collect(),
        _ => {
            let area = ellipsoid_area(a[0], a[1], a[2]);
            let count = ((area / (dx * dx)).round() as usize).max(4);
            let golden = PI * (3.0 - 5f64.sqrt());
            (0..count)
                .map(|i| {
                    let z = 1.0 - (2.0 * i as f64 + 1.0) / count as f64;
                    let r = (1.0 - z * z).sqrt();
                    let t = golden * i as f64;
                    let mut s = [0.0; D];
                    s[0] = r * t.cos();
                    s[1] = r * t.sin();
                    s[2] = z;
                    let (p, n) = point(&s);
                    (p, n, area / count as f64)
                })
                .collect()
        }
    }
}

/// Parameters $t$ of points at equal arclength on the ellipse $(a\cos t, b\sin t)$, about
/// `dx` apart, with the arclength each stands for.
fn ellipse_arclength(a: f64, b: f64, dx: f64) -> Vec<(f64, f64)> {
    let fine = 64 * (((a.max(b) * 2.0 * PI) / dx).ceil() as usize).max(8);
    let speed = |t: f64| (a * a * t.sin().powi(2) + b * b * t.cos().powi(2)).sqrt();
    let mut cumulative = vec![0.0; fine + 1];
    for k in 0..fine {
        let (t0, t1) = (
            2.0 * PI * k as f64 / fine as f64,
            2.0 * PI * (k + 1) as f64 / fine as f64,
        );
        // Simpson on each fine step
        let s = (t1 - t0) / 6.0 * (speed(t0) + 4.0 * speed(0.5 * (t0 + t1)) + speed(t1));
        cumulative[k + 1] = cumulative[k] + s;
    }
    let perimeter = cumulative[fine];
    let count = ((perimeter / dx).round() as usize).max(3);
    (0..count)
        .map(|i| {
            let target = perimeter * i as f64 / count as f64;
            let k = cumulative.partition_point(|&c| c <= target).clamp(1, fine) - 1;
            let frac = (target - cumulative[k]) / (cumulative[k + 1] - cumulative[k]);
            (
                2.0 * PI * (k as f64 + frac) / fine as f64,
                perimeter / count as f64,
            )
        })
        .collect()
}

/// Knud Thomsen's approximation of an ellipsoid's area (relative error below 1.1 %; exact for
/// a sphere).
fn ellipsoid_area(a: f64, b: f64, c: f64) -> f64 {
    let p = 1.6075;
    let m = ((a * b).powf(p) + (a * c).powf(p) + (b * c).powf(p)) / 3.0;
    4.0 * PI * m.powf(1.0 / p)
}

/// Two unit vectors orthogonal to `a` and to each other (3D).
fn tangents<const D: usize>(a: &Vector<D>) -> (Vector<D>, Vector<D>) {
    let helper = if a[0].abs() < 0.9 { 0 } else { 1 };
    let mut e = [0.0; D];
    e[helper] = 1.0;
    let u = unit(std::array::from_fn(|k| e[k] - dot(&e, a) * a[k]));
    let v = cross(&[a[0], a[1], a[2]], &[u[0], u[1], u[2]]);
    (u, std::array::from_fn(|k| v[k]))
}

/// Rings on the side (the two end rings are the edges: normal between radial and axial) and
/// concentric rings on the caps.
fn cylinder_surface<const D: usize>(
    from: &Point<D>,
    to: &Point<D>,
    radius: f64,
    dx: f64,
) -> Vec<(Point<D>, Vector<D>, f64)> {
    let axis = sub(to, from);
    let length = norm(&axis);
    let a = axis.map(|v| v / length);
    let (u, v) = tangents(&a);
    let rows = ((length / dx).round() as usize).max(1);
    let around = ((2.0 * PI * radius / dx).round() as usize).max(3);
    let rings = ((radius / dx).round() as usize).max(1);
    let dr = radius / rings as f64;
    let at = |t: f64, rho: f64, theta: f64| -> Point<D> {
        std::array::from_fn(|k| {
            from[k] + t * a[k] + rho * (theta.cos() * u[k] + theta.sin() * v[k])
        })
    };
    let radial = |theta: f64| -> Vector<D> {
        std::array::from_fn(|k| theta.cos() * u[k] + theta.sin() * v[k])
    };
    let mut out = Vec::new();
    let side = 2.0 * PI * radius / around as f64 * length / rows as f64;
    for j in 0..=rows {
        let t = length * j as f64 / rows as f64;
        let end = if j == 0 {
            -1.0
        } else if j == rows {
            1.0
        } else {
            0.0
        };
        for k in 0..around {
            let theta = 2.0 * PI * k as f64 / around as f64;
            let r = radial(theta);
            let n = unit(std::array::from_fn(|c| r[c] + end * a[c]));
            let cap_share = PI * (radius * radius - (radius - 0.5 * dr).powi(2)) / around as f64;
            let area = if end == 0.0 {
                side
            } else {
                0.5 * side + cap_share
            };
            out.push((at(t, radius, theta), n, area));
        }
    }
    for (t, end) in [(0.0, -1.0), (length, 1.0)] {
        let n: Vector<D> = a.map(|c| end * c);
        out.push((at(t, 0.0, 0.0), n, PI * (0.5 * dr).powi(2)));
        for i in 1..rings {
            let rho = i as f64 * dr;
            let count = ((2.0 * PI * rho / dx).round() as usize).max(3);
            for k in 0..count {
                let theta = 2.0 * PI * (k as f64 + 0.5 * (i % 2) as f64) / count as f64;
                out.push((at(t, rho, theta), n, 2.0 * PI * rho * dr / count as f64));
            }
        }
    }
    out
}

/// A lattice on the plane, spacing `dx`, covering `domain`.
fn plane_surface<const D: usize>(
    point: &Point<D>,
    normal: &Vector<D>,
    domain: &Aabb<D>,
    dx: f64,
) -> Vec<(Point<D>, Vector<D>, f64)> {
    let centre: Point<D> = std::array::from_fn(|k| 0.5 * (domain.min[k] + domain.max[k]));
    let offset = dot(&sub(&centre, point), normal);
    let foot: Point<D> = std::array::from_fn(|k| centre[k] - offset * normal[k]);
    let reach = 0.5 * norm(&domain.lengths());
    let steps = (reach / dx).ceil() as i64;
    let area = dx.powi(D as i32 - 1);
    match D {
        1 => vec![(*point, *normal, 1.0)],
        2 => {
            let t = [-normal[1], normal[0]];
            (-steps..=steps)
                .map(|i| {
                    let s = i as f64 * dx;
                    (std::array::from_fn(|k| foot[k] + s * t[k]), *normal, area)
                })
                .collect()
        }
        _ => {
            let (u, v) = tangents(normal);
            let mut out = Vec::new();
            for i in -steps..=steps {
                for j in -steps..=steps {
                    let (s, r) = (i as f64 * dx, j as f64 * dx);
                    out.push((
                        std::array::from_fn(|k| foot[k] + s * u[k] + r * v[k]),
                        *normal,
                        area,
                    ));
                }
            }
            out
        }
    }
}

/// The lattice nodes of `bounds` within `dx` of $f = 0$, moved onto it by Newton steps along
/// $\nabla f$, normal $\nabla f/|\nabla f|$, measure $\Delta x^{D-1}$ each (an estimate: the
/// samples' spacing varies between about 0.5 and 1 $\Delta x$ before the thinning).
fn implicit_surface<const D: usize>(
    value: &Field<D>,
    gradient: &GradientField<D>,
    bounds: &Aabb<D>,
    dx: f64,
) -> Vec<(Point<D>, Vector<D>, f64)> {
    let lengths = bounds.lengths();
    let cells: [usize; D] = std::array::from_fn(|k| ((lengths[k] / dx).ceil() as usize).max(1));
    let nodes: [usize; D] = cells.map(|c| c + 1);
    let area = dx.powi(D as i32 - 1);
    let tolerance = 1e-12 * norm(&lengths);
    let mut out = Vec::new();
    for idx in 0..nodes.iter().product() {
        let i = lattice_index(idx, &nodes);
        let mut x: Point<D> = std::array::from_fn(|k| bounds.min[k] + i[k] as f64 * dx);
        let g = gradient(&x);
        if value(&x).abs() / norm(&g).max(1e-300) >= dx {
            continue;
        }
        for _ in 0..30 {
            let (f, g) = (value(&x), gradient(&x));
            let gg = dot(&g, &g);
            if !(gg > 0.0 && f.is_finite()) {
                break;
            }
            x = std::array::from_fn(|k| x[k] - f * g[k] / gg);
        }
        let (f, g) = (value(&x), gradient(&x));
        let inside_bounds = (0..D).all(|k| x[k] >= bounds.min[k] && x[k] <= bounds.max[k]);
        if inside_bounds && (f / norm(&g).max(1e-300)).abs() < tolerance {
            out.push((x, unit(g), area));
        }
    }
    out
}
