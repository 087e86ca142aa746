//! The deck's two-step deviatoric part $\nabla\cdot(M_D\nabla p)$ (docs/method.md §7.1).
//!
//! Step 1, at every particle $K$ (boundary ones included):
//! $G_K = \langle\nabla p\rangle^*_K$; step 2: $q_K = M_D(r_K) G_K$; step 3:
//! $(\mathcal{L}_D p)_I = \sum_J V_J (q_J - q_I)\cdot\nabla^* W_{IJ}$. As a matrix,
//! $\mathrm{Div}\cdot\mathrm{blockdiag}(M_D)\cdot\mathrm{Grad}$, reaching neighbours of
//! neighbours (about 3× the non-zeros of a two-point row). Exact for quadratic $p$ with
//! constant $M_D$ where both neighbourhoods are complete; with the quadratic gradient in step 1
//! (`gradient = "quadratic"`) exact for quadratics with constant $M_D$ at interior particles of
//! any cloud. Sign-indefinite.
//!
//! # References
//! A. Lukyanov (2010, 2012); Lukyanov & Vuik slide deck, "Deviatoric Part".

use crate::geometry::mat_vec;
use crate::scheme::{Scheme, SchemeContext, StencilRow};

/// Div · M_D · Grad with the corrected gradient and divergence.
#[derive(Clone, Copy, Debug, Default)]
pub struct TwoStepDeviatoric;

impl TwoStepDeviatoric {
    /// Adds $c\cdot G_K$ (the corrected gradient at `k` dotted with `c`) to the row.
    #[inline]
    fn add_gradient<const D: usize>(
        ctx: &SchemeContext<'_, D>,
        k: usize,
        c: &[f64; D],
        row: &mut StencilRow,
    ) {
        let (columns, weights) = ctx.gradient_row(k);
        let diag = row.add_dots(columns, weights, c);
        row.add(k, -diag);
    }
}

impl<const D: usize> Scheme<D> for TwoStepDeviatoric {
    fn add_row(&self, ctx: &SchemeContext<'_, D>, i: usize, row: &mut StencilRow) {
        let nl = ctx.ops.neighbours;
        for (&j, d) in nl.row(i).iter().zip(&ctx.ops.gradient_weight[nl.range(i)]) {
            let j = j as usize;
            let c = mat_vec(&ctx.deviatoric[j], d);
            Self::add_gradient(ctx, j, &c, row);
        }
        let s = &ctx.ops.gradient_weight_sum[i];
        let ms = mat_vec(&ctx.deviatoric[i], s);
        let c: [f64; D] = std::array::from_fn(|k| -ms[k]);
        Self::add_gradient(ctx, i, &c, row);
    }
}
