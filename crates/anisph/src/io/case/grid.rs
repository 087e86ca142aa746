//! `tensor = { grid = "perm.npy", ... }`: the grid is read and checked when the case is, its
//! cells become tensors when the case is set up in its dimension.

use super::sections::{rotation, Parsing};
use super::spec::GridSpec;
use crate::error::Result;
use crate::io::grid::CellGrid;
use crate::problem::grid::{CellLayout, CellValues, GridSampling, GridTensor};
use std::path::Path;
use std::sync::Arc;

/// A grid tensor as the case gives it.
#[derive(Clone, Debug)]
pub(super) struct GridInput {
    data: Arc<CellGrid>,
    layout: CellLayout,
    sampling: GridSampling,
    rotation: Option<Vec<Vec<f64>>>,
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
    Ok(GridInput {
        data: Arc::new(data),
        layout,
        sampling,
        rotation,
        min,
        max,
    })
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
        let rotation = self
            .rotation
            .as_ref()
            .map(|r| std::array::from_fn(|i| std::array::from_fn(|j| r[i][j])));
        GridTensor::new(data, self.sampling, rotation)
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
            if self.rotation.is_some() {
                ", rotated"
            } else {
                ""
            }
        )
    }
}
