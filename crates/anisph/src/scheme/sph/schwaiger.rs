//! Schwaiger's corrected SPH Laplacian (self-consistent form of docs/method.md §4.3).
//!
//! $$\langle\nabla\cdot(m\nabla p)\rangle_I = \tau_I\Big[\sum_J V_J (m_I + m_J) F^*_{IJ}(p_J - p_I) -
//! m_I N^*_I\cdot\langle\nabla p\rangle^*_I\Big],$$
//!
//! with the corrected moments of docs/method.md §3. Exact for linear $p$ on any cloud, for quadratics
//! where $\Gamma^*_I \propto I$. The boundary term has either sign: not a guaranteed M-matrix.
//!
//! # References
//! H. F. Schwaiger, Int. J. Numer. Meth. Engng 75 (2008) 647–671.

use super::add_two_point;
use crate::geometry::dot;
use crate::scheme::{Scheme, SchemeContext, StencilRow};

/// Schwaiger (2008).
#[derive(Clone, Copy, Debug, Default)]
pub struct Schwaiger;

impl<const D: usize> Scheme<D> for Schwaiger {
    fn add_row(&self, ctx: &SchemeContext<'_, D>, i: usize, row: &mut StencilRow) {
        let range = ctx.ops.neighbours.range(i);
        let nb = ctx.ops.neighbours.row(i);
        let v = &ctx.ops.cloud.volumes;
        let m = &ctx.spherical;
        let (tau, n) = (ctx.normalisation[i], &ctx.boundary_vector[i]);
        let a = nb
            .iter()
            .zip(ctx.ops.corrected_weights(i))
            .zip(&ctx.ops.gradient_weight[range])
            .map(|((&j, fs), g)| {
                let j = j as usize;
                tau * (v[j] * (m[i] + m[j]) * fs - m[i] * dot(n, g))
            });
        add_two_point(i, nb, a, row);
    }
}
