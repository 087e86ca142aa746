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
    s.push_str("  <UnstructuredGrid>\n");
    if !data.part_names.is_empty() {
        // one array per boundary part: its name, holding the index the `boundary` field uses
        s.push_str("    <FieldData>\n");
        for (k, name) in data.part_names.iter().enumerate() {
            let _ = writeln!(
                s,
                "      <DataArray type=\"Int64\" Name=\"boundary:{name}\" NumberOfTuples=\"1\" format=\"ascii\">{k}</DataArray>"
            );
        }
        s.push_str("    </FieldData>\n");
    }
    let _ = writeln!(
        s,
        "    <Piece NumberOfPoints=\"{n}\" NumberOfCells=\"{n}\">"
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

/// The ASCII data of the `DataArray` that follows `from` in `text` (its attributes and values).
fn data_array(text: &str, from: usize) -> Option<(&str, &str)> {
    let start = from + text[from..].find("<DataArray")?;
    let open_end = start + text[start..].find('>')?;
    let close = open_end + text[open_end..].find("</DataArray>")?;
    Some((&text[start..open_end], &text[open_end + 1..close]))
}

/// Reads the points (and `volume`, `kind` point data) of an ASCII `.vtu` file and returns them
/// as the CSV text of a point file, so both formats share one validation (line numbers refer
/// to the point's index + 2).
///
/// # Errors
/// [`crate::Error::Config`] for a file without ASCII points, binary or appended data, or
/// values that are not numbers.
pub fn vtu_points_as_csv(text: &str, name: &str, dimension: usize) -> Result<String> {
    let bad = |m: &str| crate::Error::Config {
        location: name.to_string(),
        message: m.to_string(),
    };
    let pts_at = text
        .find("<Points>")
        .ok_or_else(|| bad("no <Points> element: not a VTK unstructured grid"))?;
    let (attrs, body) = data_array(text, pts_at).ok_or_else(|| bad("<Points> has no DataArray"))?;
    if !attrs.contains("format=\"ascii\"") {
        return Err(bad("only ASCII DataArrays are read (format=\"ascii\"); convert binary or appended files first"));
    }
    let nums = |body: &str| -> Result<Vec<String>> {
        body.split_whitespace()
            .map(|t| {
                t.parse::<f64>()
                    .map(|_| t.to_string())
                    .map_err(|_| bad(&format!("`{t}` is not a number")))
            })
            .collect()
    };
    let coords = nums(body)?;
    if coords.len() % 3 != 0 {
        return Err(bad("the Points array does not have 3 components per point"));
    }
    let n = coords.len() / 3;
    let mut extra: Vec<(&str, Vec<String>)> = Vec::new();
    for (field, components) in [("volume", 1), ("kind", 1), ("boundary", 1), ("normal", 3)] {
        let key = format!("Name=\"{field}\"");
        let Some(pos) = text.find(&key) else {
            continue;
        };
        let start = text[..pos].rfind("<DataArray").unwrap_or(pos);
        let Some((_, body)) = data_array(text, start) else {
            continue;
        };
        let v = nums(body)?;
        if v.len() != components * n {
            return Err(bad(&format!(
                "point data `{field}` has {} values for {n} points of {components} component(s)",
                v.len()
            )));
        }
        match field {
            "normal" => {
                for (k, column) in ["normal_x", "normal_y", "normal_z"].into_iter().enumerate() {
                    extra.push((column, v.iter().skip(k).step_by(3).cloned().collect()));
                }
            }
            "boundary" => extra.push((field, part_names(text, v))),
            _ => extra.push((field, v)),
        }
    }
    let axes = ["x", "y", "z"];
    let mut header: Vec<&str> = axes[..dimension].to_vec();
    header.extend(extra.iter().map(|e| e.0));
    let mut out = header.join(",");
    out.push('\n');
    for i in 0..n {
        let mut row: Vec<&str> = (0..dimension).map(|k| coords[3 * i + k].as_str()).collect();
        row.extend(extra.iter().map(|e| e.1[i].as_str()));
        out.push_str(&row.join(","));
        out.push('\n');
    }
    Ok(out)
}

/// The `boundary` point data as part names: index `k` becomes the name of the field-data
/// array `boundary:<name>` holding `k` (as [`to_vtu`] writes them), else stays the index; CSV
/// quoting is not needed, names are written without commas.
fn part_names(text: &str, indices: Vec<String>) -> Vec<String> {
    let mut names: Vec<(String, String)> = Vec::new();
    let mut from = 0;
    while let Some(at) = text[from..].find("Name=\"boundary:") {
        let start = from + at + "Name=\"boundary:".len();
        let Some(end) = text[start..].find('"') else {
            break;
        };
        let name = text[start..start + end].to_string();
        let array_start = text[..start].rfind("<DataArray").unwrap_or(start);
        if let Some((_, body)) = data_array(text, array_start) {
            names.push((body.trim().to_string(), name));
        }
        from = start + end;
    }
    indices
        .into_iter()
        .map(|k| {
            names
                .iter()
                .find(|(index, _)| *index == k)
                .map_or(k, |(_, name)| format!("\"{}\"", name.replace('"', "\"\"")))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::fields::PointData;

    #[test]
    fn vtu_round_trips_points_volume_and_kind() {
        let mut d = PointData::new(&[[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0], [0.5, 0.25]]);
        d.scalar("volume", vec![0.1, 0.1, 0.1, 0.1, 0.6])
            .integer("kind", [1, 1, 1, 1, 0]);
        let text = to_vtu(&d);
        let f = crate::io::csv::read_points_str::<2>(
            &vtu_points_as_csv(&text, "a.vtu", 2).unwrap(),
            "a.vtu",
            1.3,
        )
        .unwrap();
        assert_eq!(f.cloud.positions[4], [0.5, 0.25]);
        assert_eq!(f.cloud.volumes[4], 0.6);
        assert_eq!(f.cloud.interior(), vec![4]);
        let e = vtu_points_as_csv(
            &text.replace("format=\"ascii\"", "format=\"binary\""),
            "a.vtu",
            2,
        )
        .unwrap_err();
        assert!(e.to_string().contains("only ASCII"), "{e}");
    }
}
