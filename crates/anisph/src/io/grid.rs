//! Grids of cell data in files: NumPy `.npy` (read with `npyz`) and VTK image data `.vti`
//! (cell data in any encoding [`super::vtk::Vtu`] reads), and both written.
//!
//! Axes: a `.npy` array of shape `(nx, ny[, nz][, c])` holds cell `[i, j, k]` at index
//! `[i, j, k]` — the first axis is $x$ (C or Fortran order alike: the file says which), the
//! optional last axis the `c` values of each cell. In a `.vti` the cells run $x$ fastest, as
//! VTK stores them, over the box its `Origin`, `Spacing` and `WholeExtent` give. In memory
//! ([`CellGrid`]) the cells run $x$ fastest.

use crate::error::{Error, Result};
use std::path::Path;

/// Cell values read from a file.
#[derive(Clone, Debug, PartialEq)]
pub struct CellGrid {
    /// The file, for messages.
    pub name: String,
    /// Cells per axis ($D$ entries).
    pub cells: Vec<usize>,
    /// Values per cell.
    pub components: usize,
    /// The values, cell by cell ($x$ fastest), `components` each.
    pub values: Vec<f64>,
    /// The box the file places the grid in (a `.vti`'s; a `.npy` has none).
    pub bounds: Option<(Vec<f64>, Vec<f64>)>,
}

/// Reads the grid of a `.npy` or `.vti` file for a `dimension`-D domain; `array` names the
/// `.vti` cell array (default: its only one).
///
/// # Errors
/// [`Error::Io`] if the file cannot be read; [`Error::Config`] naming the file for any other
/// extension, a shape that does not fit the dimension, an unsupported dtype, a malformed file.
pub fn read_grid(path: &Path, dimension: usize, array: Option<&str>) -> Result<CellGrid> {
    let bytes = std::fs::read(path).map_err(|cause| Error::io(path, cause))?;
    let name = path.display().to_string();
    match path.extension().and_then(|e| e.to_str()) {
        Some("npy") => {
            if array.is_some() {
                return Err(bad(
                    &name,
                    "`array` names a .vti cell array; a .npy holds one",
                ));
            }
            read_npy(&bytes, &name, dimension)
        }
        Some("vti") => read_vti(&bytes, &name, dimension, array),
        _ => Err(bad(&name, "a grid is read from .npy or .vti")),
    }
}

fn bad(name: &str, message: impl Into<String>) -> Error {
    Error::Config {
        location: name.to_string(),
        message: message.into(),
    }
}

/// A `.npy` array of shape `(nx, ...)`: floats (`f8`, `f4`) or integers.
fn read_npy(bytes: &[u8], name: &str, d: usize) -> Result<CellGrid> {
    let open =
        || npyz::NpyFile::new(bytes).map_err(|e| bad(name, format!("not a NumPy .npy file: {e}")));
    let header = open()?;
    let shape: Vec<usize> = header.shape().iter().map(|&s| s as usize).collect();
    let strides: Vec<usize> = header.strides().iter().map(|&s| s as usize).collect();
    let dtype = header.dtype().descr();
    let cells = shape.get(..d).filter(|c| c.iter().all(|&n| n > 0));
    let (cells, components) = match (cells, shape.len() - d.min(shape.len())) {
        (Some(c), 0) => (c.to_vec(), 1),
        (Some(c), 1) if shape[d] > 0 => (c.to_vec(), shape[d]),
        _ => {
            return Err(bad(
                name,
                format!(
                    "shape {shape:?} does not fit a {d}D grid: expected (nx{}) or (nx{}, c), c values per cell",
                    ", ny, nz".get(..4 * (d - 1)).unwrap_or(""),
                    ", ny, nz".get(..4 * (d - 1)).unwrap_or("")
                ),
            ))
        }
    };
    let read = |e: std::io::Error| bad(name, format!("reading its {dtype} values: {e}"));
    let stored: Vec<f64> = if let Ok(r) = open()?.data::<f64>() {
        r.collect::<std::io::Result<_>>().map_err(read)?
    } else if let Ok(r) = open()?.data::<f32>() {
        r.map(|v| v.map(f64::from))
            .collect::<std::io::Result<_>>()
            .map_err(read)?
    } else if let Ok(r) = open()?.data::<i64>() {
        r.map(|v| v.map(|v| v as f64))
            .collect::<std::io::Result<_>>()
            .map_err(read)?
    } else if let Ok(r) = open()?.data::<i32>() {
        r.map(|v| v.map(f64::from))
            .collect::<std::io::Result<_>>()
            .map_err(read)?
    } else {
        return Err(bad(
            name,
            format!("dtype {dtype}: a grid holds floats (f8, f4) or integers (i8, i4)"),
        ));
    };
    // from the file's layout (its strides) to cells x fastest, components innermost
    let count: usize = cells.iter().product();
    let mut values = vec![0.0; count * components];
    for (cell, chunk) in values.chunks_exact_mut(components).enumerate() {
        let mut rest = cell;
        let mut at = 0;
        for (k, &n) in cells.iter().enumerate() {
            at += (rest % n) * strides[k];
            rest /= n;
        }
        for (c, v) in chunk.iter_mut().enumerate() {
            *v = stored[at + c * strides.get(d).copied().unwrap_or(0)];
        }
    }
    Ok(CellGrid {
        name: name.to_string(),
        cells,
        components,
        values,
        bounds: None,
    })
}

/// A `.vti`'s cell data array, over the box of its image.
fn read_vti(bytes: &[u8], name: &str, d: usize, array: Option<&str>) -> Result<CellGrid> {
    let vti = super::vtk::Vtu::parse_image(bytes, name)?;
    let image = vti
        .image()
        .ok_or_else(|| bad(name, "no <ImageData> element: not a VTK image"))?
        .clone();
    let all = image.cells();
    if let Some(k) = (d..3).find(|&k| all[k] != 1) {
        return Err(bad(
            name,
            format!(
                "the image has {} cells along {}: a {d}D grid has one layer there",
                all[k],
                ["x", "y", "z"][k]
            ),
        ));
    }
    let a = vti.cell_data(array)?;
    let (lo, hi): (Vec<f64>, Vec<f64>) = (0..d).map(|k| image.bounds(k)).unzip();
    Ok(CellGrid {
        name: name.to_string(),
        cells: all[..d].to_vec(),
        components: a.components,
        values: a.values,
        bounds: Some((lo, hi)),
    })
}

/// The tensors of `field` at the centres of `cells` over `min`–`max`, each as `layout`
/// values (the inverse of reading a grid with cell sampling).
///
/// # Errors
/// The field cannot be evaluated off the particles (per-particle tensors), a tensor is not
/// SPD at a centre, or `layout` cannot hold it ([`Error::InvalidParameter`] naming the cell).
pub fn sample_grid<const D: usize>(
    field: &crate::problem::TensorField<D>,
    cells: [usize; D],
    min: [f64; D],
    max: [f64; D],
    layout: crate::problem::grid::CellLayout,
) -> Result<CellGrid> {
    if matches!(field, crate::problem::TensorField::Values(_)) {
        return Err(Error::parameter(
            "tensor",
            "per-particle tensors have no values between the particles to put on a grid",
        ));
    }
    let count: usize = cells.iter().product();
    let centres: Vec<[f64; D]> = (0..count)
        .map(|c| {
            let index = crate::problem::grid::cell_index(c, &cells);
            std::array::from_fn(|k| {
                min[k] + (index[k] as f64 + 0.5) * (max[k] - min[k]) / cells[k] as f64
            })
        })
        .collect();
    let mut values = Vec::with_capacity(count * D * D);
    for (c, t) in field.sample(&centres)?.iter().enumerate() {
        let v = layout.values(t.matrix()).map_err(|m| {
            Error::parameter("--layout", format!("cell {c} at {:?}: {m}", centres[c]))
        })?;
        values.extend(v);
    }
    Ok(CellGrid {
        name: String::new(),
        cells: cells.to_vec(),
        components: values.len() / count,
        values,
        bounds: Some((min.to_vec(), max.to_vec())),
    })
}

/// Writes `grid` as a `.npy` (shape `(nx, ny[, nz], c)`, `f8`, C order: the box is not
/// stored) or a `.vti` (cell array `name` over the grid's box, appended raw binary), by the
/// path's extension.
///
/// # Errors
/// [`Error::Config`] for another extension, or a `.vti` of a grid without a box;
/// [`Error::Io`] if the file cannot be written.
pub fn write_grid(path: &Path, grid: &CellGrid, name: &str) -> Result<()> {
    let file = path.display().to_string();
    let bytes = match (path.extension().and_then(|e| e.to_str()), &grid.bounds) {
        (Some("npy"), _) => npy_bytes(grid),
        (Some("vti"), Some((min, max))) => vti_bytes(grid, min, max, name),
        (Some("vti"), None) => return Err(bad(&file, "a .vti needs the grid's box")),
        _ => return Err(bad(&file, "a grid is written as .npy or .vti")),
    };
    super::write_atomic(path, &bytes)
}

fn npy_bytes(grid: &CellGrid) -> Vec<u8> {
    use npyz::WriterBuilder;
    let d = grid.cells.len();
    let mut shape: Vec<u64> = grid.cells.iter().map(|&n| n as u64).collect();
    shape.push(grid.components as u64);
    // C order: the last index fastest, so the cells in x-slowest order, components innermost
    let count: usize = grid.cells.iter().product();
    let mut out = Vec::new();
    let mut w = npyz::WriteOptions::new()
        .default_dtype()
        .shape(&shape)
        .writer(&mut out)
        .begin_nd()
        .expect("writing to memory");
    for c_order in 0..count {
        let (mut rest, mut cell) = (c_order, 0);
        for k in (0..d).rev() {
            cell += (rest % grid.cells[k]) * grid.cells[..k].iter().product::<usize>();
            rest /= grid.cells[k];
        }
        let v = &grid.values[cell * grid.components..(cell + 1) * grid.components];
        w.extend(v.iter().copied()).expect("writing to memory");
    }
    w.finish().expect("writing to memory");
    out
}

fn vti_bytes(grid: &CellGrid, min: &[f64], max: &[f64], name: &str) -> Vec<u8> {
    let d = grid.cells.len();
    let (mut extent, mut origin, mut spacing) = (String::new(), String::new(), String::new());
    for k in 0..3 {
        let (n, lo, step) = match k < d {
            true => (
                grid.cells[k],
                min[k],
                (max[k] - min[k]) / grid.cells[k] as f64,
            ),
            false => (0, 0.0, 1.0),
        };
        extent.push_str(&format!("0 {n} "));
        origin.push_str(&format!("{lo:e} "));
        spacing.push_str(&format!("{step:e} "));
    }
    let name = quick_xml::escape::escape(name);
    let mut out = format!(
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"ImageData\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n  <ImageData WholeExtent=\"{0}\" Origin=\"{1}\" Spacing=\"{2}\">\n    <Piece Extent=\"{0}\">\n      <CellData>\n        <DataArray type=\"Float64\" Name=\"{name}\" NumberOfComponents=\"{3}\" format=\"appended\" offset=\"0\"/>\n      </CellData>\n    </Piece>\n  </ImageData>\n  <AppendedData encoding=\"raw\">\n   _",
        extent.trim_end(),
        origin.trim_end(),
        spacing.trim_end(),
        grid.components
    )
    .into_bytes();
    out.extend_from_slice(&((grid.values.len() * 8) as u64).to_le_bytes());
    for v in &grid.values {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out.extend_from_slice(b"\n  </AppendedData>\n</VTKFile>\n");
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid() -> CellGrid {
        // 3 x 2 cells, 2 values each: value = 10 * cell + component
        CellGrid {
            name: "g".into(),
            cells: vec![3, 2],
            components: 2,
            values: (0..6)
                .flat_map(|c| [10.0 * c as f64, 10.0 * c as f64 + 1.0])
                .collect(),
            bounds: None,
        }
    }

    #[test]
    fn npy_and_vti_round_trip_with_x_first() {
        let dir = std::env::temp_dir().join(format!("anisph-grid-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let g = CellGrid {
            bounds: Some((vec![0.0, -1.0], vec![3.0, 1.0])),
            ..grid()
        };
        for ext in ["npy", "vti"] {
            let p = dir.join(format!("g.{ext}"));
            write_grid(&p, &g, "k").unwrap();
            let back = read_grid(&p, 2, None).unwrap();
            assert_eq!((back.cells, back.components), (g.cells.clone(), 2));
            assert_eq!(back.values, g.values, "{ext}");
            let bounds = (ext == "vti").then(|| (vec![0.0, -1.0], vec![3.0, 1.0]));
            assert_eq!(back.bounds, bounds);
        }
        // numpy's C order: cell [i, j] at index [i, j]; the bytes of np.arange(6.).reshape(3, 2)
        let npy = npy_bytes(&CellGrid {
            components: 1,
            values: vec![0.0, 2.0, 4.0, 1.0, 3.0, 5.0],
            ..grid()
        });
        let back = read_npy(&npy, "a.npy", 2).unwrap();
        let file = npyz::NpyFile::new(&npy[..]).unwrap();
        assert_eq!(file.shape(), &[3, 2, 1]);
        assert_eq!(
            file.into_vec::<f64>().unwrap(),
            vec![0.0, 1.0, 2.0, 3.0, 4.0, 5.0]
        );
        assert_eq!(back.values, vec![0.0, 2.0, 4.0, 1.0, 3.0, 5.0]);
        let e = read_npy(&npy, "a.npy", 1).unwrap_err().to_string();
        assert!(
            e.contains("a.npy: shape [3, 2, 1] does not fit a 1D grid"),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// A 3D lognormal medium with a rotated anisotropic base, written on a 4 x 3 x 2 grid as
    /// `.npy` and `.vti` and read back: each cell centre gets the field's tensor there, bit
    /// for bit (the writer is the test of the reader, the axes and the symmetric order).
    #[test]
    fn a_written_lognormal_medium_reads_back_exactly_at_the_cell_centres() {
        use crate::geometry::SymTensor;
        use crate::problem::grid::{CellLayout, CellValues, GridSampling, GridTensor};
        use crate::problem::random::{LognormalField, LognormalParams};
        use crate::problem::TensorField;
        let base = [[2.0, 0.3, -0.2], [0.3, 1.0, 0.1], [-0.2, 0.1, 0.5]];
        let field = TensorField::Lognormal {
            base: Box::new(TensorField::Constant(
                SymTensor::new(base, 0, &[0.0; 3]).unwrap(),
            )),
            factor: Box::new(
                LognormalField::new(LognormalParams {
                    mean: 0.0,
                    variance: 1.0,
                    correlation_length: [0.3, 0.2, 0.1],
                    modes: 200,
                    seed: 3,
                })
                .unwrap(),
            ),
        };
        let (min, max) = ([0.0, -1.0, 0.0], [2.0, 1.0, 0.5]);
        let written = sample_grid(&field, [4, 3, 2], min, max, CellLayout::Symmetric).unwrap();
        let dir = std::env::temp_dir().join(format!("anisph-grid3-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for ext in ["npy", "vti"] {
            let p = dir.join(format!("m.{ext}"));
            write_grid(&p, &written, "tensor").unwrap();
            let back = read_grid(&p, 3, None).unwrap();
            let grid = GridTensor::new(
                CellValues {
                    name: ext.into(),
                    cells: [4, 3, 2],
                    min,
                    max,
                    layout: CellLayout::from_components(3, back.components).unwrap(),
                    values: back.values,
                },
                GridSampling::Cell,
                None,
            )
            .unwrap();
            let centre = |i: usize, j: usize, k: usize| {
                [
                    0.25 + 0.5 * i as f64,
                    -1.0 + (2.0 * j as f64 + 1.0) / 3.0,
                    0.125 + 0.25 * k as f64,
                ]
            };
            let centres: Vec<[f64; 3]> = (0..2)
                .flat_map(|k| (0..3).flat_map(move |j| (0..4).map(move |i| centre(i, j, k))))
                .collect();
            for (c, t) in centres.iter().zip(field.sample(&centres).unwrap()) {
                assert_eq!(grid.at(c), *t.matrix(), "{ext} at {c:?}");
            }
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
