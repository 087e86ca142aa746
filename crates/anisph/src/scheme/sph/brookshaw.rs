//! Brookshaw's SPH Laplacian with an arithmetic-mean coefficient.
//!
//! $$\langle\nabla\cdot(m\nabla p)\rangle_I = \sum_J V_J (m_I + m_J) F_{IJ} (p_J - p_I),$$
//! applied to the spherical mobility $m = m_S$ (docs/method.md §4.1). Second-order consistent in the
//! interior of regular clouds; **inconsistent near boundaries** (the $N\cdot\nabla p$ term is
//! $O(1/h)$) and on irregular clouds. Always a Z-matrix with zero row sums, so an M-matrix.
//!
//! # References
//! L. Brookshaw, Proc. Astron. Soc. Australia 6 (1985) 207–210.

use super::add_two_point;
use crate::scheme::{Scheme, SchemeContext, StencilRow};

/// Brookshaw (1985).
#[derive(Clone, Copy, Debug, Default)]
pub struct Brookshaw;

impl<const D: usize> Scheme<D> for Brookshaw {
    fn add_row(&self, ctx: &SchemeContext<'_, D>, i: usize, row: &mut StencilRow) {
        let nb = ctx.ops.neighbours.row(i);
        let f = &ctx.ops.weight[ctx.ops.neighbours.range(i)];
        let v = &ctx.ops.cloud.volumes;
        let m = &ctx.spherical;
        let a = nb
            .iter()
            .zip(f)
            .map(|(&j, &fij)| v[j as usize] * (m[i] + m[j as usize]) * fij);
        add_two_point(i, nb, a, row);
    }
}
