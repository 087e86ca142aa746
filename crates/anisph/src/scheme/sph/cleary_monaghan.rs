//! Cleary & Monaghan's harmonic-mean two-point Laplacian.
//!
//! $$a_{IJ} = 4 V_J M^{\rm eff}_S(I,J) F_{IJ}, \qquad M^{\rm eff}_S = \frac{m_I m_J}{m_I + m_J},$$
//! which reduces to Brookshaw for constant $m_S$ and tends to $2\min(m_I, m_J)$ across jumps
//! (docs/method.md §4.2). Same consistency as Brookshaw; always an M-matrix.
//!
//! # References
//! P. W. Cleary, J. J. Monaghan, J. Comput. Phys. 148 (1999) 227–264.

use super::add_two_point;
use crate::scheme::{Scheme, SchemeContext, StencilRow};

/// Cleary & Monaghan (1999).
#[derive(Clone, Copy, Debug, Default)]
pub struct ClearyMonaghan;

impl<const D: usize> Scheme<D> for ClearyMonaghan {
    fn add_row(&self, ctx: &SchemeContext<'_, D>, i: usize, row: &mut StencilRow) {
        let nb = ctx.ops.neighbours.row(i);
        let f = &ctx.ops.weight[ctx.ops.neighbours.range(i)];
        let v = &ctx.ops.cloud.volumes;
        let a = nb
            .iter()
            .zip(f)
            .zip(ctx.row_pair_mobilities(i))
            .map(|((&j, &fij), (me, _))| 4.0 * v[j as usize] * me * fij);
        add_two_point(i, nb, a, row);
    }
}
