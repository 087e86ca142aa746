//! Reading VTK XML files (`.vtu` unstructured grids, `.vti` image data): the XML header with
//! `quick-xml`, then each array as it is stored
//! (ASCII, base64 inline, appended raw or base64; uncompressed or zlib-compressed blocks;
//! `UInt32` or `UInt64` headers; either byte order). Every count and size is checked against
//! the bytes present before anything is allocated, so a truncated or corrupt file is an error
//! naming the file and the array, never a panic.

use crate::error::{Error, Result};
use quick_xml::events::{BytesStart, Event};
use rayon::prelude::*;
use std::fmt::Write as _;

/// A scalar type of a `DataArray`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    I64,
    U64,
    F32,
    F64,
}

impl Scalar {
    fn parse(name: &str) -> Option<Self> {
        Some(match name {
            "Int8" | "Char" => Self::I8,
            "UInt8" | "UChar" => Self::U8,
            "Int16" | "Short" => Self::I16,
            "UInt16" | "UShort" => Self::U16,
            "Int32" | "Int" => Self::I32,
            "UInt32" | "UInt" => Self::U32,
            "Int64" | "Long" => Self::I64,
            "UInt64" | "ULong" => Self::U64,
            "Float32" | "Float" => Self::F32,
            "Float64" | "Double" => Self::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Self::I8 | Self::U8 => 1,
            Self::I16 | Self::U16 => 2,
            Self::I32 | Self::U32 | Self::F32 => 4,
            Self::I64 | Self::U64 | Self::F64 => 8,
        }
    }

    fn integer(self) -> bool {
        !matches!(self, Self::F32 | Self::F64)
    }

    /// The value of `b` (`size()` bytes, little-endian unless `big`).
    fn value(self, b: &[u8], big: bool) -> f64 {
        let mut le = [0u8; 8];
        le[..b.len()].copy_from_slice(b);
        if big {
            le[..b.len()].reverse();
        }
        match self {
            Self::I8 => f64::from(le[0] as i8),
            Self::U8 => f64::from(le[0]),
            Self::I16 => f64::from(i16::from_le_bytes([le[0], le[1]])),
            Self::U16 => f64::from(u16::from_le_bytes([le[0], le[1]])),
            Self::I32 => f64::from(i32::from_le_bytes(le[..4].try_into().expect("4 bytes"))),
            Self::U32 => f64::from(u32::from_le_bytes(le[..4].try_into().expect("4 bytes"))),
            Self::I64 => i64::from_le_bytes(le) as f64,
            Self::U64 => u64::from_le_bytes(le) as f64,
            Self::F32 => f64::from(f32::from_le_bytes(le[..4].try_into().expect("4 bytes"))),
            Self::F64 => f64::from_le_bytes(le),
        }
    }
}

/// Where a `DataArray` sits in the file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Section {
    Points,
    PointData,
    CellData,
    FieldData,
    Other,
}

/// How a `DataArray` holds its values.
#[derive(Clone, Debug, PartialEq)]
enum Storage {
    Ascii(String),
    Base64(String),
    Appended(usize),
}

/// A `DataArray` as declared in the header.
#[derive(Clone, Debug)]
struct Declared {
    name: String,
    section: Section,
    scalar: Scalar,
    components: usize,
    storage: Storage,
    /// The tuples of a field-data array.
    tuples: Option<usize>,
}

/// `ImageData`'s `WholeExtent`, `Origin` and `Spacing`; an identity `Direction`.
fn image_attributes(a: &[(String, String)]) -> std::result::Result<ImageGeometry, String> {
    let numbers = |key: &str, default: &str| -> std::result::Result<[f64; 3], String> {
        let text = get(a, key).unwrap_or(default);
        let v: Vec<f64> = text
            .split_whitespace()
            .map(str::parse)
            .collect::<std::result::Result<_, _>>()
            .map_err(|_| format!("{key} = `{text}` is not three numbers"))?;
        <[f64; 3]>::try_from(v).map_err(|_| format!("{key} = `{text}` is not three numbers"))
    };
    let direction = get(a, "Direction").unwrap_or("1 0 0 0 1 0 0 0 1");
    let identity = direction
        .split_whitespace()
        .map(str::parse::<f64>)
        .eq([1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0].map(Ok));
    if !identity {
        return Err(format!(
            "Direction = `{direction}`: only axis-aligned images are read (identity Direction)"
        ));
    }
    let whole = get(a, "WholeExtent").ok_or("ImageData has no WholeExtent")?;
    let image = ImageGeometry {
        extent: extent(whole)?,
        origin: numbers("Origin", "0 0 0")?,
        spacing: numbers("Spacing", "1 1 1")?,
    };
    if image.spacing.iter().any(|s| !(s.is_finite() && *s > 0.0))
        || image.origin.iter().any(|o| !o.is_finite())
    {
        return Err(format!(
            "Spacing {:?} must be positive and Origin {:?} finite",
            image.spacing, image.origin
        ));
    }
    Ok(image)
}

/// Six point indices `x0 x1 y0 y1 z0 z1`, each pair ordered.
fn extent(text: &str) -> std::result::Result<[i64; 6], String> {
    let v: Vec<i64> = text
        .split_whitespace()
        .map(str::parse)
        .collect::<std::result::Result<_, _>>()
        .map_err(|_| format!("extent `{text}` is not six integers"))?;
    let e = <[i64; 6]>::try_from(v).map_err(|_| format!("extent `{text}` is not six integers"))?;
    if (0..3).any(|k| e[2 * k] > e[2 * k + 1]) || e.iter().any(|v| v.abs() > 1 << 40) {
        return Err(format!(
            "extent `{text}`: each first index must be at most its last"
        ));
    }
    Ok(e)
}

/// The appended data block.
#[derive(Clone, Copy, Debug)]
struct Appended {
    /// The byte after the `_` that starts it.
    start: usize,
    /// The end of its bytes (the closing tag, or the end of the file).
    end: usize,
    base64: bool,
}

/// One array read from a `.vtu`.
#[derive(Clone, Debug, PartialEq)]
pub struct VtuArray {
    /// The array's `Name`.
    pub name: String,
    /// Components per tuple.
    pub components: usize,
    /// An integer type in the file.
    pub integer: bool,
    /// The values, `components` per tuple.
    pub values: Vec<f64>,
}

/// The geometry of a VTK image (`<ImageData>`): a regular grid of points.
#[derive(Clone, Debug, PartialEq)]
pub struct ImageGeometry {
    /// `WholeExtent`: first and last point index per axis.
    pub extent: [i64; 6],
    /// `Origin`: the position of point index 0.
    pub origin: [f64; 3],
    /// `Spacing` between points, per axis.
    pub spacing: [f64; 3],
}

impl ImageGeometry {
    /// Cells per axis (1 along an axis with a single layer of points).
    pub fn cells(&self) -> [usize; 3] {
        std::array::from_fn(|k| (self.extent[2 * k + 1] - self.extent[2 * k]).max(1) as usize)
    }

    /// The box of the cells, per axis.
    pub fn bounds(&self, axis: usize) -> (f64, f64) {
        let lo = self.origin[axis] + self.extent[2 * axis] as f64 * self.spacing[axis];
        (lo, lo + self.cells()[axis] as f64 * self.spacing[axis])
    }
}

/// A parsed VTK XML file (one piece, a `.vtu` or a `.vti`): its arrays are decoded when asked
/// for.
#[derive(Debug)]
pub struct Vtu<'a> {
    name: String,
    bytes: &'a [u8],
    /// The `VTKFile`'s `type`.
    kind: String,
    image: Option<ImageGeometry>,
    points: usize,
    /// Bytes per header word: 4 (`UInt32`) or 8 (`UInt64`).
    word_size: usize,
    big_endian: bool,
    compressed: bool,
    arrays: Vec<Declared>,
    appended: Option<Appended>,
}

impl<'a> Vtu<'a> {
    /// Parses the XML of a `.vtu` file's `bytes`; `name` labels errors.
    ///
    /// # Errors
    /// [`Error::Config`] naming the file: not a VTK unstructured grid, malformed XML, several
    /// pieces, unknown types or formats, compressors other than zlib.
    pub fn parse(bytes: &'a [u8], name: &str) -> Result<Self> {
        Self::parse_as(bytes, name, "UnstructuredGrid")
    }

    /// Parses a `.vti` file (VTK image data: a regular grid, its cell data read with
    /// [`Vtu::cell_data`]).
    ///
    /// # Errors
    /// As [`Vtu::parse`]; an image that is not axis-aligned (`Direction`) or whose piece is not
    /// the whole extent.
    pub fn parse_image(bytes: &'a [u8], name: &str) -> Result<Self> {
        Self::parse_as(bytes, name, "ImageData")
    }

    /// The image's grid (for a `.vti`).
    pub fn image(&self) -> Option<&ImageGeometry> {
        self.image.as_ref()
    }

    fn parse_as(bytes: &'a [u8], name: &str, kind: &str) -> Result<Self> {
        let bad = |m: String| Error::Config {
            location: name.to_string(),
            message: m,
        };
        let xml_end = find(bytes, b"<AppendedData").unwrap_or(bytes.len());
        let xml = std::str::from_utf8(&bytes[..xml_end])
            .map_err(|e| bad(format!("the XML is not UTF-8 (byte {})", e.valid_up_to())))?;
        let mut vtu = Vtu {
            name: name.to_string(),
            bytes,
            kind: String::new(),
            image: None,
            points: 0,
            word_size: 4,
            big_endian: false,
            compressed: false,
            arrays: Vec::new(),
            appended: None,
        };
        let closed = vtu.read_xml(xml).map_err(bad)?;
        if vtu.kind != kind {
            let what = match kind {
                "ImageData" => "VTK image data (<VTKFile type=\"ImageData\">, a .vti)",
                _ => "a VTK unstructured grid (<VTKFile type=\"UnstructuredGrid\">)",
            };
            return Err(bad(format!("not {what}")));
        }
        if xml_end < bytes.len() {
            vtu.appended = Some(appended(bytes, xml_end).map_err(bad)?);
        } else if !closed {
            return Err(bad("truncated: the file ends before </VTKFile>".into()));
        }
        if vtu
            .arrays
            .iter()
            .any(|a| matches!(a.storage, Storage::Appended(_)))
            && vtu.appended.is_none()
        {
            return Err(bad(
                "arrays refer to appended data, but there is no <AppendedData>".into(),
            ));
        }
        Ok(vtu)
    }

    /// Reads the XML header's elements (the text before any appended data); returns whether
    /// it closes (`</VTKFile>`).
    fn read_xml(&mut self, xml: &str) -> std::result::Result<bool, String> {
        let mut reader = quick_xml::Reader::from_str(xml);
        let (mut section, mut pieces, mut closed) = (Section::Other, 0, false);
        let mut open: Option<Declared> = None;
        loop {
            let at = reader.buffer_position();
            let event = reader
                .read_event()
                .map_err(|e| format!("malformed XML near byte {at}: {e}"))?;
            match event {
                Event::Start(ref e) | Event::Empty(ref e) => {
                    let empty = matches!(event, Event::Empty(_));
                    let a = attributes(e)?;
                    match e.name().as_ref() {
                        "VTKFile" => self.file_attributes(&a)?,
                        "ImageData" => self.image = Some(image_attributes(&a)?),
                        "Piece" => {
                            pieces += 1;
                            self.piece_attributes(&a)?;
                        }
                        "Points" => section = Section::Points,
                        "PointData" => section = Section::PointData,
                        "CellData" => section = Section::CellData,
                        "FieldData" => section = Section::FieldData,
                        "Cells" => section = Section::Other,
                        "DataArray" => {
                            let d = declared(&a, section)?;
                            if empty {
                                self.arrays.push(d);
                            } else {
                                open = Some(d);
                            }
                        }
                        _ => {}
                    }
                }
                Event::Text(t) => {
                    if let Some(d) = open.as_mut() {
                        match &mut d.storage {
                            Storage::Ascii(s) | Storage::Base64(s) => s.push_str(&t.into_inner()),
                            Storage::Appended(_) => {}
                        }
                    }
                }
                Event::End(e) => match e.name().as_ref() {
                    "DataArray" => self.arrays.extend(open.take()),
                    "VTKFile" => closed = true,
                    "Points" | "PointData" | "FieldData" | "CellData" | "Cells" => {
                        section = Section::Other
                    }
                    _ => {}
                },
                Event::Eof => break,
                _ => {}
            }
        }
        if pieces != 1 {
            return Err(format!(
                "{pieces} pieces; one is read (merge the pieces first)"
            ));
        }
        Ok(closed)
    }

    /// The `VTKFile` element's settings.
    fn file_attributes(&mut self, a: &[(String, String)]) -> std::result::Result<(), String> {
        self.kind = get(a, "type").unwrap_or("").to_string();
        self.big_endian = get(a, "byte_order") == Some("BigEndian");
        self.word_size = match get(a, "header_type").unwrap_or("UInt32") {
            "UInt32" => 4,
            "UInt64" => 8,
            t => return Err(format!("header_type `{t}` is neither UInt32 nor UInt64")),
        };
        self.compressed = match get(a, "compressor") {
            None | Some("") => false,
            Some("vtkZLibDataCompressor") => true,
            Some(c) => {
                return Err(format!(
                    "compressor `{c}` is not read; save with zlib (vtkZLibDataCompressor) or uncompressed"
                ))
            }
        };
        Ok(())
    }

    /// A `Piece`'s size: `NumberOfPoints` (unstructured grid), or an `Extent` that must be the
    /// image's whole extent.
    fn piece_attributes(&mut self, a: &[(String, String)]) -> std::result::Result<(), String> {
        if let Some(image) = &self.image {
            let extent = get(a, "Extent").map(extent).transpose()?;
            if extent.is_some_and(|e| e != image.extent) {
                return Err("the piece's Extent is not the WholeExtent: one piece covering the image is read".into());
            }
            return Ok(());
        }
        let n = get(a, "NumberOfPoints").unwrap_or("0");
        self.points = n
            .trim()
            .parse()
            .map_err(|_| format!("NumberOfPoints = `{n}` is not a count"))?;
        Ok(())
    }

    /// The file's points.
    pub fn number_of_points(&self) -> usize {
        self.points
    }

    /// The points' coordinates, three per point.
    ///
    /// # Errors
    /// [`Error::Config`]: no `<Points>` array, or one that is not 3 components per point.
    pub fn points(&self) -> Result<Vec<f64>> {
        let d = self
            .arrays
            .iter()
            .find(|a| a.section == Section::Points)
            .ok_or_else(|| self.error("no <Points> array: not a VTK unstructured grid".into()))?;
        if d.components != 3 {
            return Err(self.error(format!(
                "the Points array has {} components, not 3",
                d.components
            )));
        }
        Ok(self.decode(d, Some(3 * self.points))?.values)
    }

    /// The image's cell data array `name`, or its only one if `name` is `None`.
    ///
    /// # Errors
    /// [`Error::Config`] naming the file: not an image, no such array (the ones there are
    /// listed), several arrays and no name; values that do not decode, or not a whole number
    /// of tuples per cell.
    pub fn cell_data(&self, name: Option<&str>) -> Result<VtuArray> {
        let image = self
            .image
            .as_ref()
            .ok_or_else(|| self.error("no <ImageData>: not a VTK image".into()))?;
        let arrays: Vec<&Declared> = self
            .arrays
            .iter()
            .filter(|a| a.section == Section::CellData)
            .collect();
        let names = || {
            let n: Vec<&str> = arrays.iter().map(|a| a.name.as_str()).collect();
            if n.is_empty() {
                "none".to_string()
            } else {
                n.join(", ")
            }
        };
        let d = match name {
            Some(name) => arrays.iter().find(|a| a.name == name).ok_or_else(|| {
                self.error(format!("no cell data array `{name}` (it has: {})", names()))
            })?,
            None if arrays.len() == 1 => &arrays[0],
            None => {
                return Err(self.error(format!(
                    "{} cell data arrays ({}): name the one to read (`array`)",
                    arrays.len(),
                    names()
                )))
            }
        };
        let values = image
            .cells()
            .iter()
            .try_fold(d.components, |a, &c| a.checked_mul(c))
            .ok_or_else(|| self.error(format!("extent {:?}: too many cells", image.extent)))?;
        self.decode(d, Some(values))
    }

    /// The point data array `name`, if the file has it.
    ///
    /// # Errors
    /// [`Error::Config`] naming the array: values that do not decode, or not `components` per
    /// point.
    pub fn point_data(&self, name: &str) -> Option<Result<VtuArray>> {
        let d = self
            .arrays
            .iter()
            .find(|a| a.section == Section::PointData && a.name == name)?;
        Some(self.decode(d, Some(d.components * self.points)))
    }

    /// Every field-data array whose name starts with `prefix`.
    ///
    /// # Errors
    /// As [`Vtu::point_data`].
    pub fn field_data(&self, prefix: &str) -> Result<Vec<VtuArray>> {
        self.arrays
            .iter()
            .filter(|a| a.section == Section::FieldData && a.name.starts_with(prefix))
            .map(|d| self.decode(d, d.tuples.map(|t| t * d.components)))
            .collect()
    }

    fn error(&self, message: String) -> Error {
        Error::Config {
            location: self.name.clone(),
            message,
        }
    }

    /// The values of `d`; `expected` values if known.
    fn decode(&self, d: &Declared, expected: Option<usize>) -> Result<VtuArray> {
        let label = if d.section == Section::Points {
            "Points".to_string()
        } else {
            d.name.clone()
        };
        let at = |m: String| Error::Config {
            location: format!("{}: array `{label}`", self.name),
            message: m,
        };
        let values = match &d.storage {
            Storage::Ascii(text) => ascii(text, d.scalar).map_err(at)?,
            Storage::Base64(text) => {
                let bytes = base64_segments(text.as_bytes()).map_err(at)?;
                self.binary(&bytes, d.scalar, expected).map_err(at)?
            }
            Storage::Appended(offset) => {
                let raw = self.appended_bytes(*offset).map_err(at)?;
                self.binary(&raw, d.scalar, expected).map_err(at)?
            }
        };
        if let Some(n) = expected.filter(|&n| n != values.len()) {
            return Err(at(format!(
                "{} values for {} tuples of {} component(s) (expected {n})",
                values.len(),
                n / d.components.max(1),
                d.components
            )));
        }
        Ok(VtuArray {
            name: d.name.clone(),
            components: d.components,
            integer: d.scalar.integer(),
            values,
        })
    }

    /// The bytes of the appended array at `offset` (decoded if the block is base64; to the
    /// next array's offset or the block's end).
    fn appended_bytes(
        &self,
        offset: usize,
    ) -> std::result::Result<std::borrow::Cow<'a, [u8]>, String> {
        let ap = self.appended.expect("checked in parse");
        let start = ap
            .start
            .checked_add(offset)
            .filter(|&s| s <= ap.end)
            .ok_or_else(|| format!("offset {offset} is past the end of the appended data"))?;
        if !ap.base64 {
            return Ok(std::borrow::Cow::Borrowed(&self.bytes[start..ap.end]));
        }
        let next = self
            .arrays
            .iter()
            .filter_map(|a| match a.storage {
                Storage::Appended(o) if o > offset => Some(o),
                _ => None,
            })
            .min()
            .map_or(ap.end, |o| (ap.start + o).min(ap.end));
        base64_segments(&self.bytes[start..next]).map(std::borrow::Cow::Owned)
    }

    /// The values of a binary array: VTK's header (one word, or the compression header) and
    /// the data.
    fn binary(
        &self,
        bytes: &[u8],
        scalar: Scalar,
        expected: Option<usize>,
    ) -> std::result::Result<Vec<f64>, String> {
        let data = if self.compressed {
            std::borrow::Cow::Owned(self.inflate(bytes, expected.map(|n| n * scalar.size()))?)
        } else {
            let size = self.word(bytes, 0)? as usize;
            let end = self
                .word_size
                .checked_add(size)
                .filter(|&e| e <= bytes.len());
            let end = end.ok_or_else(|| {
                format!(
                    "truncated: the header announces {size} bytes, {} follow",
                    bytes.len().saturating_sub(self.word_size)
                )
            })?;
            std::borrow::Cow::Borrowed(&bytes[self.word_size..end])
        };
        if data.len() % scalar.size() != 0 {
            return Err(format!(
                "{} bytes are not a whole number of {}-byte values",
                data.len(),
                scalar.size()
            ));
        }
        let big = self.big_endian;
        Ok(data
            .par_chunks(scalar.size())
            .map(|b| scalar.value(b, big))
            .collect())
    }

    /// Header word `k` of `bytes`.
    fn word(&self, bytes: &[u8], k: usize) -> std::result::Result<u64, String> {
        let w = self.word_size;
        let b = bytes
            .get(k * w..(k + 1) * w)
            .ok_or_else(|| "truncated: the array's header is cut off".to_string())?;
        let mut le = [0u8; 8];
        le[..w].copy_from_slice(b);
        if self.big_endian {
            le[..w].reverse();
        }
        Ok(u64::from_le_bytes(le))
    }

    /// The data of a zlib-compressed array: `[blocks, block size, last block size, compressed
    /// sizes...]`, then the blocks; `expected` bytes if known.
    fn inflate(
        &self,
        bytes: &[u8],
        expected: Option<usize>,
    ) -> std::result::Result<Vec<u8>, String> {
        let blocks = self.word(bytes, 0)? as usize;
        let (size, last) = (self.word(bytes, 1)? as usize, self.word(bytes, 2)? as usize);
        let header = blocks
            .checked_add(3)
            .and_then(|w| w.checked_mul(self.word_size))
            .filter(|&h| h <= bytes.len())
            .ok_or_else(|| format!("truncated: the header announces {blocks} compressed blocks"))?;
        let sizes: Vec<usize> = (0..blocks)
            .map(|k| self.word(bytes, 3 + k).map(|s| s as usize))
            .collect::<std::result::Result<_, _>>()?;
        let total: usize = sizes
            .iter()
            .try_fold(0usize, |t, &s| t.checked_add(s))
            .unwrap_or(usize::MAX);
        if total > bytes.len() - header {
            return Err(format!(
                "truncated: {total} compressed bytes announced, {} follow",
                bytes.len() - header
            ));
        }
        let last = if last == 0 { size } else { last };
        let length = match blocks {
            0 => 0,
            b => (b - 1)
                .checked_mul(size)
                .and_then(|l| l.checked_add(last))
                .unwrap_or(usize::MAX),
        };
        // zlib expands at most ~1032:1: a larger claim is corrupt, not data
        let bound = expected.unwrap_or(total.saturating_mul(1032).saturating_add(1 << 10));
        if length > bound || last > size {
            return Err(format!("the compression header announces {length} bytes ({blocks} blocks of {size}), the array holds {bound}"));
        }
        let mut starts = Vec::with_capacity(blocks);
        let mut at = header;
        for &s in &sizes {
            starts.push(at);
            at += s;
        }
        let pieces: Vec<Vec<u8>> = (0..blocks)
            .into_par_iter()
            .map(|k| {
                let want = if k + 1 == blocks { last } else { size };
                unzlib(&bytes[starts[k]..starts[k] + sizes[k]], want)
                    .map_err(|e| format!("compressed block {k}: {e}"))
            })
            .collect::<std::result::Result<_, _>>()?;
        Ok(pieces.concat())
    }
}

/// Inflates one zlib stream that must hold exactly `want` bytes.
fn unzlib(compressed: &[u8], want: usize) -> std::result::Result<Vec<u8>, String> {
    let mut d = flate2::Decompress::new(true);
    let mut out = Vec::with_capacity(want);
    let status = d
        .decompress_vec(compressed, &mut out, flate2::FlushDecompress::Finish)
        .map_err(|e| format!("not a zlib stream ({e})"))?;
    if out.len() != want || status != flate2::Status::StreamEnd {
        return Err(format!(
            "inflates to {}{} bytes, not {want}",
            out.len(),
            if status == flate2::Status::StreamEnd {
                ""
            } else {
                " or more"
            }
        ));
    }
    Ok(out)
}

/// The attributes of a start tag, unescaped.
fn attributes(e: &BytesStart) -> std::result::Result<Vec<(String, String)>, String> {
    e.attributes()
        .map(|a| {
            let a = a.map_err(|e| format!("malformed attribute: {e}"))?;
            let key = a.key.as_ref().to_string();
            let value = a
                .normalized_value(quick_xml::XmlVersion::Implicit1_0)
                .map_err(|e| format!("attribute `{key}`: {e}"))?
                .into_owned();
            Ok((key, value))
        })
        .collect()
}

fn get<'b>(a: &'b [(String, String)], key: &str) -> Option<&'b str> {
    a.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str())
}

/// A `DataArray` start tag's declaration.
fn declared(a: &[(String, String)], section: Section) -> std::result::Result<Declared, String> {
    let name = get(a, "Name").unwrap_or("").to_string();
    let label = if name.is_empty() {
        "(unnamed)".to_string()
    } else {
        name.clone()
    };
    let ty = get(a, "type").unwrap_or("");
    let scalar = Scalar::parse(ty)
        .ok_or_else(|| format!("array `{label}`: type `{ty}` is not a number type"))?;
    let count = |key: &str| -> std::result::Result<Option<usize>, String> {
        get(a, key)
            .map(|v| {
                v.trim()
                    .parse::<usize>()
                    .map_err(|_| format!("array `{label}`: {key} = `{v}` is not a count"))
            })
            .transpose()
    };
    let components = count("NumberOfComponents")?.unwrap_or(1);
    if components == 0 {
        return Err(format!("array `{label}`: NumberOfComponents = 0"));
    }
    let storage = match get(a, "format").unwrap_or("ascii") {
        "ascii" => Storage::Ascii(String::new()),
        "binary" => Storage::Base64(String::new()),
        "appended" => Storage::Appended(
            count("offset")?
                .ok_or_else(|| format!("array `{label}`: appended without an offset"))?,
        ),
        f => {
            return Err(format!(
                "array `{label}`: format `{f}` is not ascii, binary or appended"
            ))
        }
    };
    Ok(Declared {
        name,
        section,
        scalar,
        components,
        storage,
        tuples: count("NumberOfTuples")?,
    })
}

/// The appended data starting at the `<AppendedData` tag at `at`.
fn appended(bytes: &[u8], at: usize) -> std::result::Result<Appended, String> {
    let close = at + find(&bytes[at..], b">").ok_or("the <AppendedData> tag is not closed")?;
    let tag = String::from_utf8_lossy(&bytes[at..=close]);
    let base64 = if tag.contains("\"base64\"") || tag.contains("'base64'") {
        true
    } else if tag.contains("\"raw\"") || tag.contains("'raw'") {
        false
    } else {
        return Err("<AppendedData> has no encoding=\"raw\" or \"base64\"".into());
    };
    let underscore =
        close + find(&bytes[close..], b"_").ok_or("the appended data has no `_` marker")?;
    let start = underscore + 1;
    // raw bytes may contain anything: the block ends at the last closing tag
    let end = start
        + rfind(&bytes[start..], b"</AppendedData>")
            .ok_or("truncated: the file ends inside its appended data (no </AppendedData>)")?;
    Ok(Appended { start, end, base64 })
}

fn find(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).position(|w| w == needle)
}

fn rfind(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).rposition(|w| w == needle)
}

/// Whitespace-separated numbers; a `Float32` array's as the `f32` they denote (as VTK reads
/// them), so that its text and binary forms read the same.
fn ascii(text: &str, scalar: Scalar) -> std::result::Result<Vec<f64>, String> {
    let number = |t: &str| match scalar {
        Scalar::F32 => t.parse::<f32>().map(f64::from).ok(),
        _ => t.parse::<f64>().ok(),
    };
    text.split_ascii_whitespace()
        .map(|t| number(t).ok_or_else(|| format!("`{t}` is not a number")))
        .collect()
}

/// Base64 that may be several padded pieces one after the other (VTK encodes an array's
/// header and its data separately; meshio, uncompressed, encodes them together).
fn base64_segments(text: &[u8]) -> std::result::Result<Vec<u8>, String> {
    use base64::Engine;
    let clean: Vec<u8> = text
        .iter()
        .copied()
        .filter(|b| !b.is_ascii_whitespace())
        .collect();
    let mut out = Vec::with_capacity(clean.len() / 4 * 3);
    let mut rest = &clean[..];
    while !rest.is_empty() {
        // a piece ends after its padding; without padding, at the end
        let end = match rest.iter().position(|&b| b == b'=') {
            Some(p) => p + rest[p..].iter().take_while(|&&b| b == b'=').count(),
            None => rest.len(),
        };
        base64::engine::general_purpose::STANDARD
            .decode_vec(&rest[..end], &mut out)
            .map_err(|e| format!("not base64 ({e})"))?;
        rest = &rest[end..];
    }
    Ok(out)
}

/// Reads the points (and `volume`, `kind`, `boundary`, `normal` point data) of a `.vtu` file
/// in any encoding it may have, and returns them as the CSV text of a point file, so both
/// formats share one validation (the rows are the file's points).
///
/// # Errors
/// [`Error::Config`] naming the file (and the array): see [`Vtu::parse`] and [`Vtu::points`].
pub fn vtu_points_as_csv(bytes: &[u8], name: &str, dimension: usize) -> Result<String> {
    let vtu = Vtu::parse(bytes, name)?;
    let coords = vtu.points()?;
    let n = vtu.number_of_points();
    let mut columns: Vec<(String, Vec<String>)> = Vec::new();
    for field in ["volume", "kind", "boundary", "normal"] {
        let Some(array) = vtu.point_data(field) else {
            continue;
        };
        let array = array?;
        // kinds, part indices and whole volumes as integers (a reader may store them as floats)
        let text = |v: f64| match v.fract() == 0.0 && v.abs() < 1e15 {
            true => format!("{}", v as i64),
            false => format!("{v:e}"),
        };
        match field {
            "normal" => {
                let c = array.components;
                for (k, column) in ["normal_x", "normal_y", "normal_z"]
                    .into_iter()
                    .enumerate()
                    .take(c)
                {
                    columns.push((
                        column.into(),
                        (0..n).map(|i| text(array.values[i * c + k])).collect(),
                    ));
                }
            }
            _ if array.components != 1 => {
                return Err(vtu.error(format!(
                    "point data `{field}` has {} components, not 1",
                    array.components
                )));
            }
            "boundary" => {
                let names = vtu.field_data("boundary:")?;
                columns.push((field.into(), part_names(&array.values, &names)));
            }
            _ => columns.push((
                field.into(),
                array.values.iter().map(|&v| text(v)).collect(),
            )),
        }
    }
    let axes = ["x", "y", "z"];
    let mut header: Vec<&str> = axes[..dimension].to_vec();
    header.extend(columns.iter().map(|c| c.0.as_str()));
    let mut out = header.join(",");
    out.push('\n');
    for i in 0..n {
        for k in 0..dimension {
            let _ = write!(
                out,
                "{}{:e}",
                if k == 0 { "" } else { "," },
                coords[3 * i + k]
            );
        }
        for c in &columns {
            out.push(',');
            out.push_str(&c.1[i]);
        }
        out.push('\n');
    }
    Ok(out)
}

/// The `boundary` point data as part names: index `k` becomes the name of the field-data
/// array `boundary:<name>` holding `k` (as the writer stores them), else stays the index.
fn part_names(indices: &[f64], names: &[VtuArray]) -> Vec<String> {
    indices
        .iter()
        .map(|&k| {
            names.iter().find(|a| a.values.first() == Some(&k)).map_or(
                format!("{}", k as i64),
                |a| {
                    let name = &a.name["boundary:".len()..];
                    format!("\"{}\"", name.replace('"', "\"\""))
                },
            )
        })
        .collect()
}
