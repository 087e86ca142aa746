//! `tensor = { grid = "perm.npy", ... }`: the grid is read and checked when the case is, its
//! cells become tensors when the case is set up in its dimension.

use super::sections::{rotation, Parsing};
use super::spec::GridSpec;
use crate::error::Result;
use crate::io::grid::CellGrid;
use crate::problem::grid::{CellLayout, CellRotation, CellValues, GridSampling, GridTensor};
use std::path::Path;
use std::sync::Arc;

/// A grid tensor as the case gives it.
#[derive(Clone, Debug)]
pub(super) struct GridInput {
    data: Arc<CellGrid>,
    layout: CellLayout,
    sampling: GridSampling,
    rotation: Option<Vec<Vec<f64>>>,
    /// A grid of per-cell orientations (same cells).
    orientation: Option<Arc<CellGrid>>,
    min: Vec<f64>,
    max: Vec<f64>,
}

/// Reads `spec`'s file (relative to `base`) for the domain box `min`–`max`.
///
/// # Errors
/// [`crate::Error::Config`] at `problem.tensor` or naming the file: a file that cannot be
/// read, a number of values per cell that is no layout, a box that does not cover the domain,
/// keys that do not go with the file's kind.
pub(super) fn read(
    at: &Parsing,
    spec: &GridSpec,
    base: &Path,
    domain: (&[f64], &[f64]),
) -> Result<GridInput> {
    let d = at.d;
    let key = "problem.tensor";
    let sampling = match spec.sample.as_deref() {
        None | Some("cell") => GridSampling::Cell,
        Some("linear") => GridSampling::Linear,
        Some(other) => {
            return Err(at.error("problem.tensor.sample", format!("`{other}`: cell (each particle takes its cell's tensor) or linear (interpolated between cell centres)")))
        }
    };
    let data = crate::io::grid::read_grid(&base.join(&spec.grid), d, spec.array.as_deref())?;
    let layout = CellLayout::from_components(d, data.components).ok_or_else(|| {
        at.error(
            key,
            format!(
                "{}: {} values per cell: a {d}D grid holds 1 (scalar){}",
                data.name,
                data.components,
                match d {
                    1 => String::new(),
                    _ => format!(
                        ", {d} (diagonal), {} (symmetric) or {} (full)",
                        d * (d + 1) / 2,
                        d * d
                    ),
                }
            ),
        )
    })?;
    let (min, max) = match (&data.bounds, &spec.min, &spec.max) {
        (Some(_), Some(_), _) | (Some(_), _, Some(_)) => {
            return Err(at.error(key, format!("{}: a .vti places its grid itself (Origin, Spacing); `min` and `max` are for a .npy", data.name)))
        }
        (Some((lo, hi)), None, None) => (lo.clone(), hi.clone()),
        (None, lo, hi) => (
            lo.clone().unwrap_or_else(|| domain.0.to_vec()),
            hi.clone().unwrap_or_else(|| domain.1.to_vec()),
        ),
    };
    if min.len() != d
        || max.len() != d
        || (0..d).any(|k| min[k].partial_cmp(&max[k]) != Some(std::cmp::Ordering::Less))
    {
        return Err(at.error(
            key,
            format!("the grid's box {min:?} to {max:?} needs {d} coordinates each, min below max"),
        ));
    }
    if let Some(k) = (0..d).find(|&k| {
        let tol = 1e-9 * (max[k] - min[k]);
        min[k] > domain.0[k] + tol || max[k] < domain.1[k] - tol
    }) {
        return Err(at.error(key, format!(
            "{}: the grid spans {} in [{}, {}], the domain [{}, {}]: the grid must cover the domain",
            data.name, ["x", "y", "z"][k], min[k], max[k], domain.0[k], domain.1[k]
        )));
    }
    let rotation = (spec.angle.is_some() || spec.angles.is_some())
        .then(|| rotation(d, spec.angle, spec.angles.as_deref()))
        .transpose()
        .map_err(|m| at.error(key, m))?;
    let orientation = match &spec.orientation {
        None => None,
        Some(file) => Some(Arc::new(read_orientation(
            at, spec, &data, layout, base, file,
        )?)),
    };
    Ok(GridInput {
        data: Arc::new(data),
        layout,
        sampling,
        rotation,
        orientation,
        min,
        max,
    })
}

/// Reads `spec.orientation` (relative to `base`) for the tensor grid `data`.
///
/// # Errors
/// [`crate::Error::Config`]: `angle(s)` given too, a scalar or 1D medium (an orientation
/// changes neither), a file that cannot be read, another number of cells or another box than
/// the tensor grid's, or the wrong number of values per cell (1 in 2D, 2 in 3D).
fn read_orientation(
    at: &Parsing,
    spec: &GridSpec,
    data: &CellGrid,
    layout: CellLayout,
    base: &Path,
    file: &str,
) -> Result<CellGrid> {
    let (d, key) = (at.d, "problem.tensor.orientation");
    if spec.angle.is_some() || spec.angles.is_some() {
        return Err(at.error(
            key,
            "`orientation` turns each cell and `angle(s)` every cell: give one of them",
        ));
    }
    if d == 1 || layout == CellLayout::Scalar {
        return Err(at.error(key, format!("{}: a scalar permeability is the same in every direction, an orientation does not change it; give the diagonal (k_x, k_y[, k_z]) or a tensor per cell", data.name)));
    }
    let grid = crate::io::grid::read_grid(&base.join(file), d, spec.orientation_array.as_deref())?;
    let wanted = d - 1;
    if grid.components != wanted {
        return Err(at.error(
            key,
            format!(
                "{}: {} values per cell: a {d}D orientation holds {}",
                grid.name,
                grid.components,
                if d == 2 {
                    "1 (the angle in degrees)"
                } else {
                    "2 (dip and azimuth in degrees)"
                }
            ),
        ));
    }
    if grid.cells != data.cells {
        return Err(at.error(
            key,
            format!(
            "{}: {:?} cells, the tensor grid {} has {:?}: an orientation needs the tensor's cells",
            grid.name, grid.cells, data.name, data.cells
        ),
        ));
    }
    if let (Some(b), Some(t)) = (&grid.bounds, &data.bounds) {
        let off = |u: &[f64], v: &[f64]| {
            u.iter()
                .zip(v)
                .any(|(a, b)| (a - b).abs() > 1e-9 * (1.0 + a.abs()))
        };
        if off(&b.0, &t.0) || off(&b.1, &t.1) {
            return Err(at.error(
                key,
                format!(
                    "{}: the grid's box {:?} to {:?} is not the tensor grid's {:?} to {:?}",
                    grid.name, b.0, b.1, t.0, t.1
                ),
            ));
        }
    }
    Ok(grid)
}

impl GridInput {
    /// The field in dimension `D`.
    ///
    /// # Errors
    /// [`crate::Error::Config`] naming the file and the cell whose tensor is not finite,
    /// symmetric and positive definite.
    pub(super) fn field<const D: usize>(&self) -> Result<GridTensor<D>> {
        let data = CellValues {
            name: self.data.name.clone(),
            cells: std::array::from_fn(|k| self.data.cells[k]),
            min: std::array::from_fn(|k| self.min[k]),
            max: std::array::from_fn(|k| self.max[k]),
            layout: self.layout,
            values: self.data.values.clone(),
        };
        let rotation = match (&self.rotation, &self.orientation) {
            (Some(r), _) => Some(CellRotation::Uniform(std::array::from_fn(|i| {
                std::array::from_fn(|j| r[i][j])
            }))),
            (None, Some(o)) => Some(CellRotation::PerCell(self.orientations(o)?)),
            (None, None) => None,
        };
        GridTensor::new(data, self.sampling, rotation)
    }

    /// Each cell's rotation from the orientation grid `o`.
    ///
    /// # Errors
    /// [`crate::Error::Config`] naming the file and the cell whose values are no orientation.
    fn orientations<const D: usize>(&self, o: &CellGrid) -> Result<Vec<[[f64; D]; D]>> {
        let cells: [usize; D] = std::array::from_fn(|k| o.cells[k]);
        (o.values.chunks_exact(o.components).enumerate())
            .map(|(c, v)| {
                crate::problem::grid::orientation::<D>(v).map_err(|m| crate::Error::Config {
                    location: o.name.clone(),
                    message: format!(
                        "cell {:?}: {m}",
                        crate::problem::grid::cell_index(c, &cells)
                    ),
                })
            })
            .collect()
    }

    /// E.g. `grid perm.npy (60 x 220 cells, diagonal, cell)`.
    pub(super) fn label(&self) -> String {
        let cells: Vec<String> = self.data.cells.iter().map(ToString::to_string).collect();
        format!(
            "grid {} ({} cells, {}, {}{})",
            self.data.name,
            cells.join(" x "),
            self.layout.name(),
            match self.sampling {
                GridSampling::Cell => "cell values",
                GridSampling::Linear => "linear interpolation",
            },
            if self.orientation.is_some() {
                ", oriented per cell"
            } else if self.rotation.is_some() {
                ", rotated"
            } else {
                ""
            }
        )
    }
}
