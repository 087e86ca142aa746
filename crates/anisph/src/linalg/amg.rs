//! Smoothed-aggregation algebraic multigrid (Vaněk, Mandel & Brezina 1996), as a preconditioner
//! for the Krylov solvers; pure Rust.
//!
//! Set-up, per level: one pass over the matrix gives the filtered matrix, the diagonal and the
//! strong entries $|a_{ij}| \ge \theta \max_{k\ne i}|a_{ik}|$ with the weak entries lumped
//! onto the diagonal; its off-diagonal pattern is the strength graph, symmetrised (so it also
//! suits the non-symmetric SPH operators) for greedy aggregation (seeds whose strong neighbours
//! are all free, then attach the rest to their strongest neighbouring aggregate); the
//! piecewise-constant tentative prolongator (constants are the near-null space of every
//! scheme), smoothed by one damped Jacobi step $P = (I - \omega D^{-1} A_F) P_0$ on the
//! filtered matrix $A_F$ with $\omega = \tfrac43 / \rho(D^{-1}A_F)$ (power iteration),
//! restriction $R = P^T$ and the Galerkin product $A_c = R A P$ (parallel sparse products).
//! The finest matrix is the caller's, borrowed ([`Amg::new`]) or taken over
//! ([`Amg::from_matrix`]), never copied. Coarsening stops at `max_coarse` unknowns, where a
//! dense LU (inverse) solves.
//! Cycle: V(1,1) with forward Gauss–Seidel before and backward Gauss–Seidel after the coarse
//! correction. On levels of at least `smoother_blocks` × 4096 rows the sweep is hybrid, as
//! hypre's default smoother is across processes: the rows are cut into `smoother_blocks` fixed
//! blocks swept in parallel, each a Gauss–Seidel sweep of its own rows that reads the other
//! blocks' values from before the sweep. The blocks depend on the size alone, so the result
//! does not depend on the number of threads.

use super::dense::dense_inverse;
use super::CsrMatrix;
use crate::error::{Error, Result};
use rayon::prelude::*;
use std::borrow::Cow;
use std::sync::Mutex;

/// Parameters of the AMG set-up.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct AmgParams {
    /// Strength threshold $\theta$, relative to the row's largest coupling (default 0.25 (anisph's choice)).
    pub strength: f64,
    /// Stop coarsening at this many unknowns (default 400).
    pub max_coarse: usize,
    /// At most this many levels (default 25).
    pub max_levels: usize,
    /// Gauss–Seidel sweeps before and after the coarse correction (default 1).
    pub sweeps: usize,
    /// Blocks of the hybrid Gauss–Seidel sweep on large levels (default 16 (anisph's choice); 1:
    /// plain sequential Gauss–Seidel everywhere).
    pub smoother_blocks: usize,
}

impl Default for AmgParams {
    fn default() -> Self {
        Self {
            strength: 0.25,
            max_coarse: 400,
            max_levels: 25,
            sweeps: 1,
            smoother_blocks: 16,
        }
    }
}

#[derive(Debug)]
struct Level<'a> {
    /// The finest level's matrix is the caller's (borrowed by [`Amg::new`], owned after
    /// [`Amg::from_matrix`]); the coarser ones are built here.
    a: Cow<'a, CsrMatrix>,
    p: CsrMatrix,
    r: CsrMatrix,
    diag: Vec<f64>,
}

/// A multigrid hierarchy; `'a` is the lifetime of the finest matrix where it is borrowed.
#[derive(Debug)]
pub struct Amg<'a> {
    levels: Vec<Level<'a>>,
    /// The coarsest matrix (the caller's where nothing coarsened).
    coarse: Cow<'a, CsrMatrix>,
    coarse_inverse: Vec<f64>,
    params: AmgParams,
    /// The cycle's vectors, allocated once (a cycle runs at a time).
    scratch: Mutex<Vec<LevelScratch>>,
}

/// One level's vectors of the cycle.
#[derive(Debug)]
struct LevelScratch {
    /// $b - A x$ after the pre-smoothing.
    residual: Vec<f64>,
    /// The iterate before a hybrid sweep (empty where the sweep is sequential).
    before: Vec<f64>,
    /// The restricted residual and the coarse correction.
    coarse_b: Vec<f64>,
    coarse_x: Vec<f64>,
}

impl Amg<'static> {
    /// As [`Amg::new`], taking `a` over as the finest level.
    ///
    /// # Errors
    /// As [`Amg::new`].
    pub fn from_matrix(a: CsrMatrix, params: &AmgParams) -> Result<Self> {
        Self::with_finest(Cow::Owned(a), params)
    }
}

impl<'a> Amg<'a> {
    /// Builds the hierarchy of `a`, which it borrows as its finest level (no copy).
    ///
    /// # Errors
    /// [`Error::Solver`] for a zero diagonal or a singular coarsest matrix.
    pub fn new(a: &'a CsrMatrix, params: &AmgParams) -> Result<Self> {
        Self::with_finest(Cow::Borrowed(a), params)
    }

    /// As [`Amg::new`] on a finest matrix borrowed or owned.
    pub(crate) fn with_finest(a: Cow<'a, CsrMatrix>, params: &AmgParams) -> Result<Self> {
        let mut levels = Vec::new();
        let mut current = a;
        while current.nrows() > params.max_coarse && levels.len() + 1 < params.max_levels {
            let diag = super::precond::checked_diagonal(&current, "amg")?;
            let filtered = filtered(&current, params.strength);
            let agg = aggregate(&filtered);
            let nc = agg.iter().copied().max().map_or(0, |m| m as usize + 1);
            if nc == 0 || nc as f64 > 0.9 * current.nrows() as f64 {
                break; // not coarsening any more
            }
            let p0 = tentative(&agg, nc);
            let p = smooth_prolongator(&filtered, &p0);
            let r = transpose(&p);
            let coarse = spgemm(&r, &spgemm(&current, &p));
            levels.push(Level {
                a: current,
                p,
                r,
                diag,
            });
            current = Cow::Owned(coarse);
        }
        let coarse_inverse = dense_inverse(&current).ok_or_else(|| Error::Solver {
            solver: "amg".into(),
            message: format!(
                "the coarsest matrix ({} unknowns) is singular",
                current.nrows()
            ),
        })?;
        let scratch = (levels.iter().enumerate())
            .map(|(k, l)| {
                let (n, nc) = (l.a.nrows(), l.p.ncols());
                let hybrid = is_hybrid(n, params.smoother_blocks);
                debug_assert_eq!(
                    nc,
                    levels.get(k + 1).map_or(current.nrows(), |c| c.a.nrows())
                );
                LevelScratch {
                    residual: vec![0.0; n],
                    before: if hybrid { vec![0.0; n] } else { Vec::new() },
                    coarse_b: vec![0.0; nc],
                    coarse_x: vec![0.0; nc],
                }
            })
            .collect();
        Ok(Self {
            levels,
            coarse: current,
            coarse_inverse,
            params: *params,
            scratch: Mutex::new(scratch),
        })
    }

    /// Unknowns per level, finest first.
    pub fn sizes(&self) -> Vec<usize> {
        self.levels
            .iter()
            .map(|l| l.a.nrows())
            .chain(std::iter::once(self.coarse.nrows()))
            .collect()
    }

    /// Operator complexity $\sum_\ell \mathrm{nnz}(A_\ell) / \mathrm{nnz}(A_0)$.
    pub fn operator_complexity(&self) -> f64 {
        let total: usize = self.levels.iter().map(|l| l.a.nnz()).sum::<usize>() + self.coarse.nnz();
        let fine = self.levels.first().map_or(self.coarse.nnz(), |l| l.a.nnz());
        total as f64 / fine.max(1) as f64
    }

    /// Grid complexity $\sum_\ell n_\ell / n_0$.
    pub fn grid_complexity(&self) -> f64 {
        let sizes = self.sizes();
        sizes.iter().sum::<usize>() as f64 / sizes[0].max(1) as f64
    }

    /// The bytes one V-cycle moves at least: on each level the smoother's sweeps before and
    /// after and the residual stream $A_\ell$ once each, restriction and prolongation their
    /// matrices ([`CsrMatrix::product_bytes`]); the coarsest level its dense inverse.
    pub fn cycle_bytes(&self) -> f64 {
        let passes = (2 * self.params.sweeps + 1) as f64;
        let levels: f64 = (self.levels.iter())
            .map(|l| passes * l.a.product_bytes() + l.r.product_bytes() + l.p.product_bytes())
            .sum();
        levels + (self.coarse.nrows() * self.coarse.nrows() * 8) as f64
    }

    /// One V-cycle on level `k` from $x = 0$; `scratch` holds the vectors of levels `k..`.
    fn cycle(&self, k: usize, b: &[f64], x: &mut [f64], scratch: &mut [LevelScratch]) {
        if k == self.levels.len() {
            let n = b.len();
            for (i, xi) in x.iter_mut().enumerate() {
                *xi = (0..n).map(|j| self.coarse_inverse[i * n + j] * b[j]).sum();
            }
            return;
        }
        let l = &self.levels[k];
        let (own, coarser) = scratch.split_first_mut().expect("one scratch per level");
        let blocks = self.params.smoother_blocks;
        x.iter_mut().for_each(|v| *v = 0.0);
        for sweep in 0..self.params.sweeps {
            let from_zero = sweep == 0;
            gauss_seidel(
                &l.a,
                &l.diag,
                b,
                x,
                false,
                blocks,
                &mut own.before,
                from_zero,
            );
        }
        l.a.residual_into(x, b, &mut own.residual);
        l.r.mul_vec_into(&own.residual, &mut own.coarse_b);
        self.cycle(k + 1, &own.coarse_b, &mut own.coarse_x, coarser);
        l.p.mul_add_into(&own.coarse_x, x);
        for _ in 0..self.params.sweeps {
            gauss_seidel(&l.a, &l.diag, b, x, true, blocks, &mut own.before, false);
        }
    }
}

impl super::base::Preconditioner for Amg<'_> {
    fn apply(&self, r: &[f64], z: &mut [f64]) {
        let mut scratch = self.scratch.lock().unwrap_or_else(|e| e.into_inner());
        self.cycle(0, r, z, &mut scratch);
    }
}

/// Rows per block at least, for the hybrid sweep.
const MIN_BLOCK_ROWS: usize = 4096;

/// Whether the sweep over `n` rows is hybrid over `blocks` blocks.
fn is_hybrid(n: usize, blocks: usize) -> bool {
    blocks > 1 && n >= blocks * MIN_BLOCK_ROWS
}

/// One Gauss–Seidel sweep (backward: last row first); hybrid over `blocks` fixed blocks of rows
/// where the matrix has at least `blocks` × [`MIN_BLOCK_ROWS`] rows (see the module notes),
/// with `before` (as long as `x`) holding the other blocks' values. `from_zero`: `x` is zero on
/// entry, so the other blocks' values are zero and need no copy.
#[allow(clippy::too_many_arguments)]
fn gauss_seidel(
    a: &CsrMatrix,
    diag: &[f64],
    b: &[f64],
    x: &mut [f64],
    backward: bool,
    blocks: usize,
    before: &mut [f64],
    from_zero: bool,
) {
    let n = a.nrows();
    // the other blocks' values: `before`, or zeros (`None`)
    let sweep = |lo: usize, own: &mut [f64], outside: Option<&[f64]>| match outside {
        None => sweep_block(a, diag, b, lo, own, backward, |_| 0.0),
        Some(o) => sweep_block(a, diag, b, lo, own, backward, |j| o[j]),
    };
    if !is_hybrid(n, blocks) {
        // one block: no row is outside it
        sweep(0, x, None);
        return;
    }
    let len = n.div_ceil(blocks);
    let before = (!from_zero).then(|| {
        before.copy_from_slice(x);
        &*before
    });
    x.par_chunks_mut(len)
        .enumerate()
        .for_each(|(k, own)| sweep(k * len, own, before));
}

/// The Gauss–Seidel sweep of the rows `lo..` that `own` holds, every other value being
/// `outside(j)`.
#[inline(always)]
fn sweep_block(
    a: &CsrMatrix,
    diag: &[f64],
    b: &[f64],
    lo: usize,
    own: &mut [f64],
    backward: bool,
    outside: impl Fn(usize) -> f64,
) {
    let len = own.len();
    let mut step = |r: usize| {
        let i = lo + r;
        let (c, v) = a.row_streamed(i, backward);
        let mut s = b[i];
        for (&j, &aij) in c.iter().zip(v) {
            let j = j as usize;
            if j != i {
                let xj = match j.wrapping_sub(lo) {
                    q if q < len => own[q],
                    _ => outside(j),
                };
                s -= aij * xj;
            }
        }
        own[r] = s / diag[i];
    };
    if backward {
        (0..len).rev().for_each(&mut step);
    } else {
        (0..len).for_each(&mut step);
    }
}

/// The filtered matrix: the diagonal and the strong entries
/// $|a_{ij}| \ge \theta \max_{k \ne i} |a_{ik}|$, weak entries lumped onto the diagonal (row
/// sums kept), so the smoothed prolongator stays as sparse as the strength graph; its
/// off-diagonal pattern is the strength graph. One pass over `a`. Strength is relative to the
/// row's largest coupling rather than $\sqrt{a_{ii}a_{jj}}$: SPH rows spread their weight over
/// dozens of neighbours (hundreds with the deviatoric part in 3D), so no single coupling is a
/// fixed fraction of the diagonal.
fn filtered(a: &CsrMatrix, theta: f64) -> CsrMatrix {
    CsrMatrix::par_build(a.nrows(), a.ncols(), |i, cols, vals| {
        let (c, v) = a.row(i);
        let big = c
            .iter()
            .zip(v)
            .filter(|(&j, _)| j as usize != i)
            .fold(0.0_f64, |m, (_, x)| m.max(x.abs()));
        let mut lumped = 0.0;
        let mut diag = None;
        for (&j, &x) in c.iter().zip(v) {
            if j as usize == i {
                diag = Some(vals.len());
                cols.push(j);
                vals.push(x);
            } else if big > 0.0 && x.abs() >= theta * big {
                cols.push(j);
                vals.push(x);
            } else {
                lumped += x;
            }
        }
        if let Some(k) = diag {
            vals[k] += lumped;
        }
    })
}

/// Aggregate index of every node (greedy, on the symmetrised strength graph: the
/// off-diagonal pattern of `filtered` and of its transpose).
fn aggregate(filtered: &CsrMatrix) -> Vec<u32> {
    let n = filtered.nrows();
    // the union of the rows of S and of S^T (both sorted, diagonal skipped), each edge
    // weighted by the larger of its two strengths |s_ij|, |s_ji| (zero where weak)
    let st = transpose(filtered);
    let graph = CsrMatrix::par_build(n, n, |i, cols, vals| {
        let ((c1, v1), (c2, v2)) = (filtered.row(i), st.row(i));
        let (mut x, mut y) = (0, 0);
        while x < c1.len() || y < c2.len() {
            let cx = c1.get(x).copied().unwrap_or(u32::MAX);
            let cy = c2.get(y).copied().unwrap_or(u32::MAX);
            let j = cx.min(cy);
            let (sx, sy) = (
                if cx == j { v1[x].abs() } else { 0.0 },
                if cy == j { v2[y].abs() } else { 0.0 },
            );
            if j as usize != i {
                cols.push(j);
                vals.push(sx.max(sy));
            }
            x += usize::from(cx == j);
            y += usize::from(cy == j);
        }
    });
    drop(st);
    let graph_row = |i: usize| graph.row(i).0;
    const FREE: u32 = u32::MAX;
    let mut agg = vec![FREE; n];
    let mut count = 0u32;
    // pass 1: seeds with all strong neighbours free
    for i in 0..n {
        if agg[i] != FREE || graph_row(i).is_empty() {
            continue;
        }
        if graph_row(i).iter().all(|&j| agg[j as usize] == FREE) {
            agg[i] = count;
            for &j in graph_row(i) {
                agg[j as usize] = count;
            }
            count += 1;
        }
    }
    // pass 2: attach to a neighbouring aggregate (the strongest connection)
    let snapshot = agg.clone();
    for i in 0..n {
        if agg[i] != FREE {
            continue;
        }
        let (c, v) = graph.row(i);
        let best = c
            .iter()
            .zip(v)
            .filter(|(&j, _)| snapshot[j as usize] != FREE)
            .max_by(|x, y| x.1.total_cmp(y.1))
            .map(|(&j, _)| snapshot[j as usize]);
        if let Some(g) = best {
            agg[i] = g;
        }
    }
    // pass 3: what is left forms aggregates of its free strong neighbours (or alone)
    for i in 0..n {
        if agg[i] != FREE {
            continue;
        }
        agg[i] = count;
        for &j in graph_row(i) {
            if agg[j as usize] == FREE {
                agg[j as usize] = count;
            }
        }
        count += 1;
    }
    agg
}

/// Piecewise-constant prolongator with unit-norm columns.
fn tentative(agg: &[u32], nc: usize) -> CsrMatrix {
    let mut size = vec![0usize; nc];
    for &g in agg {
        size[g as usize] += 1;
    }
    let row_ptr: Vec<usize> = (0..=agg.len()).collect();
    let cols = agg.to_vec();
    let vals = agg
        .iter()
        .map(|&g| 1.0 / (size[g as usize] as f64).sqrt())
        .collect();
    CsrMatrix::from_parts(agg.len(), nc, row_ptr, cols, vals)
}

/// $(I - \omega D^{-1} A) P_0$, $\omega = \tfrac43/\rho(D^{-1}A)$ ($A$ filtered).
fn smooth_prolongator(a: &CsrMatrix, p0: &CsrMatrix) -> CsrMatrix {
    let diag: Vec<f64> = (0..a.nrows())
        .map(|i| {
            let d = a.get(i, i);
            if d == 0.0 {
                1.0
            } else {
                d
            }
        })
        .collect();
    let diag = &diag;
    let rho = spectral_radius(a, diag);
    let omega = 4.0 / 3.0 / rho;
    let ap = spgemm(a, p0);
    // P = P0 - omega D^-1 (A P0), row by row (both sorted)
    CsrMatrix::par_build(a.nrows(), p0.ncols(), |i, c, v| {
        let (c1, v1) = p0.row(i);
        let (c2, v2) = ap.row(i);
        let s = omega / diag[i];
        let (mut x, mut y) = (0, 0);
        while x < c1.len() || y < c2.len() {
            let cx = c1.get(x).copied().unwrap_or(u32::MAX);
            let cy = c2.get(y).copied().unwrap_or(u32::MAX);
            if cx < cy {
                c.push(cx);
                v.push(v1[x]);
                x += 1;
            } else if cy < cx {
                c.push(cy);
                v.push(-s * v2[y]);
                y += 1;
            } else {
                c.push(cx);
                v.push(v1[x] - s * v2[y]);
                x += 1;
                y += 1;
            }
        }
    })
}

/// $\rho(D^{-1}A)$ by 15 power iterations from a fixed start (deterministic), times 1.05.
/// Each iteration is one parallel pass, $y = D^{-1}Ax / \lVert x\rVert$ with the squares of
/// $y$ summed in fixed blocks (so the result does not depend on the threads), into two
/// buffers allocated once: the product is fused with the scaling here rather than
/// [`CsrMatrix::mul_vec_into`] and a second pass ($x$ starts positive, so $\lVert x\rVert > 0$).
fn spectral_radius(a: &CsrMatrix, diag: &[f64]) -> f64 {
    const BLOCK: usize = 4096;
    let n = a.nrows();
    let mut x: Vec<f64> = (0..n)
        .map(|i| 1.0 + ((i * 7919) % 13) as f64 / 13.0)
        .collect();
    let mut y = vec![0.0; n];
    let mut nx = x.iter().map(|v| v * v).sum::<f64>().sqrt();
    let mut lambda = 1.0;
    for _ in 0..15 {
        let x_ = &x;
        let squares: Vec<f64> = (y.par_chunks_mut(BLOCK).enumerate())
            .map(|(b, yb)| {
                let mut sum = 0.0;
                for (k, yi) in yb.iter_mut().enumerate() {
                    let i = b * BLOCK + k;
                    let (c, v) = a.row(i);
                    let ax: f64 = c.iter().zip(v).map(|(&j, &aij)| aij * x_[j as usize]).sum();
                    *yi = ax / (diag[i] * nx);
                    sum += *yi * *yi;
                }
                sum
            })
            .collect();
        let ny = squares.iter().sum::<f64>().sqrt();
        if ny == 0.0 {
            break;
        }
        lambda = ny;
        std::mem::swap(&mut x, &mut y);
        nx = ny;
    }
    1.05 * lambda.max(1e-12)
}

/// $A^T$.
pub fn transpose(a: &CsrMatrix) -> CsrMatrix {
    let (n, m) = (a.nrows(), a.ncols());
    let mut count = vec![0usize; m + 1];
    for i in 0..n {
        for &j in a.row(i).0 {
            count[j as usize + 1] += 1;
        }
    }
    for j in 0..m {
        count[j + 1] += count[j];
    }
    let mut fill = count.clone();
    let mut cols = vec![0u32; a.nnz()];
    let mut vals = vec![0.0; a.nnz()];
    for i in 0..n {
        let (c, v) = a.row(i);
        for (&j, &x) in c.iter().zip(v) {
            let k = fill[j as usize];
            cols[k] = i as u32;
            vals[k] = x;
            fill[j as usize] += 1;
        }
    }
    CsrMatrix::from_parts(m, n, count, cols, vals)
}

/// $A B$, parallel over the rows of $A$ (dense accumulator per thread).
pub fn spgemm(a: &CsrMatrix, b: &CsrMatrix) -> CsrMatrix {
    assert_eq!(a.ncols(), b.nrows(), "spgemm: shapes");
    let m = b.ncols();
    CsrMatrix::par_build(a.nrows(), m, |i, c, v| {
        super::StencilRow::with_thread_buffer(m, |acc| {
            let (ca, va) = a.row(i);
            for (&k, &x) in ca.iter().zip(va) {
                let (cb, vb) = b.row(k as usize);
                for (&j, &y) in cb.iter().zip(vb) {
                    acc.add(j as usize, x * y);
                }
            }
            acc.drain_sorted(c, v);
        })
    })
}

#[cfg(test)]
mod tests {
    use super::{gauss_seidel, MIN_BLOCK_ROWS};
    use crate::linalg::relative_residual;
    use crate::linalg::CsrMatrix;

    /// The 5-point Laplacian on an m × m grid, slightly non-symmetric.
    fn laplacian(m: usize) -> CsrMatrix {
        let rows = (0..m * m)
            .map(|i| {
                let (x, y) = (i % m, i / m);
                let mut r = vec![];
                if y > 0 {
                    r.push(((i - m) as u32, -1.0));
                }
                if x > 0 {
                    r.push(((i - 1) as u32, -1.1));
                }
                r.push((i as u32, 4.2));
                if x + 1 < m {
                    r.push(((i + 1) as u32, -0.9));
                }
                if y + 1 < m {
                    r.push(((i + m) as u32, -1.0));
                }
                r.into_iter().unzip()
            })
            .collect();
        CsrMatrix::from_rows(rows, m * m)
    }

    /// A sweep with its own copy buffer, `x` not assumed zero.
    fn sweep(a: &CsrMatrix, diag: &[f64], b: &[f64], x: &mut [f64], backward: bool, blocks: usize) {
        let mut before = vec![0.0; x.len()];
        gauss_seidel(a, diag, b, x, backward, blocks, &mut before, false);
    }

    /// The hybrid sweep by its definition: block by block, own rows updated in order, the
    /// other blocks' values from before the sweep.
    fn by_definition(a: &CsrMatrix, b: &[f64], x: &mut [f64], backward: bool, blocks: usize) {
        let n = a.nrows();
        let len = n.div_ceil(blocks);
        let before = x.to_vec();
        for lo in (0..n).step_by(len) {
            let hi = (lo + len).min(n);
            let order: Vec<usize> = if backward {
                (lo..hi).rev().collect()
            } else {
                (lo..hi).collect()
            };
            for i in order {
                let (c, v) = a.row(i);
                let mut s = b[i];
                let mut d = 0.0;
                for (&j, &aij) in c.iter().zip(v) {
                    let j = j as usize;
                    if j == i {
                        d = aij;
                    } else if (lo..hi).contains(&j) {
                        s -= aij * x[j];
                    } else {
                        s -= aij * before[j];
                    }
                }
                x[i] = s / d;
            }
        }
    }

    #[test]
    fn hybrid_gauss_seidel_is_its_definition_for_any_thread_count_and_still_smooths() {
        let m = 260; // 67 600 rows: 16 blocks of at least MIN_BLOCK_ROWS
        let a = laplacian(m);
        let n = a.nrows();
        assert!(n >= 16 * MIN_BLOCK_ROWS);
        let diag: Vec<f64> = (0..n).map(|i| a.get(i, i)).collect();
        let b: Vec<f64> = (0..n)
            .map(|i| ((i * 7919) % 101) as f64 / 50.0 - 1.0)
            .collect();
        for backward in [false, true] {
            let start: Vec<f64> = (0..n).map(|i| (i % 13) as f64 / 13.0).collect();
            let mut want = start.clone();
            by_definition(&a, &b, &mut want, backward, 16);
            for threads in [1, 2, 3] {
                let mut x = start.clone();
                rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap()
                    .install(|| sweep(&a, &diag, &b, &mut x, backward, 16));
                assert_eq!(x, want, "{threads} threads, backward {backward}");
            }
            // one block is plain Gauss–Seidel
            let (mut plain, mut want1) = (start.clone(), start.clone());
            sweep(&a, &diag, &b, &mut plain, backward, 1);
            by_definition(&a, &b, &mut want1, backward, 1);
            assert_eq!(plain, want1);
            assert_ne!(plain, want, "the hybrid sweep differs from the plain one");
            // from zero, the sweep that skips the copy is the sweep from a zero start
            let mut from_zero = vec![0.0; n];
            let (mut want0, mut unused) = (vec![0.0; n], vec![f64::NAN; n]);
            by_definition(&a, &b, &mut want0, backward, 16);
            gauss_seidel(
                &a,
                &diag,
                &b,
                &mut from_zero,
                backward,
                16,
                &mut unused,
                true,
            );
            assert_eq!(from_zero, want0, "from zero, backward {backward}");
        }
        // as a smoother it loses little: 10 symmetric sweeps each
        let (mut hybrid, mut plain) = (vec![0.0; n], vec![0.0; n]);
        for _ in 0..10 {
            for backward in [false, true] {
                sweep(&a, &diag, &b, &mut hybrid, backward, 16);
                sweep(&a, &diag, &b, &mut plain, backward, 1);
            }
        }
        let (r0, rh, rp) = (
            relative_residual(&a, &vec![0.0; n], &b),
            relative_residual(&a, &hybrid, &b),
            relative_residual(&a, &plain, &b),
        );
        assert!(rh < 0.2 * r0 && rh < 1.2 * rp, "{r0:e} {rh:e} {rp:e}");
    }
}
