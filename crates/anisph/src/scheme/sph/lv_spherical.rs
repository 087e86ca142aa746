//! The Lukyanov–Vuik spherical part (reconstruction, docs/method.md §4.4).
//!
//! $$(\mathcal{L}_S p)_I = \tau_I\Big[\sum_J 4 V_J M^{\rm eff}_S(I,J) F^*_{IJ}(p_J - p_I) -
//! m_S(I)\, N^*_I\cdot\langle\nabla p\rangle^*_I\Big].$$
//!
//! Schwaiger's corrected Laplacian with the deck's harmonic effective mobility. Exact for
//! linear $p$ (constant $m_S$) on any cloud; second order on regular clouds; stalls on
//! distorted clouds where $\Gamma^*_I$ is anisotropic (docs/method.md §4.3). Near-M-matrix: positive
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
        let ops = ctx.ops;
        let range = ops.neighbours.range(i);
        let nb = ops.neighbours.row(i);
        let (v, m) = (&ops.cloud.volumes, &ctx.spherical);
        let g = &ops.gradient_weight[range];
        let (tau, n, mi) = (ctx.normalisation[i], &ctx.boundary_vector[i], m[i]);
        match &ctx.pair_spherical {
            // the deck's harmonic mean m_I m_J / (m_I + m_J) and F*_IJ under one division
            None => {
                let c = nb.iter().zip(ops.corrected_weight_parts(i)).zip(g).map(
                    |((&j, (num, r2)), gij)| {
                        let (vj, mj) = (v[j as usize], m[j as usize]);
                        let fs = if r2 > 0.0 {
                            4.0 * vj * mi * mj * num / ((mi + mj) * r2)
                        } else {
                            0.0
                        };
                        tau * (fs - mi * dot(n, gij))
                    },
                );
                add_two_point(i, nb, c, row);
            }
            // a layered medium's pair mobilities
            Some(_) => {
                let c = nb
                    .iter()
                    .zip(ops.corrected_weights(i))
                    .zip(g)
                    .zip(ctx.row_pair_mobilities(i))
                    .map(|(((&j, fs), gij), (me, mn))| {
                        tau * (4.0 * v[j as usize] * me * fs - mn * dot(n, gij))
                    });
                add_two_point(i, nb, c, row);
            }
        }
    }
}
