//! `[domain]`: a box (`min`, `max`), or parts (`[[domain.part]]`) combined in order and
//! boundary labels (`[[domain.label]]`), kept dimension-free until [`DomainDesc::geometry`].

use super::sections::Parsing;
use super::spec::{DomainSpec, PartSpec};
use crate::domain::{Geometry, Operation, Predicate, Shape};
use crate::error::Result;
use crate::geometry::Aabb;
use crate::problem::expr::Expr;
use std::sync::Arc;

/// One part as read: its shape's numbers, how it combines, its name.
#[derive(Clone, Debug)]
pub(super) struct PartDesc {
    shape: ShapeDesc,
    operation: Operation,
    name: String,
}

#[derive(Clone, Debug)]
enum ShapeDesc {
    Cuboid {
        min: Vec<f64>,
        max: Vec<f64>,
    },
    Ball {
        centre: Vec<f64>,
        radius: f64,
    },
    Ellipsoid {
        centre: Vec<f64>,
        semi_axes: Vec<f64>,
    },
    Cylinder {
        from: Vec<f64>,
        to: Vec<f64>,
        radius: f64,
    },
    HalfSpace {
        point: Vec<f64>,
        normal: Vec<f64>,
    },
    Implicit {
        sdf: Expr,
        min: Vec<f64>,
        max: Vec<f64>,
    },
    Polygon(Arc<crate::domain::Polygon>),
    Mesh(Arc<crate::domain::Surface>),
}

/// A shaped domain as read.
#[derive(Clone, Debug)]
pub(super) struct DomainDesc {
    parts: Vec<PartDesc>,
    labels: Vec<(String, Expr)>,
    /// The boundary names, in bit order.
    pub(super) names: Vec<String>,
    /// The bounding box.
    pub(super) min: Vec<f64>,
    pub(super) max: Vec<f64>,
}

fn array<const D: usize>(v: &[f64]) -> [f64; D] {
    std::array::from_fn(|k| v[k])
}

impl DomainDesc {
    /// The geometry in dimension `D` (the case's).
    ///
    /// # Errors
    /// [`crate::Error::InvalidParameter`] for invalid shapes or an unbounded or empty domain.
    pub(super) fn geometry<const D: usize>(&self) -> Result<Geometry<D>> {
        let parts = self
            .parts
            .iter()
            .map(|p| Ok((shape::<D>(&p.shape)?, p.operation, p.name.clone())))
            .collect::<Result<Vec<_>>>()?;
        let labels = self
            .labels
            .iter()
            .map(|(name, e)| {
                let c = e.compile();
                let holds: Predicate<D> = Arc::new(move |x| c.eval(x) > 0.5);
                (name.clone(), holds)
            })
            .collect();
        Geometry::new(parts, labels)
    }
}

fn shape<const D: usize>(s: &ShapeDesc) -> Result<Shape<D>> {
    Ok(match s {
        ShapeDesc::Cuboid { min, max } => Shape::cuboid(Aabb::new(array(min), array(max))?),
        ShapeDesc::Ball { centre, radius } => Shape::ball(array(centre), *radius)?,
        ShapeDesc::Ellipsoid { centre, semi_axes } => {
            Shape::ellipsoid(array(centre), array(semi_axes))?
        }
        ShapeDesc::Cylinder { from, to, radius } => {
            Shape::cylinder(array(from), array(to), *radius)?
        }
        ShapeDesc::HalfSpace { point, normal } => Shape::half_space(array(point), array(normal))?,
        ShapeDesc::Polygon(p) => Shape::polygon(p.clone())?,
        ShapeDesc::Mesh(m) => Shape::mesh(m.clone())?,
        ShapeDesc::Implicit { sdf, min, max } => {
            let value = sdf.compile();
            let gradient: Vec<_> = (0..D).map(|k| sdf.derivative(k).compile()).collect();
            Shape::Implicit {
                value: Arc::new(move |x| value.eval(x)),
                gradient: Arc::new(move |x| std::array::from_fn(|k| gradient[k].eval(x))),
                bounds: Aabb::new(array(min), array(max))?,
            }
        }
    })
}

/// Reads `[domain]`: `None` for a box (`min`, `max`, checked by the caller), the parts
/// otherwise, checked by building the geometry once.
///
/// # Errors
/// [`crate::Error::Config`] naming the key: a box and parts at once, a key a shape does not
/// take or one it needs missing, a wrong number of coordinates, an invalid shape, an
/// unbounded or empty domain.
pub(super) fn read(at: &Parsing, spec: &DomainSpec) -> Result<Option<DomainDesc>> {
    if spec.part.is_empty() {
        if !spec.label.is_empty() {
            return Err(at.error("domain.label", "labels name parts of a shaped domain's boundary; a box's faces have their names (left, right, ...)"));
        }
        return Ok(None);
    }
    if spec.min.is_some() || spec.max.is_some() {
        return Err(at.error(
            "domain",
            "give either a box (min, max) or parts ([[domain.part]]), not both; a box part is shape = \"box\"",
        ));
    }
    let mut parts = Vec::new();
    for (k, p) in spec.part.iter().enumerate() {
        let key = format!("domain.part[{k}]");
        let operation = match &p.operation {
            None => Operation::Union,
            Some(o) => o
                .parse()
                .map_err(|m: String| at.error(&format!("{key}.operation"), m))?,
        };
        parts.push(PartDesc {
            shape: read_shape(at, &key, p)?,
            operation,
            name: p.name.clone().unwrap_or_else(|| "boundary".into()),
        });
    }
    let mut labels = Vec::new();
    for (k, l) in spec.label.iter().enumerate() {
        let key = format!("domain.label[{k}].where");
        let ind = super::sections::indicator(&l.condition).map_err(|m| at.error(&key, m))?;
        labels.push((l.name.clone(), at.formula(&key, &ind)?));
    }
    let mut desc = DomainDesc {
        parts,
        labels,
        names: Vec::new(),
        min: Vec::new(),
        max: Vec::new(),
    };
    fn summary<const D: usize>(g: Geometry<D>) -> (Vec<String>, Vec<f64>, Vec<f64>) {
        let b = g.bounds();
        (g.names().to_vec(), b.min.to_vec(), b.max.to_vec())
    }
    let (names, min, max) = match at.d {
        1 => desc.geometry::<1>().map(summary),
        2 => desc.geometry::<2>().map(summary),
        _ => desc.geometry::<3>().map(summary),
    }
    .map_err(|e| match e {
        crate::Error::InvalidParameter { name, message } if name.starts_with("domain") => {
            at.error(&name, message)
        }
        crate::Error::InvalidParameter { name, message } => {
            at.error("domain.part", format!("{name}: {message}"))
        }
        other => at.error("domain", other.to_string()),
    })?;
    (desc.names, desc.min, desc.max) = (names, min, max);
    Ok(Some(desc))
}

/// The shape of part `key`, with exactly the keys it takes.
fn read_shape(at: &Parsing, key: &str, p: &PartSpec) -> Result<ShapeDesc> {
    let d = at.d;
    let given: Vec<(&str, bool)> = vec![
        ("min", p.min.is_some()),
        ("max", p.max.is_some()),
        ("centre", p.centre.is_some()),
        ("radius", p.radius.is_some()),
        ("semi_axes", p.semi_axes.is_some()),
        ("from", p.from.is_some()),
        ("to", p.to.is_some()),
        ("point", p.point.is_some()),
        ("normal", p.normal.is_some()),
        ("sdf", p.sdf.is_some()),
        ("vertices", p.vertices.is_some()),
        ("file", p.file.is_some()),
    ];
    let takes: &[&str] = match p.shape.as_str() {
        "box" => &["min", "max"],
        "ball" | "disk" | "sphere" => &["centre", "radius"],
        "ellipsoid" | "ellipse" => &["centre", "semi_axes"],
        "cylinder" => &["from", "to", "radius"],
        "half-space" => &["point", "normal"],
        "sdf" => &["sdf", "min", "max"],
        "polygon" if p.file.is_some() => &["file"],
        "polygon" => &["vertices"],
        "stl" => &["file"],
        other => {
            return Err(at.error(
                &format!("{key}.shape"),
                format!("`{other}`: expected box, ball (disk), ellipsoid (ellipse), cylinder, half-space, sdf, polygon or stl"),
            ))
        }
    };
    for (name, present) in &given {
        match (takes.contains(name), present) {
            (false, true) => {
                return Err(at.error(
                    &format!("{key}.{name}"),
                    format!("a {} takes {}, not `{name}`", p.shape, takes.join(", ")),
                ))
            }
            (true, false) => {
                return Err(at.error(
                    key,
                    format!(
                        "a {} needs `{name}` (it takes {})",
                        p.shape,
                        takes.join(", ")
                    ),
                ))
            }
            _ => {}
        }
    }
    let coords = |name: &str, v: &Option<Vec<f64>>| -> Result<Vec<f64>> {
        let v = v.clone().unwrap_or_default();
        match v.len() == d && v.iter().all(|x| x.is_finite()) {
            true => Ok(v),
            false => Err(at.error(
                &format!("{key}.{name}"),
                format!("needs {d} finite numbers, got {v:?}"),
            )),
        }
    };
    let radius = p.radius.unwrap_or(0.0);
    Ok(match p.shape.as_str() {
        "box" => ShapeDesc::Cuboid {
            min: coords("min", &p.min)?,
            max: coords("max", &p.max)?,
        },
        "ball" | "disk" | "sphere" => ShapeDesc::Ball {
            centre: coords("centre", &p.centre)?,
            radius,
        },
        "ellipsoid" | "ellipse" => ShapeDesc::Ellipsoid {
            centre: coords("centre", &p.centre)?,
            semi_axes: coords("semi_axes", &p.semi_axes)?,
        },
        "cylinder" => ShapeDesc::Cylinder {
            from: coords("from", &p.from)?,
            to: coords("to", &p.to)?,
            radius,
        },
        "half-space" => ShapeDesc::HalfSpace {
            point: coords("point", &p.point)?,
            normal: coords("normal", &p.normal)?,
        },
        "polygon" | "stl" => read_file_shape(at, key, p)?,
        _ => ShapeDesc::Implicit {
            sdf: at.formula(&format!("{key}.sdf"), p.sdf.as_deref().unwrap_or(""))?,
            min: coords("min", &p.min)?,
            max: coords("max", &p.max)?,
        },
    })
}

/// A polygon (its `vertices`, or a `.csv`/`.geojson` file) or an STL surface; files are
/// relative to the case.
fn read_file_shape(at: &Parsing, key: &str, p: &PartSpec) -> Result<ShapeDesc> {
    let base = std::path::Path::new(at.source)
        .parent()
        .unwrap_or(std::path::Path::new(""));
    let located = |e: crate::Error| match e {
        crate::Error::Config { location, message } => {
            at.error(&format!("{key}.file"), format!("{location}: {message}"))
        }
        crate::Error::InvalidParameter { name, message } => {
            at.error(&format!("{key}.vertices"), format!("{name}: {message}"))
        }
        other => at.error(&format!("{key}.file"), other.to_string()),
    };
    match (p.shape.as_str(), &p.file, &p.vertices) {
        ("stl", Some(f), _) => Ok(ShapeDesc::Mesh(Arc::new(
            crate::domain::files::read_stl(&base.join(f)).map_err(located)?,
        ))),
        (_, Some(f), _) => Ok(ShapeDesc::Polygon(Arc::new(
            crate::domain::files::read_polygon(&base.join(f)).map_err(located)?,
        ))),
        (_, None, Some(v)) => {
            if let Some(bad) = v.iter().find(|v| v.len() != 2) {
                return Err(at.error(
                    &format!("{key}.vertices"),
                    format!("each vertex is [x, y], got {bad:?}"),
                ));
            }
            let ring = v.iter().map(|v| [v[0], v[1]]).collect();
            Ok(ShapeDesc::Polygon(Arc::new(
                crate::domain::Polygon::new(vec![(ring, Vec::new())]).map_err(located)?,
            )))
        }
        _ => unreachable!("the keys were checked"),
    }
}
