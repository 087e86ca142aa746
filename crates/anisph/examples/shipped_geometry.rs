//! Writes the geometry files of the shipped cases: `cases/geometry/plate_holes.geojson` (a
//! 2 × 1 plate with a circular and an elliptical hole, 128-gons) and `cases/geometry/bore.stl`
//! (a cylinder of radius 0.2 along z through the unit cube, 128 facets around, binary STL).
//! `cargo run --release -p anisph --example shipped_geometry -- [DIR]` (default
//! `cases/geometry`). The tests read the shipped files (normals, volumes, convergence), not
//! this program's output: run it again after changing it, and commit what it writes.

use std::f64::consts::PI;

/// A closed polygon approximating the ellipse (centre, semi-axes), `m` vertices, clockwise
/// (GeoJSON's holes run clockwise).
fn ellipse_ring(c: [f64; 2], a: f64, b: f64, m: usize) -> Vec<[f64; 2]> {
    let mut ring: Vec<[f64; 2]> = (0..m)
        .map(|i| {
            let t = -2.0 * PI * i as f64 / m as f64;
            [c[0] + a * t.cos(), c[1] + b * t.sin()]
        })
        .collect();
    ring.push(ring[0]);
    ring
}

fn geojson() -> String {
    let outer = vec![[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [0.0, 1.0], [0.0, 0.0]];
    let rings = [
        outer,
        ellipse_ring([0.5, 0.5], 0.2, 0.2, 128),
        ellipse_ring([1.4, 0.5], 0.3, 0.15, 128),
    ];
    let text: Vec<String> = rings
        .iter()
        .map(|r| {
            let v: Vec<String> = r
                .iter()
                .map(|p| format!("[{:.12}, {:.12}]", p[0], p[1]))
                .collect();
            format!("[{}]", v.join(", "))
        })
        .collect();
    format!(
        "{{\"type\": \"Feature\", \"properties\": {{\"name\": \"plate with two holes\"}}, \"geometry\": {{\"type\": \"Polygon\", \"coordinates\": [{}]}}}}\n",
        text.join(", ")
    )
}

/// A closed prism approximating the cylinder from z = z0 to z1 around (cx, cy): `m` side
/// quads (two triangles each) and fans on the caps, outward.
fn cylinder(c: [f64; 2], r: f64, z: [f64; 2], m: usize) -> (Vec<[f64; 3]>, Vec<[usize; 3]>) {
    let mut v = Vec::new();
    for &zk in &z {
        for i in 0..m {
            let t = 2.0 * PI * i as f64 / m as f64;
            v.push([c[0] + r * t.cos(), c[1] + r * t.sin(), zk]);
        }
    }
    let (bottom, top) = (v.len(), v.len() + 1);
    v.push([c[0], c[1], z[0]]);
    v.push([c[0], c[1], z[1]]);
    let mut t = Vec::new();
    for i in 0..m {
        let j = (i + 1) % m;
        t.push([i, j, m + j]);
        t.push([i, m + j, m + i]);
        t.push([bottom, j, i]);
        t.push([top, m + i, m + j]);
    }
    (v, t)
}

fn main() -> anisph::Result<()> {
    let dir = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "cases/geometry".into());
    let dir = std::path::Path::new(&dir);
    std::fs::create_dir_all(dir).map_err(|e| anisph::Error::io(dir, e))?;
    let plate = dir.join("plate_holes.geojson");
    std::fs::write(&plate, geojson()).map_err(|e| anisph::Error::io(&plate, e))?;
    let (v, t) = cylinder([0.5, 0.5], 0.2, [-0.5, 1.5], 128);
    anisph::domain::files::write_stl(&dir.join("bore.stl"), &v, &t)?;
    println!(
        "wrote {} and {}",
        plate.display(),
        dir.join("bore.stl").display()
    );
    Ok(())
}
