//! `anisph grid CASE.toml --cells N --out FILE.npy|.vti`: the case's tensor field sampled at
//! the centres of a grid of cells over its domain box and written as a grid file — the format
//! `tensor = { grid = "..." }` reads (a seeded lognormal medium made once and shipped, a
//! formula medium to look at in ParaView).

use anisph::io::grid::{sample_grid, write_grid};
use anisph::io::{Case, InDimension};
use anisph::problem::grid::CellLayout;
use anyhow::{Context, Result};
use std::path::PathBuf;

/// Arguments of `anisph grid`.
#[derive(clap::Args)]
pub struct GridArgs {
    /// The case file (TOML) whose tensor is written.
    case: PathBuf,
    /// Cells per axis: one number for every axis, or one per axis (`64,16`).
    #[arg(long, value_delimiter = ',', required = true)]
    cells: Vec<usize>,
    /// The file to write: `.npy` (shape (nx, ny[, nz], c)) or `.vti` (VTK image data).
    #[arg(long)]
    out: PathBuf,
    /// The values per cell: symmetric (default; VTK's order xx, yy[, zz], xy[, yz, xz]),
    /// diagonal, scalar or full.
    #[arg(long, default_value = "symmetric")]
    layout: CellLayout,
}

struct Write<'a> {
    args: &'a GridArgs,
}

impl InDimension for Write<'_> {
    type Output = anisph::Result<usize>;
    fn run<const D: usize>(self, setup: anisph::analysis::Setup<D>) -> anisph::Result<usize> {
        let cells: [usize; D] = std::array::from_fn(|k| {
            self.args.cells[if self.args.cells.len() == 1 { 0 } else { k }]
        });
        let grid = sample_grid(
            &setup.problem.mobility,
            cells,
            setup.domain.min,
            setup.domain.max,
            self.args.layout,
        )?;
        write_grid(&self.args.out, &grid, "tensor")?;
        Ok(cells.iter().product())
    }
}

/// Runs `anisph grid`.
///
/// # Errors
/// A bad case, cell counts or layout (exit 2), or a file that cannot be written.
pub fn run(args: &GridArgs) -> Result<()> {
    let case = Case::from_path(&args.case)?;
    let d = case.dimension;
    if !(args.cells.len() == 1 || args.cells.len() == d) || args.cells.contains(&0) {
        anyhow::bail!(anisph::Error::parameter(
            "--cells",
            format!(
                "needs one positive count, or {d} (one per axis), got {:?}",
                args.cells
            )
        ));
    }
    let cells = case
        .in_dimension(Write { args })?
        .with_context(|| format!("writing {}", args.out.display()))?;
    println!(
        "wrote {} ({cells} cells, {} layout: the tensor of {})",
        args.out.display(),
        args.layout.name(),
        case.tensor_label()
    );
    Ok(())
}
