//! VTK XML unstructured grid (`.vtu`) output: one vertex cell per particle, point data arrays
//! in ASCII. Opens in ParaView and VisIt; read back by `meshio` in the tests.

use super::fields::PointData;
use super::write_atomic;
use crate::error::Result;
use std::fmt::Write as _;
use std::path::Path;

/// The `.vtu` document for `data`.
pub fn to_vtu(data: &PointData) -> String {
    let n = data.points.len();
    let mut s = String::with_capacity(64 * n * (1 + data.fields.len()));
    s.push_str("<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n");
    let _ = writeln!(
        s,
        "  <UnstructuredGrid>\n    <Piece NumberOfPoints=\"{n}\" NumberOfCells=\"{n}\">"
    );
    s.push_str("      <PointData>\n");
    for f in &data.fields {
        let ty = if f.integer { "Int64" } else { "Float64" };
        let _ = writeln!(
            s,
            "        <DataArray type=\"{ty}\" Name=\"{}\" NumberOfComponents=\"{}\" format=\"ascii\">",
            f.name, f.components
        );
        for chunk in f.values.chunks(f.components.max(1) * 8) {
            s.push_str("          ");
            for v in chunk {
                if f.integer {
                    let _ = write!(s, "{} ", *v as i64);
                } else {
                    let _ = write!(s, "{v:e} ");
                }
            }
            s.push('\n');
        }
        s.push_str("        </DataArray>\n");
    }
    s.push_str("      </PointData>\n      <Points>\n        <DataArray type=\"Float64\" NumberOfComponents=\"3\" format=\"ascii\">\n");
    for p in &data.points {
        let _ = writeln!(s, "          {:e} {:e} {:e}", p[0], p[1], p[2]);
    }
    s.push_str("        </DataArray>\n      </Points>\n      <Cells>\n        <DataArray type=\"Int64\" Name=\"connectivity\" format=\"ascii\">\n");
    push_range(&mut s, 0..n);
    s.push_str("        </DataArray>\n        <DataArray type=\"Int64\" Name=\"offsets\" format=\"ascii\">\n");
    push_range(&mut s, 1..n + 1);
    s.push_str("        </DataArray>\n        <DataArray type=\"UInt8\" Name=\"types\" format=\"ascii\">\n");
    for chunk in (0..n).collect::<Vec<_>>().chunks(32) {
        s.push_str("          ");
        s.push_str(&"1 ".repeat(chunk.len()));
        s.push('\n');
    }
    s.push_str(
        "        </DataArray>\n      </Cells>\n    </Piece>\n  </UnstructuredGrid>\n</VTKFile>\n",
    );
    s
}

fn push_range(s: &mut String, r: std::ops::Range<usize>) {
    let v: Vec<usize> = r.collect();
    for chunk in v.chunks(16) {
        s.push_str("          ");
        for i in chunk {
            let _ = write!(s, "{i} ");
        }
        s.push('\n');
    }
}

/// Writes `data` as `.vtu` (atomically).
///
/// # Errors
/// [`crate::Error::Io`] naming the path.
pub fn write_vtu(path: &Path, data: &PointData) -> Result<()> {
    write_atomic(path, to_vtu(data).as_bytes())
}
