//! The full scheme as a factored operator: $A = A_S - \mathrm{Div}\cdot\mathrm{blockdiag}(M_D)
//! \cdot\mathrm{Grad}$ restricted to the unknowns, with $A_S$ (the spherical part and the flux
//! rows) assembled and the deviatoric part kept as the product docs/method.md §7.1 writes, applied from
//! the gradient weights the operators already hold.
//!
//! The multiplied-out deviatoric rows reach neighbours of neighbours (about 3× the non-zeros
//! of a two-point row, built by about 20 adds of a whole neighbour row each). The factored form
//! stores nothing beyond $A_S$; a product costs two passes over the pairs (the gradient at every
//! particle, then its divergence) instead of one pass over the longer rows. Krylov solvers need
//! only products ([`LinearOperator`]), and the AMG of the spherical part needs only $A_S$; the
//! direct solver, ILU(0), hypre, the matrix export and the monotonicity analysis need the
//! matrix itself ([`super::assemble`]).

use super::{assemble, unknown_index, LinearSystem};
use crate::cloud::{ParticleCloud, ParticleKind};
use crate::error::Result;
use crate::geometry::{mat_vec, Vector};
use crate::linalg::LinearOperator;
use crate::problem::SampledProblem;
use crate::scheme::{SchemeContext, SchemeKind, SphericalPart};
use rayon::prelude::*;
use std::sync::Mutex;

/// Rows per parallel task.
const CHUNK: usize = 1024;

/// $A p = b$ over the unknowns with the deviatoric part unassembled.
pub struct FactoredSystem<'a, const D: usize> {
    /// $A_S$ (the spherical rows at interior particles and the flux rows, Dirichlet columns
    /// moved over) and the right-hand side of the whole system: it includes the deviatoric
    /// part's Dirichlet columns.
    pub system: LinearSystem,
    deviatoric: Option<Deviatoric<'a, D>>,
}

/// What a product with the deviatoric part reads.
struct Deviatoric<'a, const D: usize> {
    ctx: &'a SchemeContext<'a, D>,
    /// Each particle's unknown (`u32::MAX` at Dirichlet particles).
    index: Vec<u32>,
    /// Per unknown (in order): its particle, or `u32::MAX` where the row has no deviatoric
    /// part (flux rows).
    rows: Vec<u32>,
    /// The particle field and the fluxes $q_K = M_D G_K$ of the last product, reused (one
    /// product at a time).
    scratch: Mutex<(Vec<f64>, Vec<Vector<D>>)>,
}

/// Assembles the factored system of `scheme`: [`assemble`] of its spherical part, then
/// [`FactoredSystem::new`].
///
/// # Errors
/// As [`assemble`].
pub fn assemble_factored<'a, const D: usize>(
    scheme: SchemeKind,
    ctx: &'a SchemeContext<'a, D>,
    cloud: &ParticleCloud<D>,
    problem: &SampledProblem<D>,
    compatibility_tolerance: f64,
) -> Result<FactoredSystem<'a, D>> {
    let spherical = assemble(
        &SphericalPart(scheme),
        ctx,
        cloud,
        problem,
        compatibility_tolerance,
    )?;
    Ok(FactoredSystem::new(spherical, scheme, ctx, cloud, problem))
}

impl<'a, const D: usize> FactoredSystem<'a, D> {
    /// The factored system of `scheme` from its assembled spherical part `spherical`, plus the
    /// deviatoric part's Dirichlet columns on the right-hand side. Without a deviatoric part
    /// (`lv-spherical`, `seibold`, or $M_D = 0$ everywhere) it is `spherical` itself.
    pub fn new(
        spherical: LinearSystem,
        scheme: SchemeKind,
        ctx: &'a SchemeContext<'a, D>,
        cloud: &ParticleCloud<D>,
        problem: &SampledProblem<D>,
    ) -> Self {
        let mut system = spherical;
        if !scheme.has_deviatoric_part(ctx) {
            return FactoredSystem {
                system,
                deviatoric: None,
            };
        }
        let (unknowns, index) = unknown_index(cloud);
        let rows = unknowns
            .iter()
            .map(|&i| match cloud.kinds[i] {
                ParticleKind::Interior => i as u32,
                _ => u32::MAX,
            })
            .collect();
        let n = cloud.len();
        let dev = Deviatoric {
            ctx,
            index,
            rows,
            scratch: Mutex::new((vec![0.0; n], vec![[0.0; D]; n])),
        };
        // b += L_D p_D: the deviatoric rows applied to the Dirichlet values alone
        dev.add_rows(
            |i, k| match k {
                u32::MAX => problem.dirichlet[i],
                _ => 0.0,
            },
            1.0,
            &mut system.rhs[..unknowns.len()],
        );
        FactoredSystem {
            system,
            deviatoric: Some(dev),
        }
    }
}

impl<const D: usize> FactoredSystem<'_, D> {
    /// True if the deviatoric part is kept factored (else the operator is `system.matrix`).
    pub fn is_factored(&self) -> bool {
        self.deviatoric.is_some()
    }
}

impl<const D: usize> Deviatoric<'_, D> {
    /// `y[k] += sign · (L_D p)_{particle of k}` at the unknowns with a deviatoric row, for the
    /// field `p_i = field(i, unknown of i)` over all particles (the unknown is `u32::MAX` at a
    /// Dirichlet particle).
    fn add_rows(&self, field: impl Fn(usize, u32) -> f64 + Sync, sign: f64, y: &mut [f64]) {
        let mut guard = self.scratch.lock().unwrap_or_else(|e| e.into_inner());
        let (p, q) = &mut *guard;
        p.par_chunks_mut(CHUNK).enumerate().for_each(|(c, pc)| {
            for (o, v) in pc.iter_mut().enumerate() {
                let i = c * CHUNK + o;
                *v = field(i, self.index[i]);
            }
        });
        self.fluxes(p, q);
        self.divergence(q, sign, y);
    }

    /// $q_K = M_D(r_K)\, G_K p$ at every particle (steps 1 and 2 of docs/method.md §7.1).
    fn fluxes(&self, p: &[f64], q: &mut [Vector<D>]) {
        let md = &self.ctx.deviatoric;
        q.par_chunks_mut(CHUNK).enumerate().for_each(|(c, qc)| {
            for (o, qk) in qc.iter_mut().enumerate() {
                let k = c * CHUNK + o;
                let pk = p[k];
                let mut grad = [0.0; D];
                let (columns, weights) = self.ctx.gradient_row(k);
                for (&l, w) in columns.iter().zip(weights) {
                    let d = p[l as usize] - pk;
                    for a in 0..D {
                        grad[a] += w[a] * d;
                    }
                }
                *qk = mat_vec(&md[k], &grad);
            }
        });
    }

    /// `y[k] += sign · Σ_J V_J (q_J − q_I)·∇*W_IJ` (step 3).
    fn divergence(&self, q: &[Vector<D>], sign: f64, y: &mut [f64]) {
        let ops = self.ctx.ops;
        let nl = ops.neighbours;
        let (d, s) = (&ops.gradient_weight, &ops.gradient_weight_sum);
        y.par_chunks_mut(CHUNK).enumerate().for_each(|(c, yc)| {
            for (o, yk) in yc.iter_mut().enumerate() {
                let i = self.rows[c * CHUNK + o];
                if i == u32::MAX {
                    continue;
                }
                let i = i as usize;
                let mut acc = 0.0;
                for (&j, w) in nl.row(i).iter().zip(&d[nl.range(i)]) {
                    let qj = &q[j as usize];
                    for a in 0..D {
                        acc += w[a] * qj[a];
                    }
                }
                let qi = &q[i];
                for a in 0..D {
                    acc -= s[i][a] * qi[a];
                }
                *yk += sign * acc;
            }
        });
    }
}

impl<const D: usize> LinearOperator for FactoredSystem<'_, D> {
    fn nrows(&self) -> usize {
        self.system.matrix.nrows()
    }

    /// $y = A_S x - (\mathcal{L}_D \tilde x)$ at the unknowns, $\tilde x$ being $x$ at the
    /// unknowns and zero at the Dirichlet particles.
    fn apply_into(&self, x: &[f64], y: &mut [f64]) {
        self.system.matrix.mul_vec_into(x, y);
        let Some(dev) = &self.deviatoric else {
            return;
        };
        let m = dev.rows.len();
        dev.add_rows(
            |_, k| match k {
                u32::MAX => 0.0,
                k => x[k as usize],
            },
            -1.0,
            &mut y[..m],
        );
    }
}
