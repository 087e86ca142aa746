//! SPH schemes: two-point spherical parts and the two-step deviatoric part.

mod brookshaw;
mod cleary_monaghan;
mod deviatoric;
mod lv_spherical;
mod lv_tensor;
mod schwaiger;

pub use brookshaw::Brookshaw;
pub use cleary_monaghan::ClearyMonaghan;
pub use deviatoric::TwoStepDeviatoric;
pub use lv_spherical::LvSpherical;
pub use lv_tensor::{LvTensor, RowNormalisation, TensorNormalisation};
pub use schwaiger::Schwaiger;

use super::StencilRow;

/// Adds a two-point row $\sum_J a_{IJ}(p_J - p_I)$ given the coefficients in row order.
#[inline]
pub(crate) fn add_two_point(
    i: usize,
    neighbours: &[u32],
    a: impl Iterator<Item = f64>,
    row: &mut StencilRow,
) {
    let mut diag = 0.0;
    let mut placed = false;
    for (&j, a_ij) in neighbours.iter().zip(a) {
        if !placed && j as usize > i {
            // touch the diagonal in column order, so the row needs no sort
            row.add(i, 0.0);
            placed = true;
        }
        row.add(j as usize, a_ij);
        diag += a_ij;
    }
    row.add(i, -diag);
}
