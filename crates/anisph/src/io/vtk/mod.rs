//! VTK XML unstructured grids (`.vtu`): one vertex cell per particle, the fields as point data.
//!
//! Written ([`write_vtu_to`]) in one of three encodings ([`Encoding`]): appended raw binary
//! (the default: the arrays' bytes after the XML, `header_type="UInt64"`), base64 inline, or
//! ASCII; binary arrays zlib-compressed by default in VTK's blocked layout (blocks compressed
//! in parallel, or stored where they do not compress). Points and real fields are `Float64`,
//! or `Float32` on request ([`VtuFormat::float32`]);
//! integer fields take the narrowest of `UInt8`, `Int32`, `Int64` that holds their values.
//! Opens in ParaView and VisIt; read back by meshio and VTK's own reader in CI, and by [`Vtu`]
//! (what anisph writes and what meshio and VTK write) for point files.

use super::fields::PointData;
use crate::error::Result;
use rayon::prelude::*;
use std::io::Write;
use std::path::Path;

mod read;
pub use read::{vtu_points_as_csv, ImageGeometry, Vtu, VtuArray};

/// How the arrays of a `.vtu` are stored.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Encoding {
    /// Raw bytes appended after the XML (`<AppendedData encoding="raw">`): smallest, fastest.
    #[default]
    Binary,
    /// Base64 inside each `DataArray` (`format="binary"`): valid XML throughout.
    Base64,
    /// Decimal text (`format="ascii"`): for reading by eye.
    Ascii,
}

impl Encoding {
    /// The names the case file's `[output] vtu` takes.
    pub const NAMES: [&'static str; 3] = ["binary", "base64", "ascii"];

    /// The encoding named `name` (one of [`Encoding::NAMES`]).
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "binary" => Some(Self::Binary),
            "base64" => Some(Self::Base64),
            "ascii" => Some(Self::Ascii),
            _ => None,
        }
    }
}

/// The encoding of a `.vtu` and whether its binary arrays are compressed (by default:
/// appended binary, compressed).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct VtuFormat {
    /// The arrays' encoding.
    pub encoding: Encoding,
    /// zlib-compress the arrays (binary and base64 only; ASCII is never compressed).
    pub compress: bool,
    /// Points and real fields as `Float32` (rounded to nearest), not `Float64`: about half the
    /// file, seven significant digits.
    pub float32: bool,
}

impl Default for VtuFormat {
    fn default() -> Self {
        Self {
            encoding: Encoding::Binary,
            compress: true,
            float32: false,
        }
    }
}

/// Uncompressed bytes per compressed block (VTK's layout: blocks are independent, so they are
/// compressed in parallel).
const BLOCK: usize = 1 << 18;

/// The element types the writer uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Ty {
    U8,
    I32,
    I64,
    F32,
    F64,
}

impl Ty {
    fn name(self) -> &'static str {
        match self {
            Ty::U8 => "UInt8",
            Ty::I32 => "Int32",
            Ty::I64 => "Int64",
            Ty::F32 => "Float32",
            Ty::F64 => "Float64",
        }
    }

    fn size(self) -> usize {
        match self {
            Ty::U8 => 1,
            Ty::I32 | Ty::F32 => 4,
            Ty::I64 | Ty::F64 => 8,
        }
    }

    /// The narrowest integer type holding `values`.
    fn integer_for(values: impl Iterator<Item = i64>) -> Ty {
        let (lo, hi) = values.fold((0, 0), |(lo, hi), v| (v.min(lo), v.max(hi)));
        if lo >= 0 && hi <= i64::from(u8::MAX) {
            Ty::U8
        } else if lo >= i64::from(i32::MIN) && hi <= i64::from(i32::MAX) {
            Ty::I32
        } else {
            Ty::I64
        }
    }

    /// Writes `v` into `out` (`size()` bytes), little-endian.
    fn put(self, out: &mut [u8], v: f64) {
        match self {
            Ty::U8 => out[0] = v as u8,
            Ty::I32 => out.copy_from_slice(&(v as i32).to_le_bytes()),
            Ty::I64 => out.copy_from_slice(&(v as i64).to_le_bytes()),
            Ty::F32 => out.copy_from_slice(&(v as f32).to_le_bytes()),
            Ty::F64 => out.copy_from_slice(&v.to_le_bytes()),
        }
    }
}

/// Where an array's values come from.
#[derive(Clone, Copy)]
enum Values<'a> {
    /// A field's values (integers held as `f64`).
    Field(&'a [f64]),
    /// The points, three coordinates each.
    Points(&'a [[f64; 3]]),
    /// `from, from + 1, ...` (`len` of them).
    Counting { from: usize, len: usize },
    /// `value`, `len` times.
    Repeat { value: u8, len: usize },
}

impl Values<'_> {
    fn len(&self) -> usize {
        match self {
            Values::Field(v) => v.len(),
            Values::Points(p) => 3 * p.len(),
            Values::Counting { len, .. } | Values::Repeat { len, .. } => *len,
        }
    }

    fn get(&self, i: usize) -> f64 {
        match self {
            Values::Field(v) => v[i],
            Values::Points(p) => p[i / 3][i % 3],
            Values::Counting { from, .. } => (from + i) as f64,
            Values::Repeat { value, .. } => f64::from(*value),
        }
    }
}

/// One `DataArray` to write.
struct Array<'a> {
    /// Empty for the points.
    name: String,
    components: usize,
    ty: Ty,
    values: Values<'a>,
}

impl Array<'_> {
    /// Values `range` as little-endian bytes.
    fn fill(&self, range: std::ops::Range<usize>, out: &mut [u8]) {
        let size = self.ty.size();
        for (b, i) in out.chunks_exact_mut(size).zip(range) {
            self.ty.put(b, self.values.get(i));
        }
    }

    /// The binary form of the array: VTK's header (`UInt64` words) and the data, compressed
    /// or not. Each compressed block is filled and compressed by one thread, while its bytes
    /// are in cache; uncompressed data are filled in parallel pieces.
    fn block(&self, compress: bool) -> Block {
        let (size, len) = (self.ty.size(), self.values.len());
        let per_block = BLOCK / size;
        if !compress {
            let mut data = vec![0u8; size * len];
            data.par_chunks_mut(BLOCK).enumerate().for_each(|(k, out)| {
                let start = k * per_block;
                self.fill(start..start + out.len() / size, out);
            });
            let header = (data.len() as u64).to_le_bytes().to_vec();
            return Block {
                header,
                pieces: vec![data],
            };
        }
        let pieces: Vec<Vec<u8>> = (0..len.div_ceil(per_block))
            .into_par_iter()
            .map(|k| {
                let range = k * per_block..((k + 1) * per_block).min(len);
                let mut bytes = vec![0u8; size * range.len()];
                self.fill(range, &mut bytes);
                zlib(&bytes)
            })
            .collect();
        let last = (size * len) % BLOCK;
        let mut words = vec![pieces.len() as u64, BLOCK as u64, last as u64];
        words.extend(pieces.iter().map(|b| b.len() as u64));
        let header = words.iter().flat_map(|w| w.to_le_bytes()).collect();
        Block { header, pieces }
    }

    /// The `<DataArray` start tag's attributes.
    fn attributes(&self) -> String {
        let mut a = format!("type=\"{}\"", self.ty.name());
        if !self.name.is_empty() {
            a.push_str(&format!(
                " Name=\"{}\"",
                quick_xml::escape::escape(&self.name)
            ));
        }
        if self.components != 1 || self.name.is_empty() {
            a.push_str(&format!(" NumberOfComponents=\"{}\"", self.components));
        }
        a
    }
}

/// An array's binary form: VTK's header, and the data (one piece, or the compressed blocks).
struct Block {
    header: Vec<u8>,
    pieces: Vec<Vec<u8>>,
}

impl Block {
    fn len(&self) -> usize {
        self.header.len() + self.pieces.iter().map(Vec::len).sum::<usize>()
    }
}

/// One block as a zlib stream: compressed at the fastest level if a probe of its first
/// [`PROBE`] bytes compresses to less than half, else stored (zlib's level 0, a copy).
/// Measured on `cases/deck_2d.toml` at 10⁶ particles: the 2D velocity (its third component
/// zero) compresses by 30 % at ~34 MB/s, several times the cost of writing it, and the other
/// `Float64` solution fields and the jittered points hardly at all; integer fields and
/// constant ones (a constant tensor's eigen-data, the volumes of a lattice) to 1–3 %, fast.
fn zlib(bytes: &[u8]) -> Vec<u8> {
    use flate2::Compression;
    let probe = &bytes[..bytes.len().min(PROBE)];
    let level = match 2 * deflate(probe, Compression::fast()).len() < probe.len() {
        true => Compression::fast(),
        false => Compression::none(),
    };
    deflate(bytes, level)
}

/// The bytes of a block's probe for [`zlib`].
const PROBE: usize = 1 << 12;

fn deflate(bytes: &[u8], level: flate2::Compression) -> Vec<u8> {
    // room for a stored block (5 bytes per 64 KiB and the stream's 6): no reallocation
    let room = bytes.len() + bytes.len() / (1 << 12) + 64;
    let mut e = flate2::write::ZlibEncoder::new(Vec::with_capacity(room), level);
    e.write_all(bytes).expect("writing to a Vec does not fail");
    e.finish().expect("writing to a Vec does not fail")
}

/// The arrays of `data`, in the order they are written: point data, points, cells; reals as
/// `real` (`Float64` or `Float32`).
fn arrays(data: &PointData, real: Ty) -> (Vec<Array<'_>>, Array<'_>, [Array<'_>; 3]) {
    let n = data.points.len();
    let fields = data
        .fields
        .iter()
        .map(|f| Array {
            name: f.name.clone(),
            components: f.components,
            ty: if f.integer {
                Ty::integer_for(f.values.iter().map(|&v| v as i64))
            } else {
                real
            },
            values: Values::Field(&f.values),
        })
        .collect();
    let points = Array {
        name: String::new(),
        components: 3,
        ty: real,
        values: Values::Points(&data.points),
    };
    let index = if n < i32::MAX as usize {
        Ty::I32
    } else {
        Ty::I64
    };
    let cell = |name: &str, ty, values| Array {
        name: name.into(),
        components: 1,
        ty,
        values,
    };
    let cells = [
        cell("connectivity", index, Values::Counting { from: 0, len: n }),
        cell("offsets", index, Values::Counting { from: 1, len: n }),
        // VTK_VERTEX
        cell("types", Ty::U8, Values::Repeat { value: 1, len: n }),
    ];
    (fields, points, cells)
}

/// Writes the `.vtu` document of `data` in `format` to `w`.
///
/// # Errors
/// What `w` returns.
pub fn write_vtu_to(w: &mut dyn Write, data: &PointData, format: VtuFormat) -> std::io::Result<()> {
    let n = data.points.len();
    let real = if format.float32 { Ty::F32 } else { Ty::F64 };
    let (fields, points, cells) = arrays(data, real);
    let compress = format.compress && format.encoding != Encoding::Ascii;
    let all: Vec<&Array> = fields.iter().chain([&points]).chain(&cells).collect();
    // binary blocks first: the appended layout needs their sizes for the offsets
    let blocks: Vec<Block> = match format.encoding {
        Encoding::Ascii => Vec::new(),
        _ => all.iter().map(|a| a.block(compress)).collect(),
    };
    let mut offsets = Vec::with_capacity(blocks.len());
    let mut at = 0usize;
    for b in &blocks {
        offsets.push(at);
        at += b.len();
    }
    // each array's block and offset, taken in the order the arrays are written
    let mut slots = blocks.iter().zip(offsets);
    let compressor = if compress {
        " compressor=\"vtkZLibDataCompressor\""
    } else {
        ""
    };
    writeln!(w, "<?xml version=\"1.0\"?>")?;
    writeln!(w, "<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\"{compressor}>")?;
    writeln!(w, "  <UnstructuredGrid>")?;
    write_part_names(w, &data.part_names)?;
    writeln!(
        w,
        "    <Piece NumberOfPoints=\"{n}\" NumberOfCells=\"{n}\">"
    )?;
    let encoding = format.encoding;
    writeln!(w, "      <PointData>")?;
    for a in &fields {
        write_array(w, a, encoding, slots.next())?;
    }
    writeln!(w, "      </PointData>\n      <Points>")?;
    write_array(w, &points, encoding, slots.next())?;
    writeln!(w, "      </Points>\n      <Cells>")?;
    for a in &cells {
        write_array(w, a, encoding, slots.next())?;
    }
    writeln!(w, "      </Cells>\n    </Piece>\n  </UnstructuredGrid>")?;
    if format.encoding == Encoding::Binary {
        w.write_all(b"  <AppendedData encoding=\"raw\">\n   _")?;
        for b in &blocks {
            w.write_all(&b.header)?;
            for piece in &b.pieces {
                w.write_all(piece)?;
            }
        }
        w.write_all(b"\n  </AppendedData>\n")?;
    }
    writeln!(w, "</VTKFile>")
}

/// The boundary parts' names as field data: one array per part, named `boundary:<name>`,
/// holding the index the `boundary` field uses.
fn write_part_names(w: &mut dyn Write, names: &[String]) -> std::io::Result<()> {
    if names.is_empty() {
        return Ok(());
    }
    writeln!(w, "    <FieldData>")?;
    for (k, name) in names.iter().enumerate() {
        let name = quick_xml::escape::escape(name);
        writeln!(w, "      <DataArray type=\"Int64\" Name=\"boundary:{name}\" NumberOfTuples=\"1\" format=\"ascii\">{k}</DataArray>")?;
    }
    writeln!(w, "    </FieldData>")
}

/// One `DataArray`: inline (ASCII, or base64 of its block) or a reference to its block's
/// offset in the appended data (`slot`: the block and offset, none for ASCII).
fn write_array(
    w: &mut dyn Write,
    a: &Array,
    encoding: Encoding,
    slot: Option<(&Block, usize)>,
) -> std::io::Result<()> {
    let attributes = a.attributes();
    let indent = "        ";
    match (encoding, slot) {
        (Encoding::Binary, Some((_, offset))) => {
            writeln!(
                w,
                "{indent}<DataArray {attributes} format=\"appended\" offset=\"{offset}\"/>"
            )
        }
        (Encoding::Base64, Some((block, _))) => {
            write!(
                w,
                "{indent}<DataArray {attributes} format=\"binary\">\n{indent}  "
            )?;
            write_base64(w, block)?;
            writeln!(w, "\n{indent}</DataArray>")
        }
        _ => {
            writeln!(w, "{indent}<DataArray {attributes} format=\"ascii\">")?;
            write_ascii(w, a, indent)?;
            writeln!(w, "{indent}</DataArray>")
        }
    }
}

/// The base64 of a block, its header and its data encoded separately (as VTK does).
fn write_base64(w: &mut dyn Write, block: &Block) -> std::io::Result<()> {
    use base64::Engine;
    let engine = base64::engine::general_purpose::STANDARD;
    w.write_all(engine.encode(&block.header).as_bytes())?;
    // the data contiguous (a copy only for compressed blocks), encoded in parallel in pieces
    // of a multiple of 3 bytes (no padding between them)
    let data: std::borrow::Cow<[u8]> = match block.pieces.as_slice() {
        [one] => one.into(),
        many => many.concat().into(),
    };
    let pieces: Vec<String> = data.par_chunks(3 << 16).map(|c| engine.encode(c)).collect();
    for p in pieces {
        w.write_all(p.as_bytes())?;
    }
    Ok(())
}

/// The values of `a` as decimal text, eight tuples to a line.
fn write_ascii(w: &mut dyn Write, a: &Array, indent: &str) -> std::io::Result<()> {
    let per_line = 8 * a.components.max(1);
    let len = a.values.len();
    for start in (0..len).step_by(per_line) {
        write!(w, "{indent}  ")?;
        for i in start..(start + per_line).min(len) {
            let v = a.values.get(i);
            if a.ty == Ty::F64 {
                write!(w, "{v:e} ")?;
            } else if a.ty == Ty::F32 {
                write!(w, "{:e} ", v as f32)?;
            } else {
                write!(w, "{} ", v as i64)?;
            }
        }
        writeln!(w)?;
    }
    Ok(())
}

/// The `.vtu` document of `data` in `format`, in memory.
pub fn to_vtu(data: &PointData, format: VtuFormat) -> Vec<u8> {
    let mut out = Vec::new();
    write_vtu_to(&mut out, data, format).expect("writing to a Vec does not fail");
    out
}

/// Writes `data` as `.vtu` in `format` (atomically).
///
/// # Errors
/// [`crate::Error::Io`] naming the path.
pub fn write_vtu(path: &Path, data: &PointData, format: VtuFormat) -> Result<()> {
    super::write_atomic_with(path, |w| write_vtu_to(w, data, format))
}

/// The `.pvtu` document (VTK's parallel unstructured grid) that joins the `.vtu` pieces
/// `pieces` (paths relative to the `.pvtu`), each written from data with the fields of `data`
/// in `format`. The array types are `data`'s: an integer field's type follows its range
/// (`UInt8` up to 255), so every piece's integer fields must share their type.
pub fn to_pvtu(data: &PointData, pieces: &[String], format: VtuFormat) -> String {
    let real = if format.float32 { Ty::F32 } else { Ty::F64 };
    let (fields, points, cells) = arrays(data, real);
    let declare = |arrays: &[&Array]| -> String {
        arrays
            .iter()
            .map(|a| format!("      <PDataArray {}/>\n", a.attributes()))
            .collect()
    };
    let sources: String = pieces
        .iter()
        .map(|p| {
            format!(
                "    <Piece Source=\"{}\"/>\n",
                quick_xml::escape::escape(p.as_str())
            )
        })
        .collect();
    format!(
        "<?xml version=\"1.0\"?>\n\
         <VTKFile type=\"PUnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n\
         \x20 <PUnstructuredGrid GhostLevel=\"0\">\n\
         \x20   <PPointData>\n{}    </PPointData>\n\
         \x20   <PPoints>\n{}    </PPoints>\n\
         \x20   <PCells>\n{}    </PCells>\n\
         {sources}  </PUnstructuredGrid>\n</VTKFile>\n",
        declare(&fields.iter().collect::<Vec<_>>()),
        declare(&[&points]),
        declare(&cells.iter().collect::<Vec<_>>()),
    )
}

#[cfg(test)]
mod tests;
