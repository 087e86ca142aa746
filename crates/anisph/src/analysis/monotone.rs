//! Monotonicity analysis of an assembled system (docs/method.md §12): sign pattern, diagonal
//! dominance, connection to the Dirichlet boundary, the M-matrix certificate, the sign of
//! $A^{-1}$ on small systems, a discrete-maximum-principle test, and Bouchon's quantities for
//! schemes with a deviatoric part.

use super::Discretisation;
use crate::assembly::{restrict, restricted_rows, system_rows};
use crate::error::Result;
use crate::geometry::dot;
use crate::linalg::dense_inverse;
use crate::linalg::{CsrMatrix, KrylovParams, SolveInfo, SolverKind};
use crate::problem::FluxRow;
use crate::scheme::{sph::TwoStepDeviatoric, Scheme, SphericalPart};
use crate::solve::{Limiter, LimiterParams, UnrestrictedSystem};
use rand::{Rng, SeedableRng};
use serde::Serialize;

/// Parameters of the analysis (choices no source fixes).
#[derive(Clone, Copy, Debug, Serialize)]
pub struct MonotoneParams {
    /// Largest system whose dense inverse is computed (default 3000 unknowns).
    pub inverse_limit: usize,
    /// Seed of the random Dirichlet data of the DMP test (default 1).
    pub dmp_seed: u64,
    /// Couplings below this fraction of the diagonal are ignored in the thresholded
    /// $\eta(A_S)$ (default 1e-3).
    pub eta_threshold: f64,
    /// Relative tolerance for signs and dominance (default 1e-12).
    pub tolerance: f64,
    /// The solver of items 5 and 7 (and of the spherical part's certificate): `auto` with
    /// relative residual 1e-13 by default, so the sparse LU on small systems and GMRES + AMG
    /// (of the spherical part, for the full scheme) above [`crate::linalg::AUTO_DIRECT_LIMIT`]
    /// non-zeros, where the LU took 70 s for 10⁵ particles of the deck's full scheme.
    #[serde(serialize_with = "label")]
    pub solver: SolverKind,
    /// With [`Limiter::Afc`], item 7 is also run through the flux-corrected solve
    /// ([`MonotoneReport::limited`]), which is what a solve with that limiter computes.
    pub limiter: Limiter,
}

fn label<S: serde::Serializer>(s: &SolverKind, ser: S) -> std::result::Result<S::Ok, S::Error> {
    ser.serialize_str(&s.label())
}

impl Default for MonotoneParams {
    fn default() -> Self {
        Self {
            inverse_limit: 3000,
            dmp_seed: 1,
            eta_threshold: 1e-3,
            tolerance: 1e-12,
            solver: SolverKind::Auto {
                params: KrylovParams {
                    tolerance: 1e-13,
                    ..KrylovParams::default()
                },
            },
            limiter: Limiter::None,
        }
    }
}

/// Bouchon's perturbation quantities for $A = A_S + \tilde A$ (spherical + deviatoric).
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Bouchon {
    /// $m(A_S) = \min_i |a_{ii}|$.
    pub m_spherical: f64,
    /// $\eta(A_S) = \max_{i \ne j, a_{ij} \ne 0} |a_{ii}|/|a_{ij}|$.
    pub eta_raw: f64,
    /// $\eta(A_S)$ ignoring couplings below `eta_threshold` $\cdot |a_{ii}|$.
    pub eta_thresholded: f64,
    /// $\|\tilde A\|_\infty$.
    pub perturbation_norm: f64,
    /// $\|\tilde A\|_\infty / m(A_S)$.
    pub ratio: f64,
    /// Positive off-diagonal entries of $A_S$ (the deck claims $A_S$ is an M-matrix).
    pub spherical_positive_offdiagonals: usize,
    /// For a Z-matrix $A_S$: does $A_S u = 1$ have $u > 0$? Null if $A_S$ is not a Z-matrix.
    pub spherical_m_matrix: Option<bool>,
}

/// Item 7 by the flux-corrected solve ([`Limiter::Afc`]): the maximum principle the nonlinear
/// scheme keeps, with the Picard steps each test took.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct LimitedChecks {
    /// Rows with a negative coupling, which the limiter treats.
    pub rows_with_negative_couplings: usize,
    /// The random-data test ($g = 0$): as [`MonotoneReport::dmp_max_violation`].
    pub dmp_max_violation: f64,
    /// Its Picard steps.
    pub dmp_picard_iterations: usize,
    /// Rows limited at its solution.
    pub dmp_limited_rows: usize,
    /// The point source: as [`MonotoneReport::source_undershoot`].
    pub source_undershoot: f64,
    /// Its Picard steps.
    pub source_picard_iterations: usize,
    /// Rows limited at its solution.
    pub source_limited_rows: usize,
}

/// Per-particle flags (particle-indexed; false at Dirichlet particles).
#[derive(Clone, Debug, Default)]
pub struct ParticleFlags {
    /// The row has a positive off-diagonal entry.
    pub positive_offdiagonal: Vec<bool>,
    /// Seibold found no positive stencil (least-squares fallback).
    pub infeasible_stencil: Vec<bool>,
    /// The DMP test's solution leaves $[\min p_D, \max p_D]$ here.
    pub dmp_violation: Vec<bool>,
}

/// The report; field names are the JSON keys of `anisph monotone --json`.
#[derive(Clone, Debug, Serialize)]
pub struct MonotoneReport {
    /// Scheme name.
    pub scheme: String,
    /// Number of unknowns.
    pub unknowns: usize,
    /// Item 1: $\max_I |\sum_J \mathcal{L}_{IJ}| / \max_I |\mathcal{L}_{II}|$.
    pub max_row_sum: f64,
    /// Item 2: $\max_I |(\mathcal{L}p)_I| / \sum_J |\mathcal{L}_{IJ} p_J|$ for a linear $p$ (only
    /// for constant $M$, else null).
    pub linear_residual: Option<f64>,
    /// Item 3: positive off-diagonal entries of $A$.
    pub positive_offdiagonals: usize,
    /// Rows with at least one positive off-diagonal.
    pub positive_offdiagonal_rows: usize,
    /// $\max_{J \ne I} A_{IJ}/A_{II}$ over positive entries (0 if none).
    pub worst_positive_ratio: f64,
    /// The particle of that row.
    pub worst_positive_particle: Option<usize>,
    /// Item 4: rows with $A_{II} < \sum_{J\ne I} |A_{IJ}|$.
    pub rows_not_diagonally_dominant: usize,
    /// Rows strictly diagonally dominant.
    pub strictly_dominant_rows: usize,
    /// Unknowns from which no path in the graph of $A$ reaches a Dirichlet-coupled row.
    pub unknowns_not_connected: usize,
    /// Item 3: no positive off-diagonal.
    pub z_matrix: bool,
    /// Item 5: for a Z-matrix, $A u = 1$ has $u > 0$; null when not a Z-matrix.
    pub m_matrix_certificate: Option<bool>,
    /// Item 6: entries of $A^{-1}$ below $-10^{-14}\max A^{-1}$ (null above `inverse_limit`).
    pub inverse_negative_entries: Option<usize>,
    /// $\min A^{-1} / \max A^{-1}$.
    pub inverse_min_over_max: Option<f64>,
    /// Item 7: $\max(\max_I p_I - \max p_D,\ \min p_D - \min_I p_I, 0)$ with $g = 0$ and random
    /// $p_D \in \[0,1\]$.
    pub dmp_max_violation: f64,
    /// $\max_I p_I - \max p_D$ (positive: overshoot).
    pub dmp_overshoot: f64,
    /// $\min p_D - \min_I p_I$ (positive: undershoot).
    pub dmp_undershoot: f64,
    /// Item 7, second test ($g \ge 0 \Rightarrow p \ge \min p_D$): a unit source at the unknown
    /// nearest the centre, $p_D = 0$; $\max(-\min_I p_I, 0)/\max_I p_I$ (a column of $A^{-1}$).
    pub source_undershoot: f64,
    /// Dirichlet couplings of the wrong sign ($\mathcal{L}_{IB} < 0$).
    pub negative_boundary_couplings: usize,
    /// Item 8 (schemes with a deviatoric part, anisotropic $M$).
    pub bouchon: Option<Bouchon>,
    /// Item 7 by the flux-corrected solve, where [`MonotoneParams::limiter`] asks for it.
    pub limited: Option<LimitedChecks>,
    /// Seibold rows without a positive stencil.
    pub infeasible_rows: usize,
    /// Seibold rows that needed a wider neighbourhood.
    pub widened_rows: usize,
    /// The solver of items 5 and 7 as it reported itself, with the largest true relative
    /// residual of those solves (empty if none ran).
    pub solves: String,
    /// Per-particle flags.
    #[serde(skip)]
    pub flags: ParticleFlags,
}

impl MonotoneReport {
    /// True if every check says monotone: an M-matrix (when Z), no negative inverse entries
    /// (when computed) and no DMP violation; with the limiter, its DMP tests (the nonlinear
    /// scheme is monotone through its limiter, whatever its linear matrix).
    pub fn is_monotone(&self) -> bool {
        if let Some(l) = &self.limited {
            return l.dmp_max_violation <= 1e-10 && l.source_undershoot <= 1e-10;
        }
        self.m_matrix_certificate != Some(false)
            && self.inverse_negative_entries.is_none_or(|n| n == 0)
            && self.dmp_max_violation <= 1e-10
            && self.source_undershoot <= 1e-10
    }

    /// One line for `anisph solve`/`study`.
    pub fn summary(&self) -> String {
        let inv = match self.inverse_negative_entries {
            Some(n) => format!("{n} negative entries of A^-1"),
            None => "A^-1 not computed".into(),
        };
        let mm = match self.m_matrix_certificate {
            Some(true) => "M-matrix",
            Some(false) => "Z-matrix, certificate FAILS",
            None => "not a Z-matrix",
        };
        format!(
            "monotonicity: {} ({} positive off-diagonals in {} rows, worst {:.2e} of the diagonal); {}; DMP violation {:.2e}, point-source undershoot {:.2e}{}",
            mm,
            self.positive_offdiagonals,
            self.positive_offdiagonal_rows,
            self.worst_positive_ratio,
            inv,
            self.dmp_max_violation,
            self.source_undershoot,
            if self.infeasible_rows + self.widened_rows > 0 {
                format!("; seibold: {} widened, {} infeasible (least squares) rows", self.widened_rows, self.infeasible_rows)
            } else {
                String::new()
            },
        ) + &if self.solves.is_empty() { String::new() } else { format!(" (solves: {})", self.solves) }
            + &self.limited.map_or(String::new(), |l| format!(
                "; with the afc limiter ({} rows with negative couplings): DMP violation {:.2e}, point-source undershoot {:.2e} ({} and {} Picard steps)",
                l.rows_with_negative_couplings, l.dmp_max_violation, l.source_undershoot,
                l.dmp_picard_iterations, l.source_picard_iterations
            ))
    }
}

/// Analyses the system of `d` (its scheme, its cloud).
///
/// # Errors
/// Numerical failures of the solves involved.
pub fn analyse<const D: usize>(
    d: &Discretisation<'_, D>,
    params: &MonotoneParams,
) -> Result<MonotoneReport> {
    let cloud = d.cloud;
    let n_all = cloud.len();
    let tol = params.tolerance;
    // items 1-2 on the system rows (all columns; flux particles have their boundary rows)
    let l = system_rows(
        &d.scheme,
        d.ctx,
        cloud,
        &d.problem.mobility,
        &d.problem.boundary.rows,
    );
    let sums = row_sums(d, &l, tol);
    let linear_residual = linear_residual(d, &l);

    // the DMP system: g = 0, random Dirichlet data in [0, 1]
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(params.dmp_seed);
    let pd: Vec<f64> = (0..n_all).map(|_| rng.random_range(0.0..=1.0)).collect();
    let zero = vec![0.0; n_all];
    if cloud.unknowns().len() == n_all {
        if !d.problem.boundary.rows.is_empty() {
            return Err(crate::Error::parameter(
                "boundary",
                "the monotonicity analysis needs Dirichlet particles: a pure-Neumann system is singular without its zero-mean constraint (give a face a Dirichlet condition to analyse it)",
            ));
        }
        return Err(crate::Error::NoDirichlet);
    }
    let sys = restrict(&l, cloud, &zero, &pd);
    let a = &sys.matrix;
    // the spherical part: Bouchon's A_S (item 8), and what the AMG is built from
    let spherical = d.scheme.has_deviatoric_part(d.ctx).then(|| {
        assemble_part(
            &SphericalPart(d.scheme),
            d,
            &d.problem.boundary.rows,
            &pd,
            &zero,
        )
    });
    let mut solves = Solves {
        solver: params.solver,
        a,
        spherical: spherical.as_ref(),
        prepared: None,
        done: Vec::new(),
    };
    let mut flags = ParticleFlags {
        positive_offdiagonal: vec![false; n_all],
        infeasible_stencil: vec![false; n_all],
        dmp_violation: vec![false; n_all],
    };
    let signs = sign_structure(a, &sys.unknowns, tol, &mut flags);
    let unknowns_not_connected = unconnected(a, &l, |j| cloud.is_unknown(j));
    let z_matrix = signs.positive == 0;
    let m_matrix_certificate = z_matrix.then(|| m_matrix_certificate(&mut solves));
    let (inverse_negative_entries, inverse_min_over_max) = inverse_signs(a, params.inverse_limit);
    let x = solves.solve(&sys.rhs)?;
    let (over, under) = dmp_violation(cloud, &pd, &x, &sys.unknowns, &mut flags);
    let source_undershoot = source_undershoot(cloud, &sys.unknowns, &mut solves, &mut flags)?;
    let solves = solves.finish();
    let limited = (params.limiter == Limiter::Afc)
        .then(|| limited_checks(d, &l, &pd, params.solver))
        .transpose()?;
    // item 8
    let bouchon = spherical
        .as_ref()
        .map(|a_s| bouchon(d, a_s, &pd, &zero, params))
        .transpose()?;
    let (infeasible_rows, widened_rows) = seibold_rows(d, &mut flags);
    Ok(MonotoneReport {
        scheme: d.scheme.to_string(),
        unknowns: a.nrows(),
        max_row_sum: sums.max_row_sum,
        linear_residual,
        positive_offdiagonals: signs.positive,
        positive_offdiagonal_rows: signs.positive_rows,
        worst_positive_ratio: signs.worst_ratio,
        worst_positive_particle: signs.worst_particle,
        rows_not_diagonally_dominant: signs.not_dominant,
        strictly_dominant_rows: signs.strictly_dominant,
        unknowns_not_connected,
        z_matrix,
        m_matrix_certificate,
        inverse_negative_entries,
        inverse_min_over_max,
        dmp_max_violation: over.max(under).max(0.0),
        dmp_overshoot: over,
        dmp_undershoot: under,
        source_undershoot,
        negative_boundary_couplings: sums.negative_boundary_couplings,
        bouchon,
        limited,
        infeasible_rows,
        widened_rows,
        solves,
        flags,
    })
}

/// Items 1-2 on the system rows `l` (all columns).
struct RowSums {
    /// $\max_I |\sum_J L_{IJ}|$ over the largest diagonal.
    max_row_sum: f64,
    negative_boundary_couplings: usize,
}

fn row_sums<const D: usize>(d: &Discretisation<'_, D>, l: &CsrMatrix, tol: f64) -> RowSums {
    let cloud = d.cloud;
    let mut max_row_sum = 0.0_f64;
    let mut max_diag = 0.0_f64;
    let mut negative_boundary_couplings = 0;
    for (r, &i) in cloud.unknowns().iter().enumerate() {
        let (c, v) = l.row(r);
        max_row_sum = max_row_sum.max(v.iter().sum::<f64>().abs());
        for (&j, &x) in c.iter().zip(v) {
            if j as usize == i {
                max_diag = max_diag.max(x.abs());
            } else if !cloud.is_unknown(j as usize)
                && x < -tol * v.iter().map(|a| a.abs()).fold(0.0, f64::max)
            {
                negative_boundary_couplings += 1;
            }
        }
    }
    RowSums {
        max_row_sum: max_row_sum / max_diag.max(f64::MIN_POSITIVE),
        negative_boundary_couplings,
    }
}

/// Item 2 for a constant tensor: the largest relative residual of the rows on a linear field.
fn linear_residual<const D: usize>(d: &Discretisation<'_, D>, l: &CsrMatrix) -> Option<f64> {
    let constant_m = d.problem.mobility.windows(2).all(|w| w[0] == w[1]);
    constant_m.then(|| {
        let c: [f64; D] = std::array::from_fn(|k| 0.7 + 0.3 * k as f64);
        let p: Vec<f64> = d.cloud.positions.iter().map(|x| 1.0 + dot(&c, x)).collect();
        (0..d.cloud.unknowns().len())
            .map(|r| {
                let (cols, vals) = l.row(r);
                let terms = cols.iter().zip(vals).map(|(&j, &a)| a * p[j as usize]);
                let size: f64 = terms.clone().map(f64::abs).sum();
                terms.sum::<f64>().abs() / size.max(f64::MIN_POSITIVE)
            })
            .fold(0.0, f64::max)
    })
}

/// Items 3-4: the signs of the off-diagonals and the diagonal dominance of $A$.
struct Signs {
    positive: usize,
    positive_rows: usize,
    worst_ratio: f64,
    worst_particle: Option<usize>,
    not_dominant: usize,
    strictly_dominant: usize,
}

fn sign_structure(a: &CsrMatrix, unknowns: &[usize], tol: f64, flags: &mut ParticleFlags) -> Signs {
    let mut s = Signs {
        positive: 0,
        positive_rows: 0,
        worst_ratio: 0.0,
        worst_particle: None,
        not_dominant: 0,
        strictly_dominant: 0,
    };
    for r in 0..a.nrows() {
        let (c, v) = a.row(r);
        let diag = a.get(r, r);
        let mut off = 0.0;
        let mut row_positive = false;
        for (&j, &x) in c.iter().zip(v) {
            if j as usize == r {
                continue;
            }
            off += x.abs();
            if x > tol * diag.abs() {
                s.positive += 1;
                row_positive = true;
                if x / diag > s.worst_ratio {
                    (s.worst_ratio, s.worst_particle) = (x / diag, Some(unknowns[r]));
                }
            }
        }
        if row_positive {
            s.positive_rows += 1;
            flags.positive_offdiagonal[unknowns[r]] = true;
        }
        if diag < off - tol * diag.abs() {
            s.not_dominant += 1;
        } else if diag > off + tol * diag.abs() {
            s.strictly_dominant += 1;
        }
    }
    s
}

/// Item 5 (for a Z-matrix): $A u = 1$ has $u > 0$; a failed solve says no.
fn m_matrix_certificate(solves: &mut Solves) -> bool {
    let ones = vec![1.0; solves.a.nrows()];
    match solves.solve(&ones) {
        Ok(u) => u.iter().all(|&x| x > 0.0),
        Err(_) => false,
    }
}

/// Item 6: the negative entries of $A^{-1}$ and $\min A^{-1}/\max A^{-1}$, up to `limit` rows.
fn inverse_signs(a: &CsrMatrix, limit: usize) -> (Option<usize>, Option<f64>) {
    if a.nrows() > limit || a.nrows() == 0 {
        return (None, None);
    }
    match dense_inverse(a) {
        Some(inv) => {
            let max = inv.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            let min = inv.iter().cloned().fold(f64::INFINITY, f64::min);
            (
                Some(inv.iter().filter(|&&x| x < -1e-14 * max).count()),
                Some(min / max),
            )
        }
        None => (None, None),
    }
}

/// Item 7: the overshoot and undershoot of the solution `x` (g = 0) beyond the Dirichlet data.
fn dmp_violation<const D: usize>(
    cloud: &crate::cloud::ParticleCloud<D>,
    pd: &[f64],
    x: &[f64],
    unknowns: &[usize],
    flags: &mut ParticleFlags,
) -> (f64, f64) {
    let boundary = || {
        (0..cloud.len())
            .filter(|&j| !cloud.is_unknown(j))
            .map(|j| pd[j])
    };
    let bmax = boundary().fold(f64::NEG_INFINITY, f64::max);
    let bmin = boundary().fold(f64::INFINITY, f64::min);
    let (mut over, mut under) = (f64::NEG_INFINITY, f64::NEG_INFINITY);
    for (r, &p) in x.iter().enumerate() {
        over = over.max(p - bmax);
        under = under.max(bmin - p);
        if p > bmax + 1e-10 || p < bmin - 1e-10 {
            flags.dmp_violation[unknowns[r]] = true;
        }
    }
    (over, under)
}

/// Item 7, second test: the column of $A^{-1}$ of the unknown nearest the centre; its
/// negative part over its maximum.
fn source_undershoot<const D: usize>(
    cloud: &crate::cloud::ParticleCloud<D>,
    unknowns: &[usize],
    solves: &mut Solves,
    flags: &mut ParticleFlags,
) -> Result<f64> {
    let n = solves.a.nrows();
    if n == 0 {
        return Ok(0.0);
    }
    let c = centre_unknown(cloud, unknowns);
    let mut e = vec![0.0; n];
    e[c] = 1.0;
    let y = solves.solve(&e)?;
    let ymax = y.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    for (r, &v) in y.iter().enumerate() {
        if v < -1e-10 * ymax.abs() {
            flags.dmp_violation[unknowns[r]] = true;
        }
    }
    Ok(undershoot(&y))
}

/// $\max(-\min y, 0) / |\max y|$: the point-source test's figure.
fn undershoot(y: &[f64]) -> f64 {
    let ymax = y.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let ymin = y.iter().cloned().fold(f64::INFINITY, f64::min);
    (-ymin).max(0.0) / ymax.abs().max(f64::MIN_POSITIVE)
}

/// Item 7 by the flux-corrected solve of the rows `l`: random data `pd` with $g = 0$, and the
/// unit source at the unknown nearest the centre with $p_D = 0$.
fn limited_checks<const D: usize>(
    d: &Discretisation<'_, D>,
    l: &CsrMatrix,
    pd: &[f64],
    solver: SolverKind,
) -> Result<LimitedChecks> {
    let cloud = d.cloud;
    let zero = vec![0.0; cloud.len()];
    let solve = |base: &[f64], dirichlet: &[f64]| {
        let system = UnrestrictedSystem {
            rows: l,
            cloud,
            base,
            dirichlet,
        };
        system.solve(solver, &LimiterParams::default())
    };
    let (sys, x, _, dmp) = solve(&zero, pd)?;
    let mut scratch = ParticleFlags {
        dmp_violation: vec![false; cloud.len()],
        ..ParticleFlags::default()
    };
    let (over, under) = dmp_violation(cloud, pd, &x, &sys.unknowns, &mut scratch);
    let mut e = zero.clone();
    e[sys.unknowns[centre_unknown(cloud, &sys.unknowns)]] = 1.0;
    let (_, y, _, source) = solve(&e, &zero)?;
    Ok(LimitedChecks {
        rows_with_negative_couplings: dmp.rows_with_negative_couplings,
        dmp_max_violation: over.max(under).max(0.0),
        dmp_picard_iterations: dmp.picard_iterations,
        dmp_limited_rows: dmp.limited_rows,
        source_undershoot: undershoot(&y),
        source_picard_iterations: source.picard_iterations,
        source_limited_rows: source.limited_rows,
    })
}

/// The position among `unknowns` of the unknown nearest the centre of the domain's box.
fn centre_unknown<const D: usize>(
    cloud: &crate::cloud::ParticleCloud<D>,
    unknowns: &[usize],
) -> usize {
    let centre: [f64; D] =
        std::array::from_fn(|k| 0.5 * (cloud.domain.min[k] + cloud.domain.max[k]));
    let distance = |r: usize| {
        crate::geometry::norm(&crate::geometry::sub(
            &cloud.positions[unknowns[r]],
            &centre,
        ))
    };
    (0..unknowns.len())
        .min_by(|&r, &q| distance(r).total_cmp(&distance(q)))
        .unwrap_or(0)
}

/// Seibold's rows without a positive stencil (flagged) and those that needed a wider
/// neighbourhood.
fn seibold_rows<const D: usize>(
    d: &Discretisation<'_, D>,
    flags: &mut ParticleFlags,
) -> (usize, usize) {
    let Some(s) = &d.ctx.seibold else {
        return (0, 0);
    };
    for (i, st) in s.status.iter().enumerate() {
        flags.infeasible_stencil[i] = *st == crate::scheme::mfd::StencilStatus::LeastSquares;
    }
    (s.infeasible_rows(), s.widened_rows())
}

/// The analysis's solves with one matrix: [`MonotoneParams::solver`], with the AMG built from
/// the spherical part where that solver wants it, set up at the first solve and reused by the
/// others (the same results as a set-up per solve); keeps what each solve reported.
struct Solves<'a> {
    solver: SolverKind,
    a: &'a CsrMatrix,
    spherical: Option<&'a CsrMatrix>,
    prepared: Option<crate::solve::Prepared<'a>>,
    done: Vec<SolveInfo>,
}

impl Solves<'_> {
    fn solve(&mut self, b: &[f64]) -> Result<Vec<f64>> {
        let prepared = match self.prepared.take() {
            Some(p) => p,
            None => crate::solve::Prepared::new(self.solver, self.a, self.spherical.cloned())?,
        };
        let solved = prepared.solve(b);
        self.prepared = Some(prepared);
        let (x, info) = solved?;
        self.done.push(info);
        Ok(x)
    }

    /// Returns [`Solves::summary`] and frees the solver's set-up (with `self`).
    fn finish(self) -> String {
        self.summary()
    }

    /// `auto: gmres+amg (AMG of the spherical part), residual ≤ 3.1e-14` (the last solver's
    /// name, the largest residual).
    fn summary(&self) -> String {
        let Some(last) = self.done.last() else {
            return String::new();
        };
        let worst = self.done.iter().map(|i| i.residual).fold(0.0, f64::max);
        format!("{}, residual <= {worst:.1e}", last.solver)
    }
}

/// The restricted matrix of one part of the scheme; the spherical part keeps the flux
/// particles' boundary rows (`flux`), the deviatoric part has none.
fn assemble_part<const D: usize, S: Scheme<D>>(
    s: &S,
    d: &Discretisation<'_, D>,
    flux: &[FluxRow<D>],
    pd: &[f64],
    zero: &[f64],
) -> CsrMatrix {
    restricted_rows(s, d.ctx, d.cloud, &d.problem.mobility, flux, zero, pd).matrix
}

/// Unknowns that cannot reach, along the directed graph of $A$, a row coupled to a Dirichlet
/// particle (reverse breadth-first search from those rows).
fn unconnected(a: &CsrMatrix, l: &CsrMatrix, is_unknown: impl Fn(usize) -> bool) -> usize {
    let n = a.nrows();
    // the reverse graph: row j of A^T lists the rows whose equations use unknown j (its
    // diagonal entry is a self-loop, which the search skips as already seen)
    let reverse = crate::linalg::transpose(a);
    let mut seen = vec![false; n];
    let mut queue: Vec<usize> = (0..n)
        .filter(|&r| {
            let (c, v) = l.row(r);
            c.iter()
                .zip(v)
                .any(|(&j, &x)| !is_unknown(j as usize) && x != 0.0)
        })
        .collect();
    for &r in &queue {
        seen[r] = true;
    }
    while let Some(r) = queue.pop() {
        for &p in reverse.row(r).0 {
            if !seen[p as usize] {
                seen[p as usize] = true;
                queue.push(p as usize);
            }
        }
    }
    seen.iter().filter(|s| !**s).count()
}

fn bouchon<const D: usize>(
    d: &Discretisation<'_, D>,
    a_s: &CsrMatrix,
    pd: &[f64],
    zero: &[f64],
    params: &MonotoneParams,
) -> Result<Bouchon> {
    let threshold = params.eta_threshold;
    let flux = &d.problem.boundary.rows;
    let no_rows: Vec<FluxRow<D>> = flux
        .iter()
        .map(|r| FluxRow {
            alpha: 0.0,
            normal: [0.0; D],
            ..*r
        })
        .collect();
    let a_d = assemble_part(&TwoStepDeviatoric, d, &no_rows, pd, zero);
    let mut m = f64::INFINITY;
    let (mut eta_raw, mut eta_thr) = (1.0_f64, 1.0_f64);
    for r in 0..a_s.nrows() {
        let diag = a_s.get(r, r).abs();
        m = m.min(diag);
        let (c, v) = a_s.row(r);
        for (&j, &x) in c.iter().zip(v) {
            if j as usize != r && x != 0.0 {
                eta_raw = eta_raw.max(diag / x.abs());
                if x.abs() >= threshold * diag {
                    eta_thr = eta_thr.max(diag / x.abs());
                }
            }
        }
    }
    let norm = (0..a_d.nrows())
        .map(|r| a_d.row(r).1.iter().map(|x| x.abs()).sum::<f64>())
        .fold(0.0, f64::max);
    let spherical_positive_offdiagonals = (0..a_s.nrows())
        .map(|r| {
            let diag = a_s.get(r, r).abs();
            let (c, v) = a_s.row(r);
            c.iter()
                .zip(v)
                .filter(|(&j, &x)| j as usize != r && x > 1e-12 * diag)
                .count()
        })
        .sum();
    let spherical_m_matrix = (spherical_positive_offdiagonals == 0).then(|| {
        let ones = vec![1.0; a_s.nrows()];
        crate::solve::Prepared::new(params.solver, a_s, None)
            .and_then(|p| p.solve(&ones))
            .is_ok_and(|(u, _)| u.iter().all(|&x| x > 0.0))
    });
    Ok(Bouchon {
        m_spherical: m,
        eta_raw,
        eta_thresholded: eta_thr,
        perturbation_norm: norm,
        ratio: norm / m,
        spherical_positive_offdiagonals,
        spherical_m_matrix,
    })
}

#[cfg(test)]
mod tests {
    use super::unconnected;
    use crate::linalg::CsrMatrix;

    /// Rows 0-2 reach row 0, which is coupled to the Dirichlet column 5 (row 2 only through
    /// row 1: the graph is directed); rows 3 and 4 only reach each other.
    #[test]
    fn unknowns_that_cannot_reach_a_dirichlet_row_are_counted() {
        let row = |c: &[u32]| (c.to_vec(), vec![1.0; c.len()]);
        let a = CsrMatrix::from_rows(
            vec![
                row(&[0]),
                row(&[0, 1]),
                row(&[1, 2]),
                row(&[3, 4]),
                row(&[3, 4]),
            ],
            5,
        );
        let mut l_rows: Vec<_> = (0..5)
            .map(|r| a.row(r))
            .map(|(c, v)| (c.to_vec(), v.to_vec()))
            .collect();
        l_rows[0].0.push(5);
        l_rows[0].1.push(-1.0);
        let l = CsrMatrix::from_rows(l_rows.clone(), 6);
        assert_eq!(unconnected(&a, &l, |j| j < 5), 2);
        // a zero coupling to the Dirichlet column connects nothing
        l_rows[0].1[1] = 0.0;
        let l = CsrMatrix::from_rows(l_rows, 6);
        assert_eq!(unconnected(&a, &l, |j| j < 5), 5);
        // with row 3 depending on row 2, rows 3 and 4 reach row 0 through it
        let a2 = CsrMatrix::from_rows(
            vec![
                row(&[0]),
                row(&[0, 1]),
                row(&[1, 2]),
                row(&[2, 3, 4]),
                row(&[3, 4]),
            ],
            5,
        );
        let l2 = CsrMatrix::from_rows(
            (0..5)
                .map(|r| {
                    let (c, v) = a2.row(r);
                    let (mut c, mut v) = (c.to_vec(), v.to_vec());
                    if r == 0 {
                        c.push(5);
                        v.push(-1.0);
                    }
                    (c, v)
                })
                .collect(),
            6,
        );
        assert_eq!(unconnected(&a2, &l2, |j| j < 5), 0);
    }
}
