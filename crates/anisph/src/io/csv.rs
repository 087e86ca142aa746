//! CSV: per-particle output, and point clouds read from files.
//!
//! A point file has a header row. Columns: `x` (and `y`, `z` by dimension), optional `volume`,
//! optional `kind` (`interior`/`dirichlet`/`flux`, or 0/1/2), and optional tensor columns (`m_xx`;
//! 2D `m_xx, m_xy, m_yy`; 3D `m_xx, m_xy, m_xz, m_yy, m_yz, m_zz`). Without `kind`, particles on
//! the faces of the bounding box are Dirichlet. Without `volume`, every particle gets
//! $V = |\text{box}|/N$. A `boundary` column names the boundary part of each particle (a name,
//! or an index as `solve` writes it; empty or `-1` for none): then the parts replace the box
//! faces, `[boundary]` takes their names, and the optional normal columns (`nx, ny[, nz]`, or
//! `normal_x, normal_y[, normal_z]` as `solve` writes them) and `area` give the flux rows their
//! normals and the surface quadrature its weights ($\Delta x^{D-1}$ without `area`). A `.vtu`
//! file (any encoding, see [`super::vtk::Vtu`]) is read the same way: its points, and its
//! `volume`, `kind`, `normal` and `boundary` point data if present (the part names from its
//! field data).

use super::fields::PointData;
use crate::cloud::{ParticleCloud, ParticleKind};
use crate::error::{Error, Result};
use crate::geometry::{Aabb, Matrix, Point, SymTensor};
use std::fmt::Write as _;
use std::path::Path;

/// The CSV header of `data`: `x,y,z` then one column per component (`name` for scalars,
/// `name_x, name_y, name_z` for 3-vectors, `name_0 ...` otherwise).
fn csv_header(data: &PointData, dimension: usize) -> String {
    let axes = ["x", "y", "z"];
    let mut header: Vec<String> = axes[..dimension].iter().map(|a| a.to_string()).collect();
    for f in &data.fields {
        match f.components {
            1 => header.push(f.name.clone()),
            3 => header.extend(axes.iter().map(|a| format!("{}_{a}", f.name))),
            c => header.extend((0..c).map(|k| format!("{}_{k}", f.name))),
        }
    }
    header.join(",")
}

/// Writes `data` as CSV to `w`: the header, then one row per point (real values in the
/// shortest form that reads back to the same `f64`, integers as integers). Rows are formatted
/// in parallel, in blocks, and each block written once.
///
/// # Errors
/// What `w` returns.
pub fn write_csv_to(
    w: &mut dyn std::io::Write,
    data: &PointData,
    dimension: usize,
) -> std::io::Result<()> {
    use rayon::prelude::*;
    writeln!(w, "{}", csv_header(data, dimension))?;
    const ROWS: usize = 1 << 13;
    let n = data.points.len();
    let blocks: Vec<usize> = (0..n).step_by(ROWS).collect();
    for group in blocks.chunks(4 * rayon::current_num_threads().max(1)) {
        let texts: Vec<String> = group
            .par_iter()
            .map(|&start| {
                let mut s = String::with_capacity(ROWS * 24 * (dimension + data.fields.len()));
                for i in start..(start + ROWS).min(n) {
                    push_row(&mut s, data, dimension, i);
                }
                s
            })
            .collect();
        for t in texts {
            w.write_all(t.as_bytes())?;
        }
    }
    Ok(())
}

/// Row `i` of the CSV.
fn push_row(s: &mut String, data: &PointData, dimension: usize, i: usize) {
    for (k, v) in data.points[i][..dimension].iter().enumerate() {
        let _ = write!(s, "{}{v:e}", if k == 0 { "" } else { "," });
    }
    for f in &data.fields {
        for v in &f.values[i * f.components..(i + 1) * f.components] {
            let _ = match f.integer {
                true => write!(s, ",{}", *v as i64),
                false => write!(s, ",{v:e}"),
            };
        }
    }
    s.push('\n');
}

/// The CSV text of `data` (see [`write_csv_to`]).
pub fn to_csv(data: &PointData, dimension: usize) -> String {
    let mut out = Vec::new();
    write_csv_to(&mut out, data, dimension).expect("writing to a Vec does not fail");
    String::from_utf8(out).expect("the CSV is UTF-8")
}

/// Writes `data` as CSV (atomically).
///
/// # Errors
/// [`Error::Io`] naming the path.
pub fn write_csv(path: &Path, data: &PointData, dimension: usize) -> Result<()> {
    super::write_atomic_with(path, |w| write_csv_to(w, data, dimension))
}

/// A point cloud read from a file, before $h$ is chosen.
#[derive(Clone, Debug)]
pub struct PointFile<const D: usize> {
    /// The cloud (smoothing length still to be set from $\kappa$).
    pub cloud: ParticleCloud<D>,
    /// Per-particle tensors, if the file has tensor columns.
    pub tensors: Option<Vec<SymTensor<D>>>,
    /// The file has a `kind` column: its kinds are the user's, to be checked against the
    /// boundary conditions rather than assigned by them.
    pub kinds_given: bool,
    /// The file has normal columns (with a `boundary` column: the cloud's surface normals).
    pub normals_given: bool,
}

fn tensor_columns(d: usize) -> &'static [&'static str] {
    match d {
        1 => &["m_xx"],
        2 => &["m_xx", "m_xy", "m_yy"],
        _ => &["m_xx", "m_xy", "m_xz", "m_yy", "m_yz", "m_zz"],
    }
}

/// Reads a point file; `kappa` sets $h = \kappa\,\Delta x$ with $\Delta x = (\sum V/N)^{1/D}$ if the
/// file has volumes, else $(|\text{box}|/N)^{1/D}$.
///
/// # Errors
/// [`Error::Config`] naming the file and line: missing columns, values that are not numbers,
/// NaN or infinite values, duplicate coordinates, bad kinds, tensors that are not SPD; and a
/// cloud with fewer than two particles or a flat bounding box.
pub fn read_points<const D: usize>(path: &Path, kappa: f64) -> Result<PointFile<D>> {
    let name = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|cause| Error::io(path, cause))?;
    if path.extension().is_some_and(|e| e == "vtu") {
        let csv = super::vtk::vtu_points_as_csv(&bytes, &name, D)?;
        // the rows of the converted table are the file's points, not its lines
        return read_table(&csv, &Rows { name, points: true }, kappa);
    }
    let text = String::from_utf8(bytes).map_err(|e| Error::Config {
        location: format!(
            "{name}:{}",
            1 + e.as_bytes()[..e.utf8_error().valid_up_to()]
                .iter()
                .filter(|&&b| b == b'\n')
                .count()
        ),
        message: "not UTF-8 text (is it a binary file?)".into(),
    })?;
    read_table(
        &text,
        &Rows {
            name,
            points: false,
        },
        kappa,
    )
}

/// As [`read_points`], from CSV text; `name` labels errors.
///
/// # Errors
/// As [`read_points`].
pub fn read_points_str<const D: usize>(text: &str, name: &str, kappa: f64) -> Result<PointFile<D>> {
    let rows = Rows {
        name: name.to_string(),
        points: false,
    };
    read_table(text, &rows, kappa)
}

/// A point cloud as arrays (the Python module's `Cloud.from_arrays`): entry `i` of every
/// array is particle `i`, checked as the rows of a point file are, with the same defaults.
#[derive(Clone, Debug, Default)]
pub struct PointArrays {
    /// 1, 2 or 3.
    pub dimension: usize,
    /// Coordinates, `dimension` per particle.
    pub positions: Vec<f64>,
    /// Volumes (default: the bounding box's share).
    pub volumes: Option<Vec<f64>>,
    /// Kinds as a point file spells them (`interior | dirichlet | flux` or `0 | 1 | 2`).
    pub kinds: Option<Vec<String>>,
    /// Each particle's boundary part as the `boundary` column spells it (empty or `-1`: none).
    pub boundary: Option<Vec<String>>,
    /// Outward normals, `dimension` per particle (read at boundary particles only).
    pub normals: Option<Vec<f64>>,
    /// Length (2D) or area (3D) each boundary particle stands for.
    pub areas: Option<Vec<f64>>,
}

impl PointArrays {
    /// Number of particles.
    pub fn len(&self) -> usize {
        self.positions.len() / self.dimension.max(1)
    }

    /// True without particles.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// The cloud of `arrays` (see [`PointArrays`]); errors name `name` and the particle.
///
/// # Errors
/// As [`read_points`], and arrays whose lengths do not match the particle count.
pub fn points_from_arrays<const D: usize>(
    arrays: &PointArrays,
    name: &str,
    kappa: f64,
) -> Result<PointFile<D>> {
    let names = Rows {
        name: name.to_string(),
        points: true,
    };
    let n = arrays.len();
    let length = |what: &str, len: Option<usize>, per: usize| match len {
        Some(l) if l != n * per => Err(Error::config(
            names.header(),
            format!(
                "`{what}` has {l} entries for {n} particles (expected {})",
                n * per
            ),
        )),
        _ => Ok(()),
    };
    length("points", Some(arrays.positions.len()), D)?;
    length("volumes", arrays.volumes.as_ref().map(Vec::len), 1)?;
    length("kinds", arrays.kinds.as_ref().map(Vec::len), 1)?;
    length("boundary", arrays.boundary.as_ref().map(Vec::len), 1)?;
    length("normals", arrays.normals.as_ref().map(Vec::len), D)?;
    length("areas", arrays.areas.as_ref().map(Vec::len), 1)?;
    if arrays.boundary.is_none() && (arrays.normals.is_some() || arrays.areas.is_some()) {
        return Err(Error::config(
            names.header(),
            "normals and areas need `boundary`, naming each particle's part (empty or -1 off the boundary)",
        ));
    }
    let rows = (0..n)
        .map(|i| {
            let at = names.at(i);
            let boundary = (arrays.boundary.as_ref())
                .map(|b| b[i].trim())
                .filter(|b| !matches!(*b, "" | "-1"))
                .map(str::to_string);
            let kind = (arrays.kinds.as_ref())
                .map(|k| parse_kind(k[i].trim()))
                .transpose()
                .map_err(|m| Error::config(at.clone(), m))?;
            RawRow {
                position: std::array::from_fn(|k| arrays.positions[i * D + k]),
                volume: arrays.volumes.as_ref().map(|v| v[i]),
                kind,
                tensor: None,
                normal: (arrays.normals.as_ref().filter(|_| boundary.is_some()))
                    .map(|v| std::array::from_fn(|k| v[i * D + k])),
                area: (arrays.areas.as_ref().filter(|_| boundary.is_some())).map(|a| a[i]),
                boundary,
            }
            .check(i, &at)
        })
        .collect::<Result<Vec<_>>>()?;
    let given = Given {
        kinds: arrays.kinds.is_some(),
        tensors: false,
        normals: arrays.normals.is_some(),
        boundary: arrays.boundary.is_some(),
    };
    point_file(rows, given, &names, kappa)
}

/// How errors name the rows of a table: the lines of a CSV file, or the points of a `.vtu`
/// file converted to a table.
struct Rows {
    name: String,
    points: bool,
}

impl Rows {
    /// The location of the header.
    fn header(&self) -> String {
        match self.points {
            true => format!("{}: point data", self.name),
            false => format!("{}:1", self.name),
        }
    }

    /// The location of data row `row` (0-based).
    fn at(&self, row: usize) -> String {
        match self.points {
            true => format!("{}: point {row}", self.name),
            false => format!("{}:{}", self.name, row + 2),
        }
    }

    /// Data row `row` in a message.
    fn label(&self, row: usize) -> String {
        match self.points {
            true => format!("point {row}"),
            false => format!("line {}", row + 2),
        }
    }
}

fn read_table<const D: usize>(text: &str, names: &Rows, kappa: f64) -> Result<PointFile<D>> {
    let mut rdr = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_reader(text.as_bytes());
    let headers = rdr
        .headers()
        .map_err(|e| Error::config(names.header(), e.to_string()))?
        .clone();
    let columns = Columns::<D>::find(&headers, names)?;
    let mut rows = Vec::new();
    for (row, rec) in rdr.records().enumerate() {
        let at = names.at(row);
        let rec = rec.map_err(|e| Error::config(at.clone(), e.to_string()))?;
        rows.push(columns.read(&rec, row, &at)?);
    }
    let given = Given {
        kinds: columns.kind.is_some(),
        tensors: columns.tensor.is_some(),
        normals: columns.normal.is_some(),
        boundary: columns.boundary.is_some(),
    };
    point_file(rows, given, names, kappa)
}

/// Which optional columns a point source has.
#[derive(Clone, Copy)]
struct Given {
    kinds: bool,
    tensors: bool,
    normals: bool,
    boundary: bool,
}

/// The cloud of checked rows: at least two particles, no duplicates, the bounding box as
/// domain, $\Delta x$, the boundary parts or the box's faces, default volumes and kinds.
fn point_file<const D: usize>(
    rows: Vec<PointRow<D>>,
    given: Given,
    names: &Rows,
    kappa: f64,
) -> Result<PointFile<D>> {
    let name = names.name.as_str();
    let n = rows.len();
    if n < 2 {
        return Err(Error::config(
            name.to_string(),
            format!("needs at least 2 particles, found {n}"),
        ));
    }
    let positions: Vec<Point<D>> = rows.iter().map(|r| r.position).collect();
    check_duplicates(&positions, names)?;
    let (lo, hi) = crate::geometry::bounds(&positions);
    let domain = Aabb::new(lo, hi)
        .map_err(|e| Error::config(name.to_string(), format!("flat bounding box: {e}")))?;
    let box_volume: f64 = domain.lengths().iter().product();
    // the mean volume where the file gives volumes (a domain that is not its bounding box),
    // else the box's share
    let volume_sum: Option<f64> = rows.iter().map(|r| r.volume).sum();
    let spacing = (volume_sum.unwrap_or(box_volume) / n as f64).powf(1.0 / D as f64);
    let surface = match given.boundary {
        true => Some(surface(&rows, spacing, names)?),
        false => None,
    };
    let faces = match &surface {
        Some(s) => part_faces(&rows, &s.names),
        None => box_faces(&positions, &domain),
    };
    let default_volume = box_volume / n as f64;
    let default_kind = |tag: u8| match tag {
        0 => ParticleKind::Interior,
        _ => ParticleKind::Dirichlet,
    };
    Ok(PointFile {
        cloud: ParticleCloud {
            volumes: rows
                .iter()
                .map(|r| r.volume.unwrap_or(default_volume))
                .collect(),
            kinds: (rows.iter().zip(&faces))
                .map(|(r, &tag)| r.kind.unwrap_or(default_kind(tag)))
                .collect(),
            positions,
            faces,
            domain,
            spacing,
            smoothing_length: kappa * spacing,
            smoothing_lengths: None,
            surface,
        },
        tensors: given
            .tensors
            .then(|| rows.into_iter().filter_map(|r| r.tensor).collect()),
        kinds_given: given.kinds,
        normals_given: given.normals,
    })
}

/// The boundary parts of a file with a `boundary` column: names in order of first appearance,
/// unit normals (zero without normal columns), measures ($\Delta x^{D-1}$ without `area`).
fn surface<const D: usize>(
    rows: &[PointRow<D>],
    spacing: f64,
    names: &Rows,
) -> Result<crate::cloud::Surface<D>> {
    let mut parts: Vec<String> = Vec::new();
    for (row, r) in rows.iter().enumerate() {
        if let Some(b) = r.boundary.as_ref().filter(|b| !parts.contains(b)) {
            if parts.len() == crate::domain::MAX_PARTS {
                return Err(Error::config(
                    names.at(row),
                    format!(
                        "boundary = `{b}`: at most {} boundary parts (found {})",
                        crate::domain::MAX_PARTS,
                        parts.join(", ")
                    ),
                ));
            }
            parts.push(b.clone());
        }
    }
    if parts.is_empty() {
        return Err(Error::config(
            names.header(),
            "the `boundary` column names no particle's part (empty or -1 everywhere)",
        ));
    }
    let on = |r: &PointRow<D>| r.boundary.is_some();
    Ok(crate::cloud::Surface {
        names: parts,
        normals: rows
            .iter()
            .map(|r| r.normal.filter(|_| on(r)).unwrap_or([0.0; D]))
            .collect(),
        areas: rows
            .iter()
            .map(|r| match on(r) {
                true => r.area.unwrap_or(spacing.powi(D as i32 - 1)),
                false => 0.0,
            })
            .collect(),
    })
}

/// Face tags from the `boundary` column: bit k for part `parts[k]`, 0 off the boundary.
fn part_faces<const D: usize>(rows: &[PointRow<D>], parts: &[String]) -> Vec<u8> {
    rows.iter()
        .map(|r| match &r.boundary {
            Some(b) => 1 << parts.iter().position(|p| p == b).unwrap_or(0),
            None => 0,
        })
        .collect()
}

/// The columns of a point file: coordinates (required), volume, kind, tensor entries.
struct Columns<const D: usize> {
    coord: [usize; D],
    volume: Option<usize>,
    kind: Option<usize>,
    tensor: Option<Vec<usize>>,
    boundary: Option<usize>,
    normal: Option<[usize; D]>,
    area: Option<usize>,
}

/// One row of a point file, checked.
struct PointRow<const D: usize> {
    position: Point<D>,
    volume: Option<f64>,
    kind: Option<ParticleKind>,
    tensor: Option<SymTensor<D>>,
    /// The boundary part's name; `None` off the boundary.
    boundary: Option<String>,
    /// The unit outward normal, normalised from the file's.
    normal: Option<[f64; D]>,
    area: Option<f64>,
}

const AXES: [&str; 3] = ["x", "y", "z"];

/// The two spellings of the normal columns: `nx, ny, nz` and `normal_x, ...` (`solve`'s).
const NORMALS: [[&str; 3]; 2] = [["nx", "ny", "nz"], ["normal_x", "normal_y", "normal_z"]];

impl<const D: usize> Columns<D> {
    fn find(headers: &csv::StringRecord, names: &Rows) -> Result<Self> {
        check_header(headers, names.header(), D)?;
        let col = |c: &str| headers.iter().position(|h| h == c);
        let mut coord = [0usize; D];
        for k in 0..D {
            coord[k] = col(AXES[k]).ok_or_else(|| {
                Error::config(
                    names.header(),
                    format!(
                        "missing column `{}` (header: {})",
                        AXES[k],
                        headers.iter().collect::<Vec<_>>().join(",")
                    ),
                )
            })?;
        }
        let tensor: Option<Vec<usize>> = tensor_columns(D).iter().map(|c| col(c)).collect();
        if tensor.is_none() && tensor_columns(D).iter().any(|c| col(c).is_some()) {
            return Err(Error::config(
                names.header(),
                format!(
                    "tensor columns need all of {}",
                    tensor_columns(D).join(", ")
                ),
            ));
        }
        let normal = normal_columns::<D>(headers, names)?;
        let boundary = col("boundary");
        if boundary.is_none() && (normal.is_some() || col("area").is_some()) {
            return Err(Error::config(
                names.header(),
                "normal and area columns need a `boundary` column naming each particle's part (empty or -1 off the boundary)",
            ));
        }
        Ok(Self {
            coord,
            volume: col("volume"),
            kind: col("kind"),
            tensor,
            boundary,
            normal,
            area: col("area"),
        })
    }

    /// Row `row` (0-based, `at` its `file:line`).
    fn read(&self, rec: &csv::StringRecord, row: usize, at: &str) -> Result<PointRow<D>> {
        let error = |message: String| Error::config(at.to_string(), message);
        let num = |c: usize, what: &str| -> Result<f64> {
            let s = rec.get(c).unwrap_or("");
            s.parse()
                .map_err(|_| error(format!("{what} = `{s}` is not a number")))
        };
        let mut position = [0.0; D];
        for k in 0..D {
            position[k] = num(self.coord[k], AXES[k])?;
        }
        let kind = match self.kind.map(|c| rec.get(c).unwrap_or("")) {
            None => None,
            Some(k) => Some(parse_kind(k).map_err(error)?),
        };
        let boundary = self
            .boundary
            .map(|c| rec.get(c).unwrap_or("").trim())
            .filter(|b| !matches!(*b, "" | "-1"))
            .map(str::to_string);
        let normal = match (self.normal, &boundary) {
            (Some(nc), Some(_)) => {
                let mut v = [0.0; D];
                for k in 0..D {
                    v[k] = num(nc[k], NORMALS[0][k])?;
                }
                Some(v)
            }
            _ => None,
        };
        let tensor = match &self.tensor {
            None => None,
            Some(tc) => Some(
                tc.iter()
                    .zip(tensor_columns(D))
                    .map(|(&c, n)| num(c, n))
                    .collect::<Result<Vec<f64>>>()?,
            ),
        };
        RawRow {
            position,
            volume: self.volume.map(|c| num(c, "volume")).transpose()?,
            kind,
            tensor,
            area: match (self.area, &boundary) {
                (Some(c), Some(_)) => Some(num(c, "area")?),
                _ => None,
            },
            boundary,
            normal,
        }
        .check(row, at)
    }
}

/// `interior | dirichlet | flux` or `0 | 1 | 2`.
fn parse_kind(k: &str) -> std::result::Result<ParticleKind, String> {
    match k {
        "interior" | "0" => Ok(ParticleKind::Interior),
        "dirichlet" | "1" => Ok(ParticleKind::Dirichlet),
        "flux" | "2" => Ok(ParticleKind::Flux),
        other => Err(format!(
            "kind = `{other}`: expected interior/dirichlet/flux or 0/1/2"
        )),
    }
}

/// One particle's values as given (a CSV row parsed, or entries of arrays), not yet checked.
struct RawRow<const D: usize> {
    position: Point<D>,
    volume: Option<f64>,
    kind: Option<ParticleKind>,
    /// The upper triangle, row by row (`m_xx, m_xy, m_yy`, ...).
    tensor: Option<Vec<f64>>,
    boundary: Option<String>,
    normal: Option<[f64; D]>,
    area: Option<f64>,
}

impl<const D: usize> RawRow<D> {
    /// The checks every point source shares: finite values, positive volumes and areas, SPD
    /// tensors, non-zero normals (made unit); `at` locates the row in messages.
    fn check(self, row: usize, at: &str) -> Result<PointRow<D>> {
        let error = |message: String| Error::config(at.to_string(), message);
        let finite = |v: f64, what: &str| match v.is_finite() {
            true => Ok(v),
            false => Err(error(format!("{what} = {v} is not finite"))),
        };
        let positive = |v: Option<f64>, what: &str| -> Result<Option<f64>> {
            match v.map(|v| finite(v, what)).transpose()? {
                Some(v) if v <= 0.0 => Err(error(format!("{what} = {v} must be positive"))),
                v => Ok(v),
            }
        };
        for k in 0..D {
            finite(self.position[k], AXES[k])?;
        }
        let volume = positive(self.volume, "volume")?;
        let tensor = match &self.tensor {
            None => None,
            Some(v) => {
                for (&x, n) in v.iter().zip(tensor_columns(D)) {
                    finite(x, n)?;
                }
                let t = SymTensor::new(upper_to_symmetric(v), row, &self.position)
                    .map_err(|e| error(e.to_string()))?;
                Some(t)
            }
        };
        let normal = match (self.normal, &self.boundary) {
            (Some(v), Some(_)) => {
                for k in 0..D {
                    finite(v[k], NORMALS[0][k])?;
                }
                let length = crate::geometry::norm(&v);
                if length == 0.0 {
                    return Err(error(
                        "a boundary particle needs a non-zero normal".to_string(),
                    ));
                }
                Some(v.map(|c| c / length))
            }
            _ => None,
        };
        let area = match &self.boundary {
            Some(_) => positive(self.area, "area")?,
            None => None,
        };
        Ok(PointRow {
            position: self.position,
            volume,
            kind: self.kind,
            tensor,
            boundary: self.boundary,
            normal,
            area,
        })
    }
}

/// The normal columns, in one spelling, all `D` of them or none.
fn normal_columns<const D: usize>(
    headers: &csv::StringRecord,
    names: &Rows,
) -> Result<Option<[usize; D]>> {
    for spelling in NORMALS {
        let found: Vec<Option<usize>> = spelling[..D]
            .iter()
            .map(|c| headers.iter().position(|h| h == *c))
            .collect();
        if found.iter().all(Option::is_some) {
            return Ok(Some(std::array::from_fn(|k| found[k].unwrap_or(0))));
        }
        if found.iter().any(Option::is_some) {
            return Err(Error::config(
                names.header(),
                format!("normal columns need all of {}", spelling[..D].join(", ")),
            ));
        }
    }
    Ok(None)
}

/// Refuses a header that names a column twice, or names one of ours almost (`Volume`,
/// `kinds`): such a column would be dropped without a word.
fn check_header(headers: &csv::StringRecord, at: String, d: usize) -> Result<()> {
    let known: Vec<&str> = AXES[..d]
        .iter()
        .copied()
        .chain(["volume", "kind", "boundary", "area"])
        // all three normal components, as `solve` writes them in 2D too
        .chain(NORMALS.iter().flatten().copied())
        .chain(tensor_columns(d).iter().copied())
        .collect();
    for (k, h) in headers.iter().enumerate() {
        if let Some(first) = headers.iter().take(k).position(|g| g == h) {
            return Err(Error::config(
                at,
                format!(
                    "column `{h}` appears twice (columns {} and {})",
                    first + 1,
                    k + 1
                ),
            ));
        }
        if known.contains(&h) {
            continue;
        }
        if let Some(meant) = known.iter().find(|c| nearly(h, c)) {
            return Err(Error::config(
                at,
                format!(
                    "column `{h}` is not one anisph reads: did you mean `{meant}`? (names are lower case: {})",
                    known.join(", ")
                ),
            ));
        }
    }
    Ok(())
}

/// `h` is `c` but for case, or (for names of 4 letters or more) one letter added, dropped or
/// changed.
fn nearly(h: &str, c: &str) -> bool {
    let (h, c) = (h.to_lowercase(), c.to_string());
    if h == c {
        return true;
    }
    if c.len() < 4 {
        return false;
    }
    let (a, b): (Vec<char>, Vec<char>) = (h.chars().collect(), c.chars().collect());
    let (long, short) = if a.len() >= b.len() {
        (&a, &b)
    } else {
        (&b, &a)
    };
    match long.len() - short.len() {
        0 => {
            long.iter()
                .zip(short.iter())
                .filter(|(x, y)| x != y)
                .count()
                == 1
        }
        1 => (0..long.len()).any(|skip| {
            long.iter()
                .enumerate()
                .filter(|&(k, _)| k != skip)
                .map(|(_, c)| c)
                .eq(short.iter())
        }),
        _ => false,
    }
}

/// The symmetric matrix of its upper triangle, row by row (`m_xx, m_xy, m_yy`, ...).
fn upper_to_symmetric<const D: usize>(v: &[f64]) -> Matrix<D> {
    let mut m: Matrix<D> = [[0.0; D]; D];
    let mut k = 0;
    for r in 0..D {
        for c in r..D {
            m[r][c] = v[k];
            m[c][r] = v[k];
            k += 1;
        }
    }
    m
}

/// Refuses two particles at the same point, naming both lines (sort by coordinates, compare
/// neighbours).
fn check_duplicates<const D: usize>(positions: &[Point<D>], names: &Rows) -> Result<()> {
    let mut order: Vec<usize> = (0..positions.len()).collect();
    order.sort_by(|&a, &b| {
        positions[a]
            .iter()
            .zip(&positions[b])
            .map(|(x, y)| x.total_cmp(y))
            .find(|o| o.is_ne())
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    for w in order.windows(2) {
        if positions[w[0]] == positions[w[1]] {
            let (a, b) = (w[0].min(w[1]), w[0].max(w[1]));
            return Err(Error::config(
                names.at(b),
                format!("duplicate coordinates: same point as {}", names.label(a)),
            ));
        }
    }
    Ok(())
}

/// The faces of the bounding box each particle lies on (bit 2k: min along axis k, 2k + 1:
/// max), to 1e-9 of the box's longest side.
fn box_faces<const D: usize>(positions: &[Point<D>], domain: &Aabb<D>) -> Vec<u8> {
    let tol = 1e-9 * domain.lengths().iter().cloned().fold(0.0, f64::max);
    positions
        .iter()
        .map(|p| {
            let mut tag = 0u8;
            for k in 0..D {
                if (p[k] - domain.min[k]).abs() <= tol {
                    tag |= 1 << (2 * k);
                }
                if (domain.max[k] - p[k]).abs() <= tol {
                    tag |= 1 << (2 * k + 1);
                }
            }
            tag
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arrays_give_the_cloud_of_the_same_point_file() {
        let text = "x,y,volume,kind,boundary,nx,ny\n0,0,0.5,dirichlet,wall,0,-2\n1,0,0.25,1,wall,0,-1\n0.5,0.5,1,interior,,0,0\n0,1,0.5,flux,lid,0,3\n";
        let from_text = read_points_str::<2>(text, "t.csv", 1.3).unwrap();
        let arrays = PointArrays {
            dimension: 2,
            positions: vec![0.0, 0.0, 1.0, 0.0, 0.5, 0.5, 0.0, 1.0],
            volumes: Some(vec![0.5, 0.25, 1.0, 0.5]),
            kinds: Some(
                ["dirichlet", "1", "interior", "flux"]
                    .map(String::from)
                    .to_vec(),
            ),
            boundary: Some(["wall", "wall", "", "lid"].map(String::from).to_vec()),
            normals: Some(vec![0.0, -2.0, 0.0, -1.0, 0.0, 0.0, 0.0, 3.0]),
            areas: None,
        };
        let from_arrays = points_from_arrays::<2>(&arrays, "arrays", 1.3).unwrap();
        let (a, b) = (&from_text.cloud, &from_arrays.cloud);
        assert_eq!(a.positions, b.positions);
        assert_eq!(a.volumes, b.volumes);
        assert_eq!(a.kinds, b.kinds);
        assert_eq!(a.faces, b.faces);
        assert_eq!(a.spacing, b.spacing);
        let (sa, sb) = (a.surface.as_ref().unwrap(), b.surface.as_ref().unwrap());
        assert_eq!(
            (&sa.names, &sa.normals, &sa.areas),
            (&sb.names, &sb.normals, &sb.areas)
        );
        assert!(from_arrays.kinds_given && from_arrays.normals_given);
        // the same checks, naming the particle
        let mut bad = arrays.clone();
        bad.volumes = Some(vec![0.5, 0.25, -1.0, 0.5]);
        let e = points_from_arrays::<2>(&bad, "arrays", 1.3)
            .unwrap_err()
            .to_string();
        assert_eq!(e, "arrays: point 2: volume = -1 must be positive");
        let mut short = arrays.clone();
        short.normals = Some(vec![0.0; 6]);
        let e = points_from_arrays::<2>(&short, "arrays", 1.3)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("`normals` has 6 entries for 4 particles (expected 8)"),
            "{e}"
        );
        let mut zero = arrays;
        zero.normals = Some(vec![0.0; 8]);
        let e = points_from_arrays::<2>(&zero, "arrays", 1.3)
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "arrays: point 0: a boundary particle needs a non-zero normal"
        );
    }

    #[test]
    fn errors_in_a_vtu_name_its_points_not_the_lines_of_the_converted_table() {
        let mut d =
            crate::io::fields::PointData::new(&[[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 0.0]]);
        d.integer("kind", [1, 1, 7, 1]);
        let path = std::env::temp_dir().join(format!("anisph-{}-points.vtu", std::process::id()));
        let vtk = super::super::vtk::VtuFormat::default();
        std::fs::write(&path, super::super::vtk::to_vtu(&d, vtk)).unwrap();
        let e = read_points::<2>(&path, 1.3).unwrap_err().to_string();
        assert!(
            e.contains("points.vtu: point 2") && e.contains("kind = `7`"),
            "{e}"
        );
        d.fields.clear();
        let uncompressed = super::super::vtk::VtuFormat {
            compress: false,
            ..vtk
        };
        std::fs::write(&path, super::super::vtk::to_vtu(&d, uncompressed)).unwrap();
        let e = read_points::<2>(&path, 1.3).unwrap_err().to_string();
        assert!(
            e.contains("point 3") && e.contains("same point as point 1"),
            "{e}"
        );
        std::fs::remove_file(path).unwrap();
        let e = read_points_str::<2>("x,y\n0,0\n1,1\n0,0\n", "p.csv", 1.3).unwrap_err();
        assert!(
            e.to_string().contains("p.csv:4") && e.to_string().contains("as line 2"),
            "{e}"
        );
    }

    #[test]
    fn reads_points_and_tags_the_box_faces() {
        let text = "x,y\n0,0\n1,0\n0,1\n1,1\n0.5,0.5\n";
        let f = read_points_str::<2>(text, "p.csv", 1.3).unwrap();
        assert_eq!(f.cloud.len(), 5);
        assert_eq!(f.cloud.interior(), vec![4]);
        assert!((f.cloud.volumes[0] - 0.2).abs() < 1e-15);
    }

    #[test]
    fn bad_point_files_name_the_line() {
        let e = read_points_str::<2>("x,y\n0,0\n1,nan\n", "p.csv", 1.3)
            .unwrap_err()
            .to_string();
        assert!(e.contains("p.csv:3") && e.contains("not finite"), "{e}");
        let e = read_points_str::<2>("x,y\n0,0\n1,1\n0.5,0.5\n1,1\n", "p.csv", 1.3)
            .unwrap_err()
            .to_string();
        assert!(e.contains("p.csv:5") && e.contains("line 3"), "{e}");
        let e = read_points_str::<2>("x,z\n0,0\n", "p.csv", 1.3)
            .unwrap_err()
            .to_string();
        assert!(e.contains("missing column `y`"), "{e}");
        let e = read_points_str::<2>("x,y,m_xx,m_xy,m_yy\n0,0,1,2,1\n1,1,1,0,1\n", "p.csv", 1.3)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("p.csv:2") && e.contains("not positive definite"),
            "{e}"
        );
        let e = read_points_str::<2>("x,y\n0,0\n1,abc\n", "p.csv", 1.3)
            .unwrap_err()
            .to_string();
        assert!(e.contains("p.csv:3") && e.contains("not a number"), "{e}");
    }

    #[test]
    fn csv_output_has_component_columns() {
        let mut d = PointData::new(&[[0.0, 1.0], [2.0, 3.0]]);
        d.scalar("p", vec![1.0, 2.0])
            .vector("u", &[[1.0, 0.0], [0.0, 1.0]])
            .integer("tag", [0, 5]);
        let s = to_csv(&d, 2);
        assert_eq!(s.lines().next(), Some("x,y,p,u_x,u_y,u_z,tag"));
        assert_eq!(s.lines().nth(2).unwrap().split(',').next_back(), Some("5"));
    }
}
