//! The spherical part with a quadratic-exact tensor normalisation and a mobility-gradient
//! correction (docs/method.md §5; not in the deck).
//!
//! Schwaiger's scalar $\tau_I$ is inconsistent where the discrete second moments are
//! anisotropic (every distorted cloud). Here a per-particle symmetric tensor $C_I$ replaces it:
//! with $c_{IJ}(C) = 2 V_J F_{IJ}\, e_{IJ}\cdot C e_{IJ}$ and $b_I(C) = \sum_J c_{IJ}(C) x_{IJ}$,
//! $C_I$ solves the $D(D+1)/2$ linear equations
//!
//! $$\sum_J \big[c_{IJ}(C_I) - b_I(C_I)\cdot V_J\nabla^*W_{IJ}\big]\,\tfrac12 x_{IJ}\otimes x_{IJ} = I,$$
//!
//! which make the row exact for every quadratic $p$ when $m_S$ is constant. Where $m_S$ varies,
//! a linear $p = a\cdot x$ must give $\nabla m_S\cdot a$; the pair mobilities
//! $\mu_{IJ} = 2M^{\rm eff}_S(I,J)$ give $d_I\cdot a$ with
//! $d_I = \sum_J c_{IJ}(\mu_{IJ} - m_I)\,x_{IJ} = S_I\nabla m_S + O(h)$ and
//! $S_I = \tfrac12\sum_J c_{IJ}\,x_{IJ}\otimes x_{IJ}$. The condition above fixes
//! $S_I - \tfrac12\sum_J (b_I\cdot V_J\nabla^*W_{IJ})\,x_{IJ}\otimes x_{IJ} = I$, so $S_I \ne I$
//! wherever $b_I \ne 0$: next to every boundary and everywhere on an irregular cloud. Without a
//! correction that is an $O(1)$ error in the $\nabla m_S\cdot\nabla p$ term (measured: first
//! order or worse next to flux faces and on jittered clouds). The row therefore subtracts
//! $\delta_I\cdot\langle\nabla p\rangle^*_I$ with $\delta_I = d_I - S_I^{-1}d_I$:
//!
//! $$a_{IJ} = 4 V_J M^{\rm eff}_S F_{IJ}\,(e_{IJ}\cdot C_I e_{IJ}) - m_S(I)\, b_I\cdot V_J\nabla^*W_{IJ}
//!   - \delta_I\cdot V_J\nabla^*W_{IJ}.$$
//!
//! $\delta_I = 0$ where $m_S$ is constant over the support (bit for bit) and where $S_I = I$ (a
//! regular interior); pairs across a jump of a layered medium (whose flux mobility is the
//! line-harmonic mean) are left out of $d_I$, so layered results are unchanged. Reduces to the
//! harmonic Brookshaw form on a regular interior ($C_I \approx I$). Not a guaranteed M-matrix.
//! Where the system for $C_I$ is singular, or its solution is implausibly large
//! ($\max|C_{kl}| \cdot \max|\text{system entry}| \ge 10^{10}$, a crude conditioning test), the row
//! falls back to the `lv-spherical` row and is counted.
//!
//! # References
//! Fatehi & Manzari, Comput. Math. Appl. 61 (2011) (fully consistent SPH Laplacians), in spirit.

use super::LvSpherical;
use crate::geometry::{dot, inverse, mat_vec, Matrix, Vector};
use crate::linalg::solve_small;
use crate::scheme::{Scheme, SchemeContext, StencilRow};
use rayon::prelude::*;

/// The normalisation of one row.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RowNormalisation<const D: usize> {
    /// $C_I$.
    pub tensor: Matrix<D>,
    /// $b_I(C_I)$, the first moment of the normalised weights.
    pub first_moment: Vector<D>,
    /// $\delta_I = d_I - S_I^{-1} d_I$, the mobility-gradient correction (zero where $m_S$ is
    /// constant over the row's support).
    pub mobility_correction: Vector<D>,
}

/// Per-particle normalisation, or `None` where the row falls back.
#[derive(Clone, Debug)]
pub struct TensorNormalisation<const D: usize> {
    /// One entry per particle.
    pub per_particle: Vec<Option<RowNormalisation<D>>>,
}

impl<const D: usize> TensorNormalisation<D> {
    /// Solves for $C_I$ at every particle (parallel).
    pub fn new(ctx: &SchemeContext<'_, D>) -> Self {
        let basis: Vec<(usize, usize)> = (0..D).flat_map(|k| (k..D).map(move |l| (k, l))).collect();
        let per_particle = (0..ctx.ops.len())
            .into_par_iter()
            .map(|i| {
                let ops = ctx.ops;
                let nb = ops.neighbours.row(i);
                let range = ops.neighbours.range(i);
                let v = &ops.cloud.volumes;
                let (f, g) = (&ops.weight[range.clone()], &ops.gradient_weight[range]);
                // column e of the system: the upper-triangle entries of L(E_e)
                let mut a = vec![vec![0.0; basis.len()]; basis.len()];
                for (e, &(k, l)) in basis.iter().enumerate() {
                    let mut c = [[0.0; D]; D];
                    c[k][l] = 1.0;
                    c[l][k] = 1.0;
                    let (lhs, _) = moments(ops, i, nb, f, g, v, &c);
                    for (row, &(p, q)) in basis.iter().enumerate() {
                        a[row][e] = lhs[p][q];
                    }
                }
                let rhs: Vec<f64> = basis
                    .iter()
                    .map(|&(p, q)| if p == q { 1.0 } else { 0.0 })
                    .collect();
                let scale = a.iter().flatten().fold(0.0_f64, |m, x| m.max(x.abs()));
                let sol = solve_small(a, rhs)?;
                let mut cmat = [[0.0; D]; D];
                for (e, &(k, l)) in basis.iter().enumerate() {
                    cmat[k][l] = sol[e];
                    cmat[l][k] = sol[e];
                }
                // a crude conditioning check: the solution must not be huge relative to 1/scale
                let big = sol.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
                if !(big.is_finite() && big * scale < 1e10) {
                    return None;
                }
                let (_, b) = moments(ops, i, nb, f, g, v, &cmat);
                Some(RowNormalisation {
                    tensor: cmat,
                    first_moment: b,
                    mobility_correction: mobility_correction(ctx, i, &cmat),
                })
            })
            .collect();
        Self { per_particle }
    }

    /// Rows that fell back to the scalar normalisation.
    pub fn fallback_rows(&self) -> usize {
        self.per_particle.iter().filter(|p| p.is_none()).count()
    }
}

/// $\delta_I = d_I - S_I^{-1} d_I$ with $S_I = \tfrac12\sum_J c_{IJ} x_{IJ}\otimes x_{IJ}$ and
/// $d_I = \sum_J c_{IJ}(\mu_{IJ} - m_I) x_{IJ}$ (see the module); zero if $d_I = 0$ or $S_I$ is
/// singular.
fn mobility_correction<const D: usize>(
    ctx: &SchemeContext<'_, D>,
    i: usize,
    c: &Matrix<D>,
) -> Vector<D> {
    let ops = ctx.ops;
    let (nb, range) = (ops.neighbours.row(i), ops.neighbours.range(i));
    let (v, m) = (&ops.cloud.volumes, &ctx.spherical);
    let mut s = [[0.0; D]; D];
    let mut d = [0.0; D];
    let pairs = nb
        .iter()
        .zip(&ops.weight[range])
        .zip(ctx.row_pair_mobilities(i));
    for ((&j, &fij), (me, mb)) in pairs {
        let j = j as usize;
        let x = ops.offset(i, j);
        let r2 = dot(&x, &x);
        if r2 == 0.0 {
            continue;
        }
        let cij = 2.0 * v[j] * fij * dot(&x, &mat_vec(c, &x)) / r2;
        // mu_IJ - m_I: exactly zero for equal end values, and left out for a pair across a
        // jump (its flux mobility `mb` is the line-harmonic mean, not m_I): the correction is
        // for smooth variation, where grad m_S exists
        let excess = if m[j] == m[i] || mb != m[i] {
            0.0
        } else {
            2.0 * me - m[i]
        };
        for p in 0..D {
            d[p] += cij * excess * x[p];
            for q in 0..D {
                s[p][q] += 0.5 * cij * x[p] * x[q];
            }
        }
    }
    if d.iter().all(|&dk| dk == 0.0) {
        return [0.0; D];
    }
    match inverse(&s) {
        Some(si) => {
            let sd = mat_vec(&si, &d);
            std::array::from_fn(|k| d[k] - sd[k])
        }
        None => [0.0; D],
    }
}

/// For a symmetric $C$: the left-hand side tensor of the exactness condition and $b_I(C)$.
fn moments<const D: usize>(
    ops: &crate::operators::SphOperators<'_, D>,
    i: usize,
    nb: &[u32],
    f: &[f64],
    g: &[Vector<D>],
    v: &[f64],
    c: &Matrix<D>,
) -> (Matrix<D>, Vector<D>) {
    let mut b = [0.0; D];
    let cij: Vec<f64> = nb
        .iter()
        .zip(f)
        .map(|(&j, &fij)| {
            let x = ops.offset(i, j as usize);
            let r2 = dot(&x, &x);
            let ece = if r2 > 0.0 {
                dot(&x, &mat_vec(c, &x)) / r2
            } else {
                0.0
            };
            let cv = 2.0 * v[j as usize] * fij * ece;
            for k in 0..D {
                b[k] += cv * x[k];
            }
            cv
        })
        .collect();
    let mut lhs = [[0.0; D]; D];
    for ((&j, &cv), gij) in nb.iter().zip(&cij).zip(g) {
        let x = ops.offset(i, j as usize);
        let w = 0.5 * (cv - dot(&b, gij));
        for p in 0..D {
            for q in 0..D {
                lhs[p][q] += w * x[p] * x[q];
            }
        }
    }
    (lhs, b)
}

/// The tensor-normalised spherical part.
#[derive(Clone, Copy, Debug, Default)]
pub struct LvTensor;

impl<const D: usize> Scheme<D> for LvTensor {
    fn add_row(&self, ctx: &SchemeContext<'_, D>, i: usize, row: &mut StencilRow) {
        let norm = ctx.tensor_normalisation.as_ref().expect(
            "lv-tensor normalisation missing: prepare the context with SchemeContext::prepare",
        );
        let Some(RowNormalisation {
            tensor: c,
            first_moment: b,
            mobility_correction: delta,
        }) = &norm.per_particle[i]
        else {
            return LvSpherical.add_row(ctx, i, row);
        };
        let ops = ctx.ops;
        let nb = ops.neighbours.row(i);
        let range = ops.neighbours.range(i);
        let v = &ops.cloud.volumes;
        let a = nb
            .iter()
            .zip(&ops.weight[range.clone()])
            .zip(&ops.gradient_weight[range])
            .zip(ctx.row_pair_mobilities(i))
            .map(|(((&j, &fij), gij), (me, mb))| {
                let j = j as usize;
                let x = ops.offset(i, j);
                let r2 = dot(&x, &x);
                let ece = if r2 > 0.0 {
                    dot(&x, &mat_vec(c, &x)) / r2
                } else {
                    0.0
                };
                4.0 * v[j] * me * fij * ece - mb * dot(b, gij) - dot(delta, gij)
            });
        super::add_two_point(i, nb, a, row);
    }
}
