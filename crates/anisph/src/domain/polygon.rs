//! 2D polygons with holes (from vertex lists, CSV or GeoJSON), and closed triangle surfaces
//! (STL): signed distances through parry's bounding-volume trees, boundary samples by
//! arclength (polygons) or per triangle (surfaces).

use crate::error::{Error, Result};
use crate::geometry::{bounds, cross, dot, norm, sub};
use parry2d_f64::math::Vector as V2;
use parry2d_f64::shape::Polyline;
use parry3d_f64::math::Vector as V3;
use parry3d_f64::query::PointQuery;
use parry3d_f64::shape::{TriMesh, TriMeshFlags};
use std::collections::HashMap;

/// A closed ring of vertices (the last may repeat the first).
pub type RingVertices = Vec<[f64; 2]>;
/// A polygon as vertex lists: its outline and its holes.
pub type PolygonRings = (RingVertices, Vec<RingVertices>);

/// A polygon region: one or more outer rings, each with its holes; every ring stored
/// counter-clockwise.
#[derive(Debug)]
pub struct Polygon {
    /// `(outer, holes)` per polygon of the region.
    parts: Vec<(Ring, Vec<Ring>)>,
}

/// One closed ring, counter-clockwise.
#[derive(Debug)]
struct Ring {
    vertices: Vec<[f64; 2]>,
    line: Polyline,
}

impl Ring {
    fn new(mut vertices: Vec<[f64; 2]>, what: &str) -> Result<Self> {
        // a repeated vertex (the closing one included) is not an edge
        vertices.dedup();
        if vertices.len() > 1 && vertices.first() == vertices.last() {
            vertices.pop();
        }
        if vertices.len() < 3 {
            return Err(Error::parameter(
                what,
                format!("a ring needs at least 3 vertices, got {}", vertices.len()),
            ));
        }
        if vertices.iter().flatten().any(|v| !v.is_finite()) {
            return Err(Error::parameter(what, "a vertex is not finite"));
        }
        let area: f64 = (0..vertices.len())
            .map(|i| {
                let (a, b) = (vertices[i], vertices[(i + 1) % vertices.len()]);
                a[0] * b[1] - b[0] * a[1]
            })
            .sum();
        if area == 0.0 {
            return Err(Error::parameter(what, "a ring encloses no area"));
        }
        if area < 0.0 {
            vertices.reverse();
        }
        let n = vertices.len() as u32;
        let line = Polyline::new(
            vertices.iter().map(|v| V2::new(v[0], v[1])).collect(),
            Some((0..n).map(|i| [i, (i + 1) % n]).collect()),
        );
        Ok(Self { vertices, line })
    }

    /// Signed distance, negative inside the ring.
    fn distance(&self, x: [f64; 2]) -> f64 {
        let (proj, _) = self
            .line
            .project_local_point_assuming_solid_interior_ccw(V2::new(x[0], x[1]));
        let d = (proj.point - V2::new(x[0], x[1])).length();
        if proj.is_inside {
            -d
        } else {
            d
        }
    }

    fn edges(&self) -> impl Iterator<Item = ([f64; 2], [f64; 2])> + '_ {
        let n = self.vertices.len();
        (0..n).map(move |i| (self.vertices[i], self.vertices[(i + 1) % n]))
    }

    /// Samples at spacing about `dx` along every edge (its vertices included once), with the
    /// outward normal of the region on the ring's left (`side` 1) or right (`side` -1); a
    /// vertex gets the normalised sum of its edges' normals and half of each edge's spacing.
    fn samples(&self, dx: f64, side: f64) -> Vec<([f64; 2], [f64; 2], f64)> {
        let normal = |a: [f64; 2], b: [f64; 2]| {
            let (tx, ty) = (b[0] - a[0], b[1] - a[1]);
            let l = tx.hypot(ty);
            [side * ty / l, -side * tx / l]
        };
        let edges: Vec<_> = self.edges().collect();
        let n = edges.len();
        let count = |(a, b): ([f64; 2], [f64; 2])| {
            (((b[0] - a[0]).hypot(b[1] - a[1]) / dx).round() as usize).max(1)
        };
        let mut out = Vec::new();
        for (k, &(a, b)) in edges.iter().enumerate() {
            let prev = edges[(k + n - 1) % n];
            let (m, mp) = (count((a, b)), count(prev));
            let (la, lp) = (
                (b[0] - a[0]).hypot(b[1] - a[1]),
                (prev.1[0] - prev.0[0]).hypot(prev.1[1] - prev.0[1]),
            );
            let (nk, np) = (normal(a, b), normal(prev.0, prev.1));
            let sum = [nk[0] + np[0], nk[1] + np[1]];
            let l = sum[0].hypot(sum[1]);
            out.push((
                a,
                [sum[0] / l, sum[1] / l],
                0.5 * (la / m as f64 + lp / mp as f64),
            ));
            for j in 1..m {
                let t = j as f64 / m as f64;
                out.push((
                    [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])],
                    nk,
                    la / m as f64,
                ));
            }
        }
        out
    }
}

impl Polygon {
    /// A region from polygons, each `(outer ring, holes)`: the rings may be given either way
    /// round and closed or not.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for a ring with fewer than 3 vertices or no area, a ring
    /// that crosses itself or another ring, or a hole outside its outer ring.
    pub fn new(polygons: Vec<PolygonRings>) -> Result<Self> {
        if polygons.is_empty() {
            return Err(Error::parameter("polygon", "no polygon"));
        }
        let mut parts = Vec::new();
        for (k, (outer, holes)) in polygons.into_iter().enumerate() {
            let outer = Ring::new(outer, &format!("polygon {k}"))?;
            let holes = holes
                .into_iter()
                .enumerate()
                .map(|(h, r)| Ring::new(r, &format!("polygon {k}, hole {h}")))
                .collect::<Result<Vec<_>>>()?;
            for (h, hole) in holes.iter().enumerate() {
                if outer.distance(hole.vertices[0]) >= 0.0 {
                    return Err(Error::parameter(
                        format!("polygon {k}, hole {h}"),
                        "the hole is not inside its outer ring",
                    ));
                }
            }
            parts.push((outer, holes));
        }
        let polygon = Self { parts };
        polygon.check_simple()?;
        Ok(polygon)
    }

    /// No two edges of any rings cross or touch, except neighbours at their shared vertex.
    fn check_simple(&self) -> Result<()> {
        let rings: Vec<&Ring> = self
            .parts
            .iter()
            .flat_map(|(o, h)| std::iter::once(o).chain(h))
            .collect();
        let edges: Vec<(usize, usize, [f64; 2], [f64; 2])> = rings
            .iter()
            .enumerate()
            .flat_map(|(r, ring)| {
                ring.edges()
                    .enumerate()
                    .map(move |(e, (a, b))| (r, e, a, b))
            })
            .collect();
        let mut order: Vec<usize> = (0..edges.len()).collect();
        let lo = |i: usize| edges[i].2[0].min(edges[i].3[0]);
        let hi = |i: usize| edges[i].2[0].max(edges[i].3[0]);
        order.sort_by(|&a, &b| lo(a).total_cmp(&lo(b)));
        for (k, &i) in order.iter().enumerate() {
            for &j in &order[k + 1..] {
                if lo(j) > hi(i) {
                    break;
                }
                let (ri, ei, a, b) = edges[i];
                let (rj, ej, c, d) = edges[j];
                let n = rings[ri].vertices.len();
                let adjacent = ri == rj && (ei.abs_diff(ej) == 1 || ei.abs_diff(ej) == n - 1);
                if !adjacent && segments_meet(a, b, c, d) {
                    return Err(Error::parameter(
                        "polygon",
                        format!("the boundary crosses itself: the edge from {a:?} to {b:?} meets the edge from {c:?} to {d:?}"),
                    ));
                }
            }
        }
        Ok(())
    }

    /// Signed distance, negative inside (in an outer ring and in none of its holes).
    pub fn distance(&self, x: [f64; 2]) -> f64 {
        self.parts
            .iter()
            .map(|(outer, holes)| {
                holes
                    .iter()
                    .fold(outer.distance(x), |d, h| d.max(-h.distance(x)))
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// The bounding box.
    pub fn bounds(&self) -> ([f64; 2], [f64; 2]) {
        let outlines: Vec<[f64; 2]> = self
            .parts
            .iter()
            .flat_map(|(o, _)| o.vertices.iter().copied())
            .collect();
        bounds(&outlines)
    }

    /// Boundary samples at spacing about `dx`: (point, outward normal, length).
    pub fn samples(&self, dx: f64) -> Vec<([f64; 2], [f64; 2], f64)> {
        let mut out = Vec::new();
        for (outer, holes) in &self.parts {
            // counter-clockwise rings: the region is on the outer ring's left, outside a hole
            out.extend(outer.samples(dx, 1.0));
            for h in holes {
                out.extend(h.samples(dx, -1.0));
            }
        }
        out
    }
}

fn segments_meet(a: [f64; 2], b: [f64; 2], c: [f64; 2], d: [f64; 2]) -> bool {
    let orient = |p: [f64; 2], q: [f64; 2], r: [f64; 2]| {
        (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])
    };
    let on = |p: [f64; 2], q: [f64; 2], r: [f64; 2]| {
        r[0] >= p[0].min(q[0])
            && r[0] <= p[0].max(q[0])
            && r[1] >= p[1].min(q[1])
            && r[1] <= p[1].max(q[1])
    };
    let (d1, d2, d3, d4) = (
        orient(c, d, a),
        orient(c, d, b),
        orient(a, b, c),
        orient(a, b, d),
    );
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0))
        && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0))
    {
        return true;
    }
    (d1 == 0.0 && on(c, d, a))
        || (d2 == 0.0 && on(c, d, b))
        || (d3 == 0.0 && on(a, b, c))
        || (d4 == 0.0 && on(a, b, d))
}

/// A closed, consistently oriented triangle surface (outward normals).
#[derive(Debug)]
pub struct Surface {
    mesh: TriMesh,
    vertices: Vec<[f64; 3]>,
    triangles: Vec<[u32; 3]>,
}

impl Surface {
    /// From vertices and triangles (indices into `vertices`); vertices at the same point are
    /// merged, and the orientation is made outward (positive enclosed volume).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for no triangles, an index out of range, a degenerate
    /// triangle, or a surface that is not closed (an edge not shared by exactly two
    /// triangles) or not consistently oriented.
    pub fn new(vertices: Vec<[f64; 3]>, triangles: Vec<[usize; 3]>, what: &str) -> Result<Self> {
        if triangles.is_empty() {
            return Err(Error::parameter(what, "the surface has no triangles"));
        }
        let mut index: HashMap<[u64; 3], u32> = HashMap::new();
        let mut merged: Vec<[f64; 3]> = Vec::new();
        let mut map = Vec::with_capacity(vertices.len());
        for v in &vertices {
            if v.iter().any(|c| !c.is_finite()) {
                return Err(Error::parameter(
                    what,
                    format!("a vertex is not finite: {v:?}"),
                ));
            }
            let key = v.map(|c| (c + 0.0).to_bits());
            let k = *index.entry(key).or_insert_with(|| {
                merged.push(*v);
                merged.len() as u32 - 1
            });
            map.push(k);
        }
        let mut tris: Vec<[u32; 3]> = Vec::with_capacity(triangles.len());
        for (t, tri) in triangles.iter().enumerate() {
            if tri.iter().any(|&i| i >= map.len()) {
                return Err(Error::parameter(
                    what,
                    format!("triangle {t} names a vertex that does not exist"),
                ));
            }
            let m = tri.map(|i| map[i]);
            if m[0] == m[1] || m[1] == m[2] || m[0] == m[2] {
                return Err(Error::parameter(
                    what,
                    format!("triangle {t} is degenerate (two corners at the same point)"),
                ));
            }
            tris.push(m);
        }
        check_closed(&tris, &merged, what)?;
        let volume: f64 = tris
            .iter()
            .map(|t| {
                let (a, b, c) = (
                    merged[t[0] as usize],
                    merged[t[1] as usize],
                    merged[t[2] as usize],
                );
                dot(&a, &cross(&b, &c))
            })
            .sum();
        if volume < 0.0 {
            for t in &mut tris {
                t.swap(1, 2);
            }
        }
        let mesh = TriMesh::with_flags(
            merged.iter().map(|v| V3::new(v[0], v[1], v[2])).collect(),
            tris.clone(),
            TriMeshFlags::ORIENTED,
        )
        .map_err(|e| Error::parameter(what, format!("not a valid triangle surface: {e}")))?;
        Ok(Self {
            mesh,
            vertices: merged,
            triangles: tris,
        })
    }

    /// Signed distance, negative inside.
    pub fn distance(&self, x: [f64; 3]) -> f64 {
        let p = V3::new(x[0], x[1], x[2]);
        let proj = self.mesh.project_local_point(p, false);
        let d = (proj.point - p).length();
        if proj.is_inside {
            -d
        } else {
            d
        }
    }

    /// The bounding box.
    pub fn bounds(&self) -> ([f64; 3], [f64; 3]) {
        bounds(&self.vertices)
    }

    /// Samples of every triangle on a barycentric grid of about `dx` spacing, with the
    /// triangle's normal and its area shared equally (a point on an edge or a corner comes
    /// from every triangle that has it; the thinning of `Geometry::boundary` keeps one).
    pub fn samples(&self, dx: f64) -> Vec<([f64; 3], [f64; 3], f64)> {
        let mut out = Vec::new();
        for t in &self.triangles {
            let [a, b, c] = t.map(|i| self.vertices[i as usize]);
            let (u, v) = (sub(&b, &a), sub(&c, &a));
            let n = cross(&u, &v);
            let area2 = norm(&n);
            let longest = norm(&u).max(norm(&v)).max(norm(&sub(&c, &b)));
            let m = ((longest / dx).round() as usize).max(1);
            let normal = n.map(|x| x / area2);
            let count = (m + 1) * (m + 2) / 2;
            for i in 0..=m {
                for j in 0..=m - i {
                    let (s, r) = (i as f64 / m as f64, j as f64 / m as f64);
                    let p = std::array::from_fn(|k| a[k] + s * u[k] + r * v[k]);
                    out.push((p, normal, 0.5 * area2 / count as f64));
                }
            }
        }
        out
    }
}

/// Every edge in exactly two triangles, once in each direction.
fn check_closed(tris: &[[u32; 3]], vertices: &[[f64; 3]], what: &str) -> Result<()> {
    let mut edges: HashMap<(u32, u32), i32> = HashMap::new();
    for t in tris {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            *edges.entry((a.min(b), a.max(b))).or_default() += if a < b { 1 } else { -1 };
        }
    }
    let mut count: HashMap<(u32, u32), usize> = HashMap::new();
    for t in tris {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            *count.entry((a.min(b), a.max(b))).or_default() += 1;
        }
    }
    let open: Vec<&(u32, u32)> = count
        .iter()
        .filter(|(_, &c)| c != 2)
        .map(|(e, _)| e)
        .collect();
    if let Some(&&(a, b)) = open.iter().min() {
        return Err(Error::parameter(
            what,
            format!(
                "the surface is not closed: {} edge(s) do not belong to exactly two triangles, e.g. the edge from {:?} to {:?}",
                open.len(),
                vertices[a as usize],
                vertices[b as usize]
            ),
        ));
    }
    if let Some((&(a, b), _)) = edges.iter().filter(|(_, &s)| s != 0).min() {
        return Err(Error::parameter(
            what,
            format!(
                "the triangles are not consistently oriented: the two triangles at the edge from {:?} to {:?} run it the same way",
                vertices[a as usize], vertices[b as usize]
            ),
        ));
    }
    Ok(())
}
