//! Assembly of $A p = b$ (docs/method.md §8): rows of $-\mathcal{L}$ at the interior particles,
//! boundary-condition rows at the flux (Neumann/Robin) particles, Dirichlet columns moved to
//! the right-hand side.
//!
//! A flux particle $B$ gets the row $\frac1h\,(\alpha p_B + b_B\cdot M_B\,G_B p) =
//! \frac1h\gamma_B$ (docs/method.md §8.2), where $G_B$ is the quadratic-exact least-squares
//! gradient on $B$'s one-sided neighbourhood (the corrected gradient where that fit is not well
//! posed) and $1/h$ puts the row on the scale of the Laplacian rows. Its weights are
//! sign-indefinite: these rows are not M-matrix rows.
//!
//! Pure Neumann (no Dirichlet particle, every $\alpha = 0$): the matrix has the constants in
//! its null space. The data are checked for compatibility ($\int g\,dV = \oint q\,dS$ by
//! particle quadrature; too large a defect is [`Error::IncompatibleNeumann`]), then the system
//! is bordered: one more unknown $\lambda$, a constant added to the source of the interior rows,
//! and one more row $\sum_K V_K p_K = 0$ (zero volume-weighted mean). $\lambda$ is the discrete
//! compatibility defect per unit volume.
//!
//! Rows are computed in parallel (rayon), each into its own buffer, and concatenated in row
//! order, so the result is bit-for-bit the same for any number of threads.

mod factored;
pub use factored::{assemble_factored, FactoredSystem};

use crate::cloud::ParticleCloud;
use crate::cloud::ParticleKind;
use crate::error::{Error, Result};
use crate::linalg::CsrMatrix;
use crate::problem::{FluxRow, SampledProblem};
use crate::scheme::{Scheme, SchemeContext, SchemeKind, StencilRow};

/// A discretised problem at one level: what assembly, the solve stage and the analyses read.
#[derive(Debug)]
pub struct Discretisation<'a, const D: usize> {
    /// The cloud.
    pub cloud: &'a ParticleCloud<D>,
    /// The problem sampled at the particles.
    pub problem: &'a SampledProblem<D>,
    /// Operators, moments and (for `seibold`) stencils.
    pub ctx: &'a SchemeContext<'a, D>,
    /// The scheme.
    pub scheme: SchemeKind,
    /// See [`Problem::compatibility_tolerance`](crate::problem::Problem::compatibility_tolerance).
    pub compatibility_tolerance: f64,
    /// Where the time building it went.
    pub times: BuildTimes,
}

/// Seconds spent on the phases before assembly (`solve -v` prints them).
#[derive(Clone, Copy, Debug, Default)]
pub struct BuildTimes {
    /// Generating (or reading in) the cloud; 0 where it was built elsewhere.
    pub cloud: f64,
    /// Evaluating the mobility, the source and the boundary data at the particles.
    pub sampling: f64,
    /// The neighbour search.
    pub neighbours: f64,
    /// The kernel-support check, the operators and the scheme's preparation.
    pub operators: f64,
}

/// The assembled system over the unknowns.
#[derive(Clone, Debug)]
pub struct LinearSystem {
    /// $A = -\mathcal{L}$ restricted to unknowns.
    pub matrix: CsrMatrix,
    /// $b = g + \mathcal{L}_{ID}\, p_D$.
    pub rhs: Vec<f64>,
    /// The particle index of each unknown, ascending.
    pub unknowns: Vec<usize>,
    /// For a pure-Neumann problem: the compatibility of the data; the matrix and right-hand
    /// side then have one more row and column (the multiplier $\lambda$, last).
    pub neumann: Option<Compatibility>,
}

/// The compatibility of pure-Neumann data.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Compatibility {
    /// $\int g\,dV$ (particle quadrature).
    pub source_integral: f64,
    /// $\oint q\,dS$ (surface quadrature on the boundary particles).
    pub outflow: f64,
    /// $\int g\,dV - \oint q\,dS$.
    pub defect: f64,
    /// $|\text{defect}| / (\int |g|\,dV + \oint |q|\,dS)$.
    pub relative: f64,
    /// The tolerance it was checked against.
    pub tolerance: f64,
}

impl LinearSystem {
    /// The full pressure field: `solution` at the unknowns, `dirichlet` elsewhere.
    pub fn scatter(&self, solution: &[f64], dirichlet: &[f64]) -> Vec<f64> {
        let mut p = dirichlet.to_vec();
        for (k, &i) in self.unknowns.iter().enumerate() {
            p[i] = solution[k];
        }
        p
    }

    /// The multiplier $\lambda$ of a pure-Neumann solve (the constant source correction that
    /// makes the discrete data compatible), from the solution vector.
    pub fn multiplier(&self, solution: &[f64]) -> Option<f64> {
        self.neumann.map(|_| solution[self.unknowns.len()])
    }

    /// A pure-Neumann system taken apart (`None` for any other): the singular matrix $A$
    /// ($A\mathbf 1 = 0$), the multiplier's column $e$ and the mean's row $w$ of the bordered
    /// system $\begin{pmatrix}A & e\\ w^T & 0\end{pmatrix}$.
    pub fn neumann_parts(&self) -> Option<NeumannParts> {
        self.neumann?;
        let n = self.unknowns.len();
        let mut column = vec![0.0; n];
        let rows = (0..n)
            .map(|r| {
                let (c, v) = self.matrix.row(r);
                match c.last() {
                    Some(&last) if last as usize == n => {
                        column[r] = v[v.len() - 1];
                        (c[..c.len() - 1].to_vec(), v[..v.len() - 1].to_vec())
                    }
                    _ => (c.to_vec(), v.to_vec()),
                }
            })
            .collect();
        let matrix = CsrMatrix::from_rows(rows, n);
        let mut mean = vec![0.0; n];
        let (c, v) = self.matrix.row(n);
        for (&k, &w) in c.iter().zip(v) {
            mean[k as usize] = w;
        }
        Some(NeumannParts {
            matrix,
            column,
            mean,
        })
    }
}

/// The parts of a bordered pure-Neumann system ([`LinearSystem::neumann_parts`]).
///
/// Its solution comes from one nonsingular system: if $(A + e w^T) q = b$, then
/// $p = q - \frac{w\cdot q}{w\cdot\mathbf 1}\mathbf 1$ and $\lambda = w\cdot q$ solve
/// $Ap + \lambda e = b$, $w\cdot p = 0$ (because $A\mathbf 1 = 0$). A Krylov method with an
/// ordinary preconditioner solves $(A + e w^T) q = b$ as it solves a Dirichlet system.
#[derive(Clone, Debug)]
pub struct NeumannParts {
    /// $A$ over the unknowns.
    pub matrix: CsrMatrix,
    /// $e$: the multiplier's coefficient in each row (1 at interior rows, 0 at flux rows).
    pub column: Vec<f64>,
    /// $w$: the zero-mean row.
    pub mean: Vec<f64>,
}

impl NeumannParts {
    /// The bordered system's solution $(p, \lambda)$ from $q$ (see the type).
    pub fn bordered_solution(&self, q: &[f64]) -> Vec<f64> {
        let wq: f64 = self.mean.iter().zip(q).map(|(w, q)| w * q).sum();
        let w1: f64 = self.mean.iter().sum();
        let shift = wq / w1;
        let mut x: Vec<f64> = q.iter().map(|q| q - shift).collect();
        x.push(wq);
        x
    }
}

/// `a` with its first diagonal entry doubled: a singular Neumann matrix grounded at one
/// unknown, so that a preconditioner (an AMG's coarsest solve) can be built from it.
pub fn grounded(a: &CsrMatrix) -> CsrMatrix {
    let (row_ptr, cols, vals) = a.clone().into_parts();
    let mut vals = vals;
    if let Some(k) = (row_ptr[0]..row_ptr[1]).find(|&k| cols[k] == 0) {
        vals[k] *= 2.0;
    }
    CsrMatrix::from_parts(a.nrows(), a.ncols(), row_ptr, cols, vals)
}

/// Rows `rows` of the operator $\mathcal{L}$ over all particles, in parallel.
pub fn operator_rows<const D: usize, S: Scheme<D>>(
    scheme: &S,
    ctx: &SchemeContext<'_, D>,
    rows: &[usize],
) -> CsrMatrix {
    build_rows(ctx.ops.len(), rows, |i, acc| scheme.add_row(ctx, i, acc))
}

/// A CSR matrix with one row per entry of `rows` and `ncols` columns, row `k` accumulated by
/// `fill(rows[k], buffer)` in this thread's [`StencilRow`] ([`CsrMatrix::par_build`]: parallel
/// blocks into flat arrays, no allocation per row).
fn build_rows(
    ncols: usize,
    rows: &[usize],
    fill: impl Fn(usize, &mut StencilRow) + Sync,
) -> CsrMatrix {
    CsrMatrix::par_build(rows.len(), ncols, |k, c, v| {
        StencilRow::with_thread_buffer(ncols, |acc| {
            fill(rows[k], acc);
            acc.drain_sorted(c, v);
        })
    })
}

/// The full operator $\mathcal{L}$ (all particles as rows and columns).
pub fn operator<const D: usize, S: Scheme<D>>(scheme: &S, ctx: &SchemeContext<'_, D>) -> CsrMatrix {
    let all: Vec<usize> = (0..ctx.ops.len()).collect();
    operator_rows(scheme, ctx, &all)
}

/// The rows of the system at the unknowns of `cloud` (interior and flux particles, ascending),
/// over all particles as columns: the scheme's row of $\mathcal{L}$ at interior particles, and
/// $-\frac1h(\alpha e_B + b_B\cdot M_B G_B)$ at flux particles (so that $A = -$rows).
///
/// # Panics
/// If a flux particle has no row in `flux` or `mobility` has the wrong length.
pub fn system_rows<const D: usize, S: Scheme<D>>(
    scheme: &S,
    ctx: &SchemeContext<'_, D>,
    cloud: &ParticleCloud<D>,
    mobility: &[crate::geometry::SymTensor<D>],
    flux: &[FluxRow<D>],
) -> CsrMatrix {
    let fill = system_row_filler(scheme, ctx, cloud, mobility, flux);
    build_rows(ctx.ops.len(), &cloud.unknowns(), fill)
}

/// What [`system_rows`] computes for one particle, as a closure.
fn system_row_filler<'s, const D: usize, S: Scheme<D>>(
    scheme: &'s S,
    ctx: &'s SchemeContext<'_, D>,
    cloud: &'s ParticleCloud<D>,
    mobility: &'s [crate::geometry::SymTensor<D>],
    flux: &'s [FluxRow<D>],
) -> impl Fn(usize, &mut StencilRow) + Sync + 's {
    let mut flux_of = vec![u32::MAX; if flux.is_empty() { 0 } else { cloud.len() }];
    for (k, r) in flux.iter().enumerate() {
        flux_of[r.particle] = k as u32;
    }
    move |i, acc| {
        if cloud.kinds[i] == ParticleKind::Flux {
            assert!(
                flux_of.get(i).is_some_and(|&k| k != u32::MAX),
                "flux particle {i} without a row"
            );
            let fr = &flux[flux_of[i] as usize];
            let mb = mobility[i].apply(&fr.normal);
            let h = cloud.smoothing_length_of(i);
            acc.add(i, -fr.alpha / h);
            let g = ctx.flux_gradient_row(i, &mb);
            for (&j, w) in g.columns.iter().zip(&g.weights) {
                let c: f64 = (0..D).map(|k| mb[k] * w[k]).sum::<f64>() / h;
                acc.add(j as usize, -c);
                acc.add(i, c);
            }
        } else {
            scheme.add_row(ctx, i, acc);
        }
    }
}

/// The non-zeros of the spherical part's matrix over the unknowns, counted from the neighbour
/// rows without assembling it: a two-point row holds its unknown neighbours and its diagonal,
/// a flux row its gradient's unknown columns and its diagonal. `auto` decides on it before it
/// assembles anything (the solve stage). For the SPH schemes, whose spherical rows are
/// two-point rows over the neighbours (not `seibold`'s stencils).
pub fn two_point_nnz<const D: usize>(d: &Discretisation<'_, D>) -> usize {
    use rayon::prelude::*;
    let (kinds, ops) = (&d.cloud.kinds, d.ctx.ops);
    let unknown = |j: u32| kinds[j as usize] != ParticleKind::Dirichlet;
    let interior: usize = (0..d.cloud.len())
        .into_par_iter()
        .filter(|&i| kinds[i] == ParticleKind::Interior)
        .map(|i| {
            1 + ops
                .neighbours
                .row(i)
                .iter()
                .filter(|&&j| unknown(j))
                .count()
        })
        .sum();
    let flux: usize = (d.problem.boundary.rows)
        .par_iter()
        .map(|r| {
            let i = r.particle;
            let g = d
                .ctx
                .flux_gradient_row(i, &d.problem.mobility[i].apply(&r.normal));
            1 + g
                .columns
                .iter()
                .filter(|&&j| j as usize != i && unknown(j))
                .count()
        })
        .sum();
    interior + flux
}

/// True for a pure-Neumann problem: no Dirichlet particle and every flux row a Neumann row
/// ($\alpha = 0$), so that the constants are in the null space and [`assemble`] borders the
/// system.
pub fn is_pure_neumann<const D: usize>(
    cloud: &ParticleCloud<D>,
    problem: &SampledProblem<D>,
) -> bool {
    !problem.boundary.rows.is_empty()
        && cloud.kinds.iter().all(|&k| k != ParticleKind::Dirichlet)
        && problem.boundary.rows.iter().all(|r| r.alpha == 0.0)
}

/// The right-hand side before Dirichlet columns move over: $g$ at interior particles,
/// $\gamma/h$ at flux particles.
pub fn base_rhs<const D: usize>(cloud: &ParticleCloud<D>, problem: &SampledProblem<D>) -> Vec<f64> {
    let mut b = problem.source.clone();
    for r in &problem.boundary.rows {
        b[r.particle] = r.gamma / cloud.smoothing_length_of(r.particle);
    }
    b
}

/// Assembles $A p = b$ for the unknowns of `cloud` (interior and flux particles).
///
/// # Errors
/// [`Error::NoDirichlet`] if no particle is Dirichlet and a Robin row fixes nothing either
/// (never for a valid set-up), [`Error::IncompatibleNeumann`] for pure-Neumann data whose
/// defect exceeds the tolerance.
pub fn assemble<const D: usize, S: Scheme<D>>(
    scheme: &S,
    ctx: &SchemeContext<'_, D>,
    cloud: &ParticleCloud<D>,
    problem: &SampledProblem<D>,
    compatibility_tolerance: f64,
) -> Result<LinearSystem> {
    let mut system = restricted_system(scheme, ctx, cloud, problem);
    if system.unknowns.len() == cloud.len() && problem.boundary.rows.is_empty() {
        return Err(Error::NoDirichlet);
    }
    if !is_pure_neumann(cloud, problem) {
        return Ok(system);
    }
    let (source_integral, source_abs) = problem.source_integral(&cloud.volumes);
    let outflow = problem.boundary.outflow();
    let defect = source_integral - outflow;
    let scale = source_abs + problem.boundary.outflow_abs;
    let relative = if scale > 0.0 {
        defect.abs() / scale
    } else {
        0.0
    };
    let compat = Compatibility {
        source_integral,
        outflow,
        defect,
        relative,
        tolerance: compatibility_tolerance,
    };
    if relative.is_nan() || relative > compatibility_tolerance {
        return Err(Error::IncompatibleNeumann {
            source_integral,
            outflow,
            relative,
            tolerance: compatibility_tolerance,
        });
    }
    system.border(cloud);
    system.neumann = Some(compat);
    Ok(system)
}

/// [`restricted_rows`] with the problem's own data: its mobility, boundary rows, right-hand
/// side ([`base_rhs`]) and Dirichlet values.
fn restricted_system<const D: usize, S: Scheme<D>>(
    scheme: &S,
    ctx: &SchemeContext<'_, D>,
    cloud: &ParticleCloud<D>,
    problem: &SampledProblem<D>,
) -> LinearSystem {
    restricted_rows(
        scheme,
        ctx,
        cloud,
        &problem.mobility,
        &problem.boundary.rows,
        &base_rhs(cloud, problem),
        &problem.dirichlet,
    )
}

/// [`restrict`]`(`[`system_rows`]`(..), cloud, base, dirichlet)` in one parallel pass: each
/// row is restricted as it is built, so the unrestricted matrix is never stored and no serial
/// pass follows. The same bits as the two steps (tested).
///
/// # Panics
/// As [`system_rows`].
pub fn restricted_rows<const D: usize, S: Scheme<D>>(
    scheme: &S,
    ctx: &SchemeContext<'_, D>,
    cloud: &ParticleCloud<D>,
    mobility: &[crate::geometry::SymTensor<D>],
    flux: &[FluxRow<D>],
    base: &[f64],
    dirichlet: &[f64],
) -> LinearSystem {
    let fill = system_row_filler(scheme, ctx, cloud, mobility, flux);
    let (unknowns, index) = unknown_index(cloud);
    let (matrix, rhs) = restricted_rows_at(cloud.len(), &unknowns, &index, fill, base, dirichlet);
    LinearSystem {
        matrix,
        rhs,
        unknowns,
        neumann: None,
    }
}

/// The rows of $Ap = b$ at the unknown particles `rows` only, in that order: the same rows,
/// bit for bit, as [`assemble`] builds for them (columns numbered among all the unknowns of
/// `cloud`, ascending). What one rank of a distributed solve assembles on its owned and
/// ghost particles (`analysis::distributed`).
///
/// # Panics
/// If a particle of `rows` is a Dirichlet particle, or as [`system_rows`].
pub fn assemble_rows<const D: usize, S: Scheme<D>>(
    scheme: &S,
    ctx: &SchemeContext<'_, D>,
    cloud: &ParticleCloud<D>,
    problem: &SampledProblem<D>,
    rows: &[usize],
) -> (CsrMatrix, Vec<f64>) {
    assert!(
        rows.iter().all(|&i| cloud.is_unknown(i)),
        "assemble_rows: a Dirichlet particle has no row"
    );
    let fill = system_row_filler(
        scheme,
        ctx,
        cloud,
        &problem.mobility,
        &problem.boundary.rows,
    );
    let (_, index) = unknown_index(cloud);
    let base = base_rhs(cloud, problem);
    restricted_rows_at(cloud.len(), rows, &index, fill, &base, &problem.dirichlet)
}

/// The restricted rows of the particles `rows` (see [`push_restricted`]), built in parallel.
fn restricted_rows_at(
    particles: usize,
    rows: &[usize],
    index: &[u32],
    fill: impl Fn(usize, &mut StencilRow) + Sync,
    base: &[f64],
    dirichlet: &[f64],
) -> (CsrMatrix, Vec<f64>) {
    let unknowns = index.iter().filter(|&&k| k != u32::MAX).count();
    CsrMatrix::par_build_with(rows.len(), unknowns, |k, cols, vals| {
        StencilRow::with_thread_buffer(particles, |acc| {
            let i = rows[k];
            fill(i, acc);
            let mut b = base[i];
            acc.drain_into(|c, v| push_restricted(c, v, index, dirichlet, &mut b, cols, vals));
            b
        })
    })
}

/// Appends row `(c, v)` of $\mathcal{L}$ (particle columns, increasing) restricted to the
/// unknowns: $-v$ at the unknown columns (`index`), and $v\,p_D$ added to `b` at the Dirichlet
/// ones, in column order. The common row (no Dirichlet column) is copied whole.
#[inline]
fn push_restricted(
    c: &[u32],
    v: &[f64],
    index: &[u32],
    dirichlet: &[f64],
    b: &mut f64,
    cols: &mut Vec<u32>,
    vals: &mut Vec<f64>,
) {
    let start = cols.len();
    cols.extend(c.iter().map(|&j| index[j as usize]));
    vals.extend(v.iter().map(|&v| -v));
    if cols[start..].contains(&u32::MAX) {
        // Dirichlet columns move to the right-hand side (near the boundary)
        let mut kept = start;
        for (&j, &v) in c.iter().zip(v) {
            match index[j as usize] {
                u32::MAX => *b += v * dirichlet[j as usize],
                k => {
                    cols[kept] = k;
                    vals[kept] = -v;
                    kept += 1;
                }
            }
        }
        cols.truncate(kept);
        vals.truncate(kept);
    }
}

/// The unknowns of `cloud` (ascending) and each particle's position among them
/// (`u32::MAX` for a Dirichlet particle).
pub(crate) fn unknown_index<const D: usize>(cloud: &ParticleCloud<D>) -> (Vec<usize>, Vec<u32>) {
    let unknowns = cloud.unknowns();
    let mut index = vec![u32::MAX; cloud.len()];
    for (k, &i) in unknowns.iter().enumerate() {
        index[i] = k as u32;
    }
    (unknowns, index)
}

impl LinearSystem {
    /// Adds the multiplier column (1 at interior rows) and the zero-mean row
    /// $\sum_K V_K p_K / (h^2 \sum_K V_K / N) = 0$ (scaled like the Laplacian rows).
    fn border<const D: usize>(&mut self, cloud: &ParticleCloud<D>) {
        let n = self.unknowns.len();
        let a = &self.matrix;
        let mut row_ptr = vec![0];
        let (mut cols, mut vals) = (
            Vec::with_capacity(a.nnz() + 2 * n),
            Vec::with_capacity(a.nnz() + 2 * n),
        );
        for r in 0..n {
            let (c, v) = a.row(r);
            cols.extend_from_slice(c);
            vals.extend_from_slice(v);
            if cloud.kinds[self.unknowns[r]] == ParticleKind::Interior {
                cols.push(n as u32);
                vals.push(1.0);
            }
            row_ptr.push(cols.len());
        }
        let total: f64 = self.unknowns.iter().map(|&i| cloud.volumes[i]).sum();
        let h2 = cloud.smoothing_length * cloud.smoothing_length;
        for (k, &i) in self.unknowns.iter().enumerate() {
            cols.push(k as u32);
            vals.push(cloud.volumes[i] * n as f64 / (total * h2));
        }
        row_ptr.push(cols.len());
        self.matrix = CsrMatrix::from_parts(n + 1, n + 1, row_ptr, cols, vals);
        self.rhs.push(0.0);
    }
}

/// Forms $A p = b$ from the rows `l` of the unknowns of `cloud` (as built by [`system_rows`]
/// or, without flux particles, [`operator_rows`] for `cloud.unknowns()`): $A = -$`l` on the
/// unknown columns, $b = $ `base` $+\, l_{ID}\, p_D$. Parallel over rows; `l` is only read
/// (the monotonicity analysis keeps it).
///
/// # Panics
/// If `l` does not have one row per unknown.
pub fn restrict<const D: usize>(
    l: &CsrMatrix,
    cloud: &ParticleCloud<D>,
    base: &[f64],
    dirichlet: &[f64],
) -> LinearSystem {
    let (unknowns, index) = unknown_index(cloud);
    assert_eq!(
        l.nrows(),
        unknowns.len(),
        "restrict: one operator row per unknown"
    );
    let n = unknowns.len();
    let (matrix, rhs) = CsrMatrix::par_build_with(n, n, |r, cols, vals| {
        let (c, v) = l.row(r);
        let mut b = base[unknowns[r]];
        push_restricted(c, v, &index, dirichlet, &mut b, cols, vals);
        b
    });
    LinearSystem {
        matrix,
        rhs,
        unknowns,
        neumann: None,
    }
}
