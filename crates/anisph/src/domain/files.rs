//! Geometry files: a polygon's vertices as CSV (`x,y` per line; a blank line starts a hole),
//! GeoJSON (`Polygon`, `MultiPolygon`, and features or collections of them; the first ring of a
//! polygon is its outline, the others its holes), and STL surfaces (ASCII and binary).

use super::polygon::{Polygon, PolygonRings, Surface};
use crate::error::{Error, Result};
use crate::geometry::{cross, norm, sub};
use std::path::Path;

fn bad(path: &Path, message: impl Into<String>) -> Error {
    Error::Config {
        location: path.display().to_string(),
        message: message.into(),
    }
}

/// Reads a polygon region from `.csv` or `.geojson`/`.json`.
///
/// # Errors
/// [`Error::Io`] if it cannot be read; [`Error::Config`] naming the file for anything wrong
/// in it (a value that is not a number, no polygon, a ring that crosses itself, ...).
pub fn read_polygon(path: &Path) -> Result<Polygon> {
    let text = std::fs::read_to_string(path).map_err(|cause| Error::io(path, cause))?;
    match path.extension().and_then(|e| e.to_str()) {
        Some("csv") => polygon_from_csv(&text, path),
        Some("geojson" | "json") => polygon_from_geojson(&text, path),
        _ => Err(bad(
            path,
            "a polygon file is .csv (x,y per line) or .geojson",
        )),
    }
}

/// A polygon from the text of a CSV file; `path` names it in errors.
///
/// # Errors
/// As [`read_polygon`].
pub fn polygon_from_csv(text: &str, path: &Path) -> Result<Polygon> {
    Polygon::new(vec![csv_rings(text, path)?]).map_err(|e| bad(path, e.to_string()))
}

/// A polygon region from the text of a GeoJSON file; `path` names it in errors.
///
/// # Errors
/// As [`read_polygon`].
pub fn polygon_from_geojson(text: &str, path: &Path) -> Result<Polygon> {
    Polygon::new(geojson_polygons(text, path)?).map_err(|e| bad(path, e.to_string()))
}

/// The rings of a CSV polygon: an optional `x,y` header, one vertex per line, a blank line
/// between the outline and each hole.
fn csv_rings(text: &str, path: &Path) -> Result<PolygonRings> {
    let mut rings: Vec<Vec<[f64; 2]>> = vec![Vec::new()];
    for (k, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() {
            if !rings.last().is_some_and(Vec::is_empty) {
                rings.push(Vec::new());
            }
            continue;
        }
        if k == 0 && line.replace(' ', "") == "x,y" {
            continue;
        }
        let v: Vec<&str> = line.split(',').map(str::trim).collect();
        let num = |s: &str| s.parse::<f64>().ok().filter(|v| v.is_finite());
        match (
            v.len(),
            v.first().and_then(|s| num(s)),
            v.get(1).and_then(|s| num(s)),
        ) {
            (2, Some(x), Some(y)) => rings.last_mut().expect("a ring").push([x, y]),
            _ => {
                return Err(Error::Config {
                    location: format!("{}:{}", path.display(), k + 1),
                    message: format!("`{line}`: expected two numbers x,y"),
                })
            }
        }
    }
    rings.retain(|r| !r.is_empty());
    if rings.is_empty() {
        return Err(bad(path, "no vertices"));
    }
    let outer = rings.remove(0);
    Ok((outer, rings))
}

fn geojson_polygons(text: &str, path: &Path) -> Result<Vec<PolygonRings>> {
    use geojson::{GeoJson, GeometryValue};
    let json: GeoJson = text
        .parse()
        .map_err(|e| bad(path, format!("not GeoJSON: {e}")))?;
    let geometries: Vec<geojson::Geometry> = match json {
        GeoJson::Geometry(g) => vec![g],
        GeoJson::Feature(f) => f.geometry.into_iter().collect(),
        GeoJson::FeatureCollection(c) => {
            c.features.into_iter().filter_map(|f| f.geometry).collect()
        }
    };
    let mut polygons = Vec::new();
    let ring = |r: &Vec<geojson::Position>| -> Vec<[f64; 2]> {
        r.iter()
            .map(|p| {
                // a position without x or y is a vertex that is not finite
                let c = |k: usize| p.as_slice().get(k).copied().unwrap_or(f64::NAN);
                [c(0), c(1)]
            })
            .collect()
    };
    let mut push = |p: &Vec<Vec<geojson::Position>>| {
        if let Some((outer, holes)) = p.split_first() {
            polygons.push((ring(outer), holes.iter().map(ring).collect()));
        }
    };
    for g in &geometries {
        match &g.value {
            GeometryValue::Polygon { coordinates } => push(coordinates),
            GeometryValue::MultiPolygon { coordinates } => coordinates.iter().for_each(&mut push),
            other => {
                return Err(bad(
                    path,
                    format!(
                        "a {} is not a region: expected Polygon or MultiPolygon",
                        other.type_name()
                    ),
                ))
            }
        }
    }
    if polygons.is_empty() {
        return Err(bad(path, "no Polygon in the file"));
    }
    Ok(polygons)
}

/// Reads a closed triangle surface from an STL file (ASCII or binary).
///
/// # Errors
/// [`Error::Io`] if it cannot be read; [`Error::Config`] naming the file if it is not STL, is
/// empty, or is not a closed, consistently oriented surface.
pub fn read_stl(path: &Path) -> Result<Surface> {
    let bytes = std::fs::read(path).map_err(|cause| Error::io(path, cause))?;
    surface_from_stl(&bytes, path)
}

/// A closed triangle surface from the bytes of an STL file; `path` names it in errors.
///
/// # Errors
/// As [`read_stl`].
pub fn surface_from_stl(bytes: &[u8], path: &Path) -> Result<Surface> {
    let mut reader = std::io::Cursor::new(bytes);
    let mesh =
        stl_io::read_stl(&mut reader).map_err(|e| bad(path, format!("not an STL file: {e}")))?;
    let vertices: Vec<[f64; 3]> = mesh
        .vertices
        .iter()
        .map(|v| [f64::from(v[0]), f64::from(v[1]), f64::from(v[2])])
        .collect();
    let triangles: Vec<[usize; 3]> = mesh.faces.iter().map(|f| f.vertices).collect();
    Surface::new(vertices, triangles, "stl").map_err(|e| bad(path, e.to_string()))
}

/// Writes a closed triangle surface as binary STL (for the shipped cases and the tests).
///
/// # Errors
/// [`Error::Io`] naming the path.
pub fn write_stl(path: &Path, vertices: &[[f64; 3]], triangles: &[[usize; 3]]) -> Result<()> {
    let tris: Vec<stl_io::Triangle> = triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| vertices[i]);
            let n = cross(&sub(&b, &a), &sub(&c, &a));
            let l = norm(&n);
            let f = |p: [f64; 3]| stl_io::Vertex::new(p.map(|x| x as f32));
            stl_io::Triangle {
                normal: stl_io::Normal::new(n.map(|x| (x / l) as f32)),
                vertices: [f(a), f(b), f(c)],
            }
        })
        .collect();
    let mut file = std::fs::File::create(path).map_err(|cause| Error::io(path, cause))?;
    stl_io::write_stl(&mut file, tris.iter()).map_err(|cause| Error::io(path, cause))
}
