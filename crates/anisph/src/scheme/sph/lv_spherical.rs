//! The Lukyanov–Vuik spherical part (reconstruction, SPEC §3.4).
//!
//! $$(\mathcal{L}_S p)_I = \tau_I\Big[\sum_J 4 V_J M^{\rm eff}_S(I,J) F^*_{IJ}(p_J - p_I) -
//! m_S(I)\, N^*_I\cdot\langle\nabla p\rangle^*_I\Big].$$
//!
//! Schwaiger's corrected Laplacian with the deck's harmonic effective mobility. Exact for
//! linear $p$ (constant $m_S$) on any cloud; second order on regular clouds; stalls on
//! distorted clouds where $\Gamma^*_I$ is anisotropic (SPEC §3.3). Near-M-matrix: positive
//! off-diagonals only from the boundary term.
//!
//! # References
//! A. Lukyanov, C. Vuik, arXiv:1711.11351 and the slide deck ("Modified SPH discretization").

use super::add_two_point;
use crate::geometry::dot;
use crate::scheme::{Scheme, SchemeContext, StencilRow};

/// The deck's spherical part.
#[derive(Clone, Copy, Debug, Default)]
pub struct LvSpherical;

impl<const D: usize> Scheme<D> for LvSpherical {
    fn add_row(&self, ctx: &SchemeContext<'_, D>, i: usize, row: &mut StencilRow) {
        let range = ctx.ops.neighbours.range(i);
        let nb = ctx.ops.neighbours.row(i);
        let v = &ctx.ops.cloud.volumes;
        let (tau, n) = (ctx.normalisation[i], &ctx.boundary_vector[i]);
        let a = nb
            .iter()
            .zip(ctx.ops.corrected_weights(i))
            .zip(&ctx.ops.gradient_weight[range])
            .map(|((&j, fs), g)| {
                let j = j as usize;
                let (me, mn) = ctx.pair_mobilities(i, j);
                tau * (4.0 * v[j] * me * fs - mn * dot(n, g))
            });
        add_two_point(i, nb, a, row);
    }
}
