//! A cloud split among ranks: the partition (count-balanced ranges of the Morton curve), each
//! rank's halo (the ghost particles within the reach of its rows), and the rows a rank
//! assembles, their columns numbered by global unknown ids that are contiguous per rank (the
//! layout of hypre's IJ interface).
//!
//! Two ways to a rank's part: [`Partition`] and [`local_cloud`] cut it from the whole cloud
//! (any cloud: shaped, graded); [`LatticePartition`] and [`generated_local_cloud`] generate
//! it alone on a box lattice, so that no rank holds the whole cloud. Nothing here passes
//! messages, so the split can be tested against the serial assembly without MPI; the crate
//! `anisph-mpi` does the communication (the ids of a generated part's ghosts, the solve).
//!
//! **The reach.** Let $r$ = support $\cdot\, h_{\max}$, the longest neighbour pair. An operator
//! row at a particle $K$ (its gradient, a flux row's gradient, its spherical row) reads the
//! particles within one *step* of $K$, a step being $2r$: the neighbours, or for a row refitted
//! on a widened neighbourhood (`operators::quadratic`) the neighbours' neighbours within twice
//! the support; its weights are computed from those particles' positions and volumes only. A
//! row of a scheme without a deviatoric part is such a row: one step. The deviatoric part
//! applies a gradient row at $I$ and then the gradient row at each of its columns: two steps.
//! A rank holds every particle within `hops` steps of one of its own ([`local_cloud`]), so
//! every particle its rows read is held, with every particle the weights at the intermediate
//! particles are computed from: a missing ghost is impossible, not unlikely. The bound is
//! asserted on the local operators ([`owned_rows_of`] measures the longest step).
//!
//! **Known difference.** Whether the deviatoric part is assembled is decided from the tensor at
//! the particles a rank holds: on a rank whose particles all see an isotropic tensor while the
//! medium is anisotropic elsewhere, the rows omit the deviatoric part's entries, which are zero
//! there (same values, fewer stored zeros than the serial matrix).

use crate::analysis::convergence::{with_cloud_discretisation, Setup, SupportCheck};
use crate::analysis::norms::{l2_sums, max_parts, ErrorParts};
use crate::assembly::{assemble_rows, Discretisation};
use crate::cloud::{
    lattice_subset, morton_order, Distribution, LatticeNodes, ParticleCloud, ParticleKind, Surface,
};
use crate::error::{Error, Result};
use crate::geometry::Point;
use crate::kernel::Kernel;
use crate::linalg::CsrMatrix;
use crate::scheme::SchemeKind;
use rayon::prelude::*;

/// The owner of each particle and the global unknown ids.
#[derive(Clone, Debug)]
pub struct Partition {
    /// The particles in rank order: rank `r` owns `order[starts[r]..starts[r + 1]]`, in Morton
    /// order.
    pub order: Vec<u32>,
    /// `ranks + 1` offsets into `order`.
    pub starts: Vec<usize>,
    /// Per particle, its unknown's global id (rank `r`'s are
    /// `unknown_starts[r]..unknown_starts[r + 1]`, in `order`), `u32::MAX` for a Dirichlet
    /// particle.
    pub unknown_id: Vec<u32>,
    /// `ranks + 1` offsets of the unknown ids.
    pub unknown_starts: Vec<usize>,
}

impl Partition {
    /// Splits `cloud` into `ranks` ranges of the Morton curve whose particle counts differ by at
    /// most one.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for zero ranks or more ranks than particles.
    pub fn new<const D: usize>(cloud: &ParticleCloud<D>, ranks: usize) -> Result<Self> {
        let n = cloud.len();
        if ranks == 0 || ranks > n {
            return Err(Error::parameter(
                "ranks",
                format!("{ranks} ranks for {n} particles: need 1 to {n}"),
            ));
        }
        let order = morton_order(&cloud.positions);
        let starts: Vec<usize> = (0..=ranks).map(|r| r * n / ranks).collect();
        let mut unknown_id = vec![u32::MAX; n];
        let mut unknown_starts = vec![0usize; ranks + 1];
        let mut next = 0u32;
        for r in 0..ranks {
            for &i in &order[starts[r]..starts[r + 1]] {
                if cloud.is_unknown(i as usize) {
                    unknown_id[i as usize] = next;
                    next += 1;
                }
            }
            unknown_starts[r + 1] = next as usize;
        }
        Ok(Self {
            order,
            starts,
            unknown_id,
            unknown_starts,
        })
    }

    /// The number of ranks.
    pub fn ranks(&self) -> usize {
        self.starts.len() - 1
    }

    /// The particles rank `rank` owns, in Morton order.
    pub fn owned(&self, rank: usize) -> &[u32] {
        &self.order[self.starts[rank]..self.starts[rank + 1]]
    }

    /// The number of unknowns.
    pub fn total_unknowns(&self) -> usize {
        self.unknown_starts[self.ranks()]
    }
}

/// The operator steps a row of `scheme` reads (see the module's text).
///
/// # Errors
/// [`Error::InvalidParameter`] for `seibold`, whose stencils come from a widening search
/// without a fixed bound.
pub fn reach_hops(scheme: SchemeKind) -> Result<usize> {
    match scheme {
        SchemeKind::Seibold => Err(Error::parameter(
            "scheme",
            "seibold is not distributed: its stencil search widens without a fixed bound, so no halo is sure to hold its candidates; use lukyanov-vuik or lv-tensor",
        )),
        s if s.has_deviatoric() => Ok(2),
        _ => Ok(1),
    }
}

/// The longest operator step on `cloud` with a kernel of support `support` (in smoothing
/// lengths): twice the largest pair radius (a widened fit reaches the neighbours' neighbours
/// within twice the support).
pub fn step_bound<const D: usize>(cloud: &ParticleCloud<D>, support: f64) -> f64 {
    let h_max = match &cloud.smoothing_lengths {
        Some(h) => h.iter().fold(0.0_f64, |a, &b| a.max(b)),
        None => cloud.smoothing_length,
    };
    2.0 * support * h_max
}

/// One rank's particles: its own and the ghosts within the reach of its rows.
#[derive(Clone, Debug)]
pub struct LocalCloud<const D: usize> {
    /// Owned and ghost particles, in ascending global index (so that every neighbour row is
    /// in the serial run's order, and sums run in the same order).
    pub cloud: ParticleCloud<D>,
    /// The global index of each local particle.
    pub global: Vec<u32>,
    /// The local indices of the owned particles, in the partition's (Morton) order.
    pub owned: Vec<usize>,
    /// The distance it holds ghosts to.
    pub reach: f64,
    /// The rank.
    pub rank: usize,
    /// Per local particle, its unknown's global id (`u32::MAX` for a Dirichlet particle, and
    /// until numbered: [`LocalCloud::number_owned`], [`LocalCloud::number_ghosts`]).
    pub ids: Vec<u32>,
    /// The global id of this rank's first unknown (its ids are `first_id..` in `owned`'s order).
    pub first_id: usize,
    /// One past the global id of this rank's last unknown.
    pub end_id: usize,
    /// The number of unknowns over all ranks.
    pub total_unknowns: usize,
}

impl<const D: usize> LocalCloud<D> {
    /// The number of ghost particles.
    pub fn ghosts(&self) -> usize {
        self.cloud.len() - self.owned.len()
    }

    /// The number of owned unknowns.
    pub fn owned_unknown_count(&self) -> usize {
        self.owned
            .iter()
            .filter(|&&i| self.cloud.is_unknown(i))
            .count()
    }

    /// Numbers the owned unknowns `first..` in `owned`'s order, out of `total` unknowns (the
    /// ghosts' ids stay unassigned until [`LocalCloud::number_ghosts`]).
    pub fn number_owned(&mut self, first: usize, total: usize) {
        self.ids = vec![u32::MAX; self.cloud.len()];
        let mut next = first as u32;
        for &i in &self.owned {
            if self.cloud.is_unknown(i) {
                self.ids[i] = next;
                next += 1;
            }
        }
        (self.first_id, self.end_id, self.total_unknowns) = (first, next as usize, total);
    }

    /// Gives each ghost unknown the id `ghost_id` returns for its global particle index.
    pub fn number_ghosts(&mut self, ghost_id: impl Fn(u32) -> u32) {
        for (i, _) in ghost_unknowns(self) {
            self.ids[i] = ghost_id(self.global[i]);
        }
    }

    /// The global id of the owned unknown at global particle `g`, `u32::MAX` if `g` is not
    /// an owned unknown (what a rank answers to another's request for a ghost's id).
    pub fn owned_id_of(&self, g: u32) -> u32 {
        let own = self.first_id..self.end_id;
        match self.global.binary_search(&g) {
            Ok(i) if own.contains(&(self.ids[i] as usize)) => self.ids[i],
            _ => u32::MAX,
        }
    }
}

/// Rank `rank`'s part of `cloud`: its particles and every other within `reach` of one of them,
/// numbered by `partition`.
pub fn local_cloud<const D: usize>(
    cloud: &ParticleCloud<D>,
    partition: &Partition,
    rank: usize,
    reach: f64,
) -> LocalCloud<D> {
    let mut local = hold(cloud, |i| i as u32, partition.owned(rank), reach, rank);
    local.number_owned(partition.unknown_starts[rank], partition.total_unknowns());
    local.number_ghosts(|g| partition.unknown_id[g as usize]);
    local
}

/// The particles `owned` of `cloud` (in the partition's order) and every other within `reach`
/// of one of them, ascending in the global index `global_of` gives (ids not yet assigned).
fn hold<const D: usize>(
    cloud: &ParticleCloud<D>,
    global_of: impl Fn(usize) -> u32,
    owned: &[u32],
    reach: f64,
    rank: usize,
) -> LocalCloud<D> {
    let mut keep = vec![false; cloud.len()];
    for &i in owned {
        keep[i as usize] = true;
    }
    for i in within_reach(&cloud.positions, owned, reach) {
        keep[i] = true;
    }
    let kept: Vec<u32> = (0..cloud.len() as u32)
        .filter(|&i| keep[i as usize])
        .collect();
    let mut local_of = vec![u32::MAX; cloud.len()];
    for (k, &i) in kept.iter().enumerate() {
        local_of[i as usize] = k as u32;
    }
    LocalCloud {
        cloud: subset(cloud, &kept),
        owned: owned
            .iter()
            .map(|&i| local_of[i as usize] as usize)
            .collect(),
        global: kept.iter().map(|&i| global_of(i as usize)).collect(),
        reach,
        rank,
        ids: Vec::new(),
        first_id: 0,
        end_id: 0,
        total_unknowns: 0,
    }
}

/// The offsets of a cell's $3^D$ neighbours and itself, each coordinate −1, 0 or 1.
fn neighbour_offsets<const D: usize>() -> Vec<[i64; D]> {
    (0..3usize.pow(D as u32))
        .map(|m| std::array::from_fn(|k| ((m / 3usize.pow(k as u32)) % 3) as i64 - 1))
        .collect()
}

/// The particles not in `owned` within `reach` of one that is, by cells of side `reach`.
fn within_reach<const D: usize>(positions: &[Point<D>], owned: &[u32], reach: f64) -> Vec<usize> {
    use std::collections::HashMap;
    let cell =
        |p: &Point<D>| -> [i64; D] { std::array::from_fn(|k| (p[k] / reach).floor() as i64) };
    let mut cells: HashMap<[i64; D], Vec<u32>> = HashMap::new();
    for &i in owned {
        cells
            .entry(cell(&positions[i as usize]))
            .or_default()
            .push(i);
    }
    let mut is_owned = vec![false; positions.len()];
    for &i in owned {
        is_owned[i as usize] = true;
    }
    let r2 = reach * reach;
    let offsets = neighbour_offsets::<D>();
    let near = |q: &Point<D>| {
        let c = cell(q);
        offsets.iter().any(|o| {
            let key: [i64; D] = std::array::from_fn(|k| c[k] + o[k]);
            cells.get(&key).is_some_and(|list| {
                list.iter().any(|&i| {
                    let p = &positions[i as usize];
                    (0..D).map(|k| (p[k] - q[k]).powi(2)).sum::<f64>() <= r2
                })
            })
        })
    };
    (0..positions.len())
        .filter(|&i| !is_owned[i] && near(&positions[i]))
        .collect()
}

/// The particles `keep` (ascending) of `cloud`, with all their per-particle data.
fn subset<const D: usize>(cloud: &ParticleCloud<D>, keep: &[u32]) -> ParticleCloud<D> {
    let pick = |i: &u32| *i as usize;
    ParticleCloud {
        positions: keep.iter().map(|i| cloud.positions[pick(i)]).collect(),
        volumes: keep.iter().map(|i| cloud.volumes[pick(i)]).collect(),
        kinds: keep.iter().map(|i| cloud.kinds[pick(i)]).collect(),
        faces: keep.iter().map(|i| cloud.faces[pick(i)]).collect(),
        domain: cloud.domain,
        spacing: cloud.spacing,
        smoothing_length: cloud.smoothing_length,
        smoothing_lengths: cloud
            .smoothing_lengths
            .as_ref()
            .map(|h| keep.iter().map(|i| h[pick(i)]).collect()),
        surface: cloud.surface.as_ref().map(|s| Surface {
            names: s.names.clone(),
            normals: keep.iter().map(|i| s.normals[pick(i)]).collect(),
            areas: keep.iter().map(|i| s.areas[pick(i)]).collect(),
        }),
    }
}

/// The rows one rank assembles.
#[derive(Clone, Debug)]
pub struct OwnedRows {
    /// The global id of the first row (the rows are `first..first + matrix.nrows()`).
    pub first: usize,
    /// The owned unknowns' rows, columns by global id (ascending within a row).
    pub matrix: CsrMatrix,
    /// Their right-hand sides.
    pub rhs: Vec<f64>,
    /// The global particle index of each row.
    pub particles: Vec<u32>,
    /// Owned and ghost particle counts.
    pub owned: usize,
    /// See `owned`.
    pub ghosts: usize,
}

/// Checks that `setup` on `cloud` can be distributed: no point file, no wells, not pure
/// Neumann, not `seibold` (see [`reach_hops`]).
///
/// # Errors
/// [`Error::InvalidParameter`] naming what is not distributed.
pub fn check_distributable<const D: usize>(
    setup: &Setup<D>,
    cloud: &ParticleCloud<D>,
) -> Result<()> {
    reach_hops(setup.scheme)?;
    let refuse = |what: &str| Err(Error::parameter("distributed", what.to_string()));
    if setup.cloud.is_some() {
        return refuse("a point file is not distributed yet: every rank would need its own rows of it; generate the cloud from the case ([particles])");
    }
    if !setup.problem.wells.is_empty() {
        return refuse("wells are not distributed yet: a well's spreading is normalised over every particle of its bump, which may span ranks");
    }
    if cloud.kinds.iter().all(|&k| k != ParticleKind::Dirichlet) {
        return refuse("a problem without Dirichlet particles is not distributed: a pure-Neumann problem's zero-mean constraint couples every unknown");
    }
    Ok(())
}

/// The halo's reach for `setup` on `cloud` and the operator step it is built from.
///
/// # Errors
/// As [`check_distributable`].
pub fn reach<const D: usize>(setup: &Setup<D>, cloud: &ParticleCloud<D>) -> Result<(f64, f64)> {
    check_distributable(setup, cloud)?;
    let step = step_bound(cloud, setup.kernel.support());
    Ok((
        reach_hops(setup.scheme)? as f64 * step * (1.0 + 1e-12),
        step,
    ))
}

/// Rank `rank`'s rows of the system of `setup` on `cloud` (the whole cloud, kinds set, as
/// [`crate::analysis::convergence::particles`] returns it): [`local_cloud`], its
/// discretisation and [`owned_rows_of`].
///
/// # Errors
/// As [`check_distributable`]; as the discretisation of the local cloud.
pub fn owned_rows<const D: usize>(
    setup: &Setup<D>,
    cloud: &ParticleCloud<D>,
    partition: &Partition,
    rank: usize,
) -> Result<OwnedRows> {
    let (reach, step) = reach(setup, cloud)?;
    let local = local_cloud(cloud, partition, rank, reach);
    with_cloud_discretisation(
        setup,
        &local.cloud,
        SupportCheck::Among(&local.owned),
        |d| owned_rows_of(d, &local, step),
    )
}

/// The owned unknowns of `local` (local indices, in the partition's order).
pub fn owned_unknowns<const D: usize>(local: &LocalCloud<D>) -> Vec<usize> {
    local
        .owned
        .iter()
        .copied()
        .filter(|&i| local.cloud.is_unknown(i))
        .collect()
}

/// The rows of `local`'s owned unknowns, from the discretisation `d` of `local.cloud`, built
/// with operator steps at most `step` long; columns by the global ids of `local.ids`.
///
/// # Errors
/// [`Error::InvalidParameter`] if a local operator step is longer than `step` (the halo would
/// not be sure to hold every particle the rows read).
pub fn owned_rows_of<const D: usize>(
    d: &Discretisation<'_, D>,
    local: &LocalCloud<D>,
    step: f64,
) -> Result<OwnedRows> {
    let owned = owned_unknowns(local);
    check_steps(d, &owned, step)?;
    let (rows, rhs) = assemble_rows(&d.scheme, d.ctx, d.cloud, d.problem, &owned);
    let unknowns = d.cloud.unknowns();
    let id_of = |c: u32| local.ids[unknowns[c as usize]];
    // columns by global id, sorted within each row (the ids run in the partition's order)
    let (matrix, _) =
        CsrMatrix::par_build_with(rows.nrows(), local.total_unknowns, |r, cols, vals| {
            let (c, v) = rows.row(r);
            let mut order: Vec<usize> = (0..c.len()).collect();
            order.sort_unstable_by_key(|&k| id_of(c[k]));
            cols.extend(order.iter().map(|&k| id_of(c[k])));
            vals.extend(order.iter().map(|&k| v[k]));
        });
    Ok(OwnedRows {
        first: local.first_id,
        matrix,
        rhs,
        particles: owned.iter().map(|&i| local.global[i]).collect(),
        owned: local.owned.len(),
        ghosts: local.ghosts(),
    })
}

/// The ghost unknowns of `local`: local index and global id of each, ascending local index.
pub fn ghost_unknowns<const D: usize>(local: &LocalCloud<D>) -> Vec<(usize, u32)> {
    let own = local.first_id..local.end_id;
    (0..local.cloud.len())
        .filter(|&i| local.cloud.is_unknown(i) && !own.contains(&(local.ids[i] as usize)))
        .map(|i| (i, local.ids[i]))
        .collect()
}

/// The pressure at every particle of `local`: the Dirichlet data, `owned_values` at its owned
/// unknowns ([`owned_unknowns`]' order) and `ghost_values` at [`ghost_unknowns`].
pub fn local_pressure<const D: usize>(
    d: &Discretisation<'_, D>,
    local: &LocalCloud<D>,
    owned_values: &[f64],
    ghosts: &[(usize, u32)],
    ghost_values: &[f64],
) -> Vec<f64> {
    let mut p = d.problem.dirichlet.clone();
    for (&i, &v) in owned_unknowns(local).iter().zip(owned_values) {
        p[i] = v;
    }
    for (&(i, _), &v) in ghosts.iter().zip(ghost_values) {
        p[i] = v;
    }
    p
}

/// The parts of the pressure and velocity errors over `local`'s owned unknowns (`pressure`
/// and `velocity` at every local particle, the latter from
/// [`crate::analysis::convergence::velocity_of`]): the
/// errors of [`crate::analysis::run_level`] once the parts of every rank are combined.
/// `None` without an exact solution.
pub fn owned_errors<const D: usize>(
    d: &Discretisation<'_, D>,
    local: &LocalCloud<D>,
    pressure: &[f64],
    velocity: &[crate::geometry::Vector<D>],
) -> Option<OwnedErrors> {
    let (pe, ue) = (
        d.problem.exact_pressure.as_ref()?,
        d.problem.exact_velocity.as_ref()?,
    );
    let owned = owned_unknowns(local);
    let uh: Vec<f64> = velocity.iter().flatten().copied().collect();
    let ux: Vec<f64> = ue.iter().flatten().copied().collect();
    let v = &d.cloud.volumes;
    Some(OwnedErrors {
        p_l2: l2_sums(pressure, pe, v, &owned, 1),
        p_max: max_parts(pressure, pe, &owned, 1),
        u_l2: l2_sums(&uh, &ux, v, &owned, D),
        u_max: max_parts(&uh, &ux, &owned, D),
    })
}

/// One rank's parts of the errors (see [`owned_errors`]).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct OwnedErrors {
    /// Pressure, $L^2$.
    pub p_l2: ErrorParts,
    /// Pressure, max.
    pub p_max: ErrorParts,
    /// Velocity, $L^2$.
    pub u_l2: ErrorParts,
    /// Velocity, max.
    pub u_max: ErrorParts,
}

impl OwnedErrors {
    /// $(e_p, e_{p,\max}, e_u, e_{u,\max})$.
    pub fn errors(self) -> [f64; 4] {
        [
            self.p_l2.ratio_l2(),
            self.p_max.ratio_max(),
            self.u_l2.ratio_l2(),
            self.u_max.ratio_max(),
        ]
    }

    /// As eight numbers (for a reduction over ranks), and back with [`OwnedErrors::from_array`].
    pub fn to_array(self) -> [f64; 8] {
        let p = |e: ErrorParts| [e.num, e.den];
        let [a, b, c, d] = [p(self.p_l2), p(self.p_max), p(self.u_l2), p(self.u_max)];
        [a[0], a[1], b[0], b[1], c[0], c[1], d[0], d[1]]
    }

    /// See [`OwnedErrors::to_array`].
    pub fn from_array(a: [f64; 8]) -> Self {
        let e = |k: usize| ErrorParts {
            num: a[k],
            den: a[k + 1],
        };
        Self {
            p_l2: e(0),
            p_max: e(2),
            u_l2: e(4),
            u_max: e(6),
        }
    }
}

/// The measured operator steps at the owned unknowns and their neighbours against `bound`.
fn check_steps<const D: usize>(
    d: &Discretisation<'_, D>,
    owned: &[usize],
    bound: f64,
) -> Result<()> {
    let nl = d.ctx.ops.neighbours;
    let x = &d.cloud.positions;
    let dist = |a: usize, b: usize| {
        (0..D)
            .map(|k| (x[a][k] - x[b][k]).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    let step_from = |k: usize| {
        let (cols, _) = d.ctx.gradient_row(k);
        cols.iter()
            .chain(nl.row(k))
            .fold(0.0_f64, |m, &c| m.max(dist(k, c as usize)))
    };
    // the owned unknowns and the particles their first step reaches, each once
    let mut reached = vec![false; d.cloud.len()];
    for &i in owned {
        reached[i] = true;
        let (cols, _) = d.ctx.gradient_row(i);
        for &j in cols.iter().chain(nl.row(i)) {
            reached[j as usize] = true;
        }
    }
    let longest = (0..d.cloud.len())
        .into_par_iter()
        .filter(|&k| reached[k])
        .map(step_from)
        .reduce(|| 0.0, f64::max);
    if longest > bound {
        return Err(Error::parameter(
            "distributed",
            format!("an operator step of {longest:.3e} exceeds the halo's bound {bound:.3e}: the halo would miss particles (a bug; please report it)"),
        ));
    }
    Ok(())
}

/// The rows of every rank put back in the serial numbering (unknowns by ascending particle
/// index): what a gathered distributed assembly is compared with. `parts` must hold every
/// unknown's row once (their `particles` say whose).
pub fn gather_serial(parts: &[OwnedRows]) -> (CsrMatrix, Vec<f64>) {
    let n: usize = parts.iter().map(|p| p.matrix.nrows()).sum();
    // (particle, id) of every row, by particle: the serial index is the place in that order
    let mut by_particle: Vec<(u32, usize)> = parts
        .iter()
        .flat_map(|p| {
            p.particles
                .iter()
                .enumerate()
                .map(move |(r, &g)| (g, p.first + r))
        })
        .collect();
    by_particle.sort_unstable();
    let mut serial_of_id = vec![u32::MAX; n];
    for (s, &(_, id)) in by_particle.iter().enumerate() {
        serial_of_id[id] = s as u32;
    }
    let mut rows: Vec<(Vec<u32>, Vec<f64>)> = vec![(Vec::new(), Vec::new()); n];
    let mut rhs = vec![0.0; n];
    for part in parts {
        for r in 0..part.matrix.nrows() {
            let s = serial_of_id[part.first + r] as usize;
            let (c, v) = part.matrix.row(r);
            let mut e: Vec<(u32, f64)> = c
                .iter()
                .map(|&c| serial_of_id[c as usize])
                .zip(v.iter().copied())
                .collect();
            e.sort_unstable_by_key(|e| e.0);
            rows[s] = e.into_iter().unzip();
            rhs[s] = part.rhs[r];
        }
    }
    (CsrMatrix::from_rows(rows, n), rhs)
}

/// How far gathered rows `(a, b)` are from the serial system `(s, sb)`: the largest difference
/// relative to each serial row's largest entry (a right-hand side relative to itself, or to a
/// thousandth of its row's scale where it is smaller), and whether every row has the serial
/// pattern (rows of another pattern are left out of the difference).
pub fn difference_from_serial(s: &CsrMatrix, sb: &[f64], a: &CsrMatrix, b: &[f64]) -> (f64, bool) {
    if s.nrows() != a.nrows() {
        return (f64::INFINITY, false);
    }
    let (mut worst, mut same) = (0.0_f64, true);
    for r in 0..s.nrows() {
        let ((c0, v0), (c1, v1)) = (s.row(r), a.row(r));
        if c0 != c1 {
            same = false;
            continue;
        }
        let scale = v0.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        for (x, y) in v0.iter().zip(v1) {
            worst = worst.max((x - y).abs() / scale);
        }
        worst = worst.max((sb[r] - b[r]).abs() / sb[r].abs().max(scale * 1e-3));
    }
    (worst, same)
}

/// A box lattice split among ranks without generating it: count-balanced ranges of the Morton
/// curve of the node coordinates (not of the positions, which a jitter moves), so that a rank
/// finds its particles, and the owner of any particle, from the lattice alone. What each rank
/// of a distributed run on a generated box uses ([`generated_local_cloud`]): no rank ever
/// holds the whole cloud, or an array over it.
#[derive(Clone, Debug)]
pub struct LatticePartition<const D: usize> {
    /// The lattice.
    pub nodes: LatticeNodes<D>,
    /// Bits per axis of the keys.
    bits: u32,
    /// `ranks + 1` keys: rank `r` owns the nodes whose keys lie in `bounds[r]..bounds[r + 1]`.
    pub bounds: Vec<u128>,
}

impl<const D: usize> LatticePartition<D> {
    /// `nodes` split into `ranks` ranges whose counts differ by at most one.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for zero ranks or more ranks than nodes.
    pub fn new(nodes: LatticeNodes<D>, ranks: usize) -> Result<Self> {
        let n = nodes.total;
        if ranks == 0 || ranks > n {
            return Err(Error::parameter(
                "ranks",
                format!("{ranks} ranks for {n} particles: need 1 to {n}"),
            ));
        }
        let widest = nodes.cells.iter().map(|&c| c + 1).max().unwrap_or(1);
        let bits = widest.next_power_of_two().trailing_zeros();
        let mut p = Self {
            nodes,
            bits,
            bounds: Vec::new(),
        };
        let end = 1u128 << (bits as usize * D);
        p.bounds = (0..=ranks)
            .map(|r| {
                let target = (r * n / ranks) as u64;
                // the least key with `target` nodes below it
                let (mut lo, mut hi) = (0u128, end);
                while lo < hi {
                    let mid = lo + (hi - lo) / 2;
                    match p.count_below(mid) < target {
                        true => lo = mid + 1,
                        false => hi = mid,
                    }
                }
                lo
            })
            .collect();
        Ok(p)
    }

    fn key(&self, c: [usize; D]) -> u128 {
        crate::cloud::order::interleave(c.map(|v| v as u64), self.bits) as u128
    }

    /// The nodes in the box of side $2^\ell$ at `o` (aligned), and its keys.
    fn block(&self, level: u32, o: [usize; D]) -> (u64, std::ops::Range<u128>) {
        let side = 1usize << level;
        let inside = (0..D)
            .map(|k| (self.nodes.cells[k] + 1).saturating_sub(o[k]).min(side) as u64)
            .product();
        let lo = self.key(o);
        (inside, lo..lo + (1u128 << (level as usize * D)))
    }

    fn children(level: u32, o: [usize; D]) -> impl Iterator<Item = [usize; D]> {
        let half = 1usize << (level - 1);
        // child c has bit k of c on axis k: ascending c is the Morton order
        (0..1usize << D).map(move |c| std::array::from_fn(|k| o[k] + ((c >> k) & 1) * half))
    }

    /// The number of nodes with keys below `limit`.
    fn count_below(&self, limit: u128) -> u64 {
        fn go<const D: usize>(
            p: &LatticePartition<D>,
            level: u32,
            o: [usize; D],
            limit: u128,
        ) -> u64 {
            let (inside, keys) = p.block(level, o);
            if inside == 0 || keys.start >= limit {
                0
            } else if keys.end <= limit {
                inside
            } else {
                LatticePartition::<D>::children(level, o)
                    .map(|c| go(p, level - 1, c, limit))
                    .sum()
            }
        }
        go(self, self.bits, [0; D], limit)
    }

    /// The particle indices rank `rank` owns, in Morton order.
    pub fn owned(&self, rank: usize) -> Vec<usize> {
        fn go<const D: usize>(
            p: &LatticePartition<D>,
            level: u32,
            o: [usize; D],
            range: &std::ops::Range<u128>,
            out: &mut Vec<usize>,
        ) {
            let (inside, keys) = p.block(level, o);
            if inside == 0 || keys.start >= range.end || keys.end <= range.start {
                return;
            }
            if level == 0 {
                out.push(p.nodes.index(o));
                return;
            }
            for c in LatticePartition::<D>::children(level, o) {
                go(p, level - 1, c, range, out);
            }
        }
        let mut out = Vec::new();
        go(
            self,
            self.bits,
            [0; D],
            &(self.bounds[rank]..self.bounds[rank + 1]),
            &mut out,
        );
        out
    }

    /// The rank that owns particle `idx`.
    pub fn owner(&self, idx: usize) -> usize {
        let key = self.key(self.nodes.coords(idx));
        self.bounds.partition_point(|&b| b <= key) - 1
    }

    /// The particles of other ranks that can lie within `reach` of one of `owned` once moved by
    /// at most `moved` from their nodes: those in the blocks (of `reach + 2 moved` nodes'
    /// spacing) next to a block that holds an owned node. Ascending.
    fn candidates(&self, owned: &[usize], rank: usize, reach: f64, moved: f64) -> Vec<usize> {
        use std::collections::HashSet;
        let dx = self.nodes.dxk.iter().fold(f64::INFINITY, |a, &b| a.min(b));
        let side = ((reach + 2.0 * moved) / dx).ceil().max(1.0) as usize;
        let blocks: HashSet<[usize; D]> = owned
            .iter()
            .map(|&i| self.nodes.coords(i).map(|c| c / side))
            .collect();
        let mut near: HashSet<[usize; D]> = HashSet::new();
        let offsets = neighbour_offsets::<D>();
        for b in &blocks {
            for o in &offsets {
                if (0..D).all(|k| b[k] as i64 + o[k] >= 0) {
                    near.insert(std::array::from_fn(|k| (b[k] as i64 + o[k]) as usize));
                }
            }
        }
        let mut out = Vec::new();
        for b in near {
            let lo: [usize; D] = std::array::from_fn(|k| b[k] * side);
            let count: [usize; D] =
                std::array::from_fn(|k| (self.nodes.cells[k] + 1).saturating_sub(lo[k]).min(side));
            let total: usize = count.iter().product();
            for m in 0..total {
                let mut rest = m;
                let c: [usize; D] = std::array::from_fn(|k| {
                    let v = lo[k] + rest % count[k];
                    rest /= count[k];
                    v
                });
                let idx = self.nodes.index(c);
                if self.owner(idx) != rank {
                    out.push(idx);
                }
            }
        }
        out.sort_unstable();
        out
    }
}

/// The most a particle of `distribution` moves from its node (Euclidean).
fn displacement_bound<const D: usize>(nodes: &LatticeNodes<D>, distribution: Distribution) -> f64 {
    let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    match distribution {
        Distribution::Uniform => 0.0,
        Distribution::Jitter { amplitude, .. } => amplitude * norm(&nodes.dxk),
        Distribution::Smooth { amplitude } => amplitude.abs() * norm(&nodes.domain.lengths()),
    }
}

/// True if `setup`'s cloud is a box lattice that ranks can generate in parts
/// ([`generated_local_cloud`]): no shaped domain, no grading, no point file.
pub fn generates_in_parts<const D: usize>(setup: &Setup<D>) -> bool {
    setup.cloud.is_none() && setup.geometry.is_none() && setup.grading.is_none()
}

/// The particle on the middle of each face of the box lattice, kinds set: enough to check a
/// set-up ([`reach`]) without the cloud.
pub fn face_probe<const D: usize>(
    setup: &Setup<D>,
    nodes: &LatticeNodes<D>,
    n: usize,
) -> Result<ParticleCloud<D>> {
    let mut indices: Vec<usize> = (0..2 * D)
        .map(|f| {
            let c: [usize; D] = std::array::from_fn(|k| match k == f / 2 {
                true => (f % 2) * nodes.cells[k],
                false => nodes.cells[k] / 2,
            });
            nodes.index(c)
        })
        .collect();
    indices.sort_unstable();
    indices.dedup();
    let mut probe = lattice_subset(&setup.domain, n, setup.kappa, setup.distribution, &indices)?;
    setup.problem.boundary.apply(&mut probe);
    Ok(probe)
}

/// Rank `rank`'s part of the box lattice of `setup` at `n`, generated alone: its particles
/// (`partition`), and the others within `reach` of one of them, found among the nodes near its
/// own and generated (never the whole cloud). Ids are not assigned: the ranks agree on them by
/// messages ([`LocalCloud::number_owned`], [`LocalCloud::number_ghosts`]).
///
/// # Errors
/// As [`lattice_subset`].
pub fn generated_local_cloud<const D: usize>(
    setup: &Setup<D>,
    n: usize,
    partition: &LatticePartition<D>,
    rank: usize,
    reach: f64,
) -> Result<LocalCloud<D>> {
    let owned = partition.owned(rank);
    let moved = displacement_bound(&partition.nodes, setup.distribution);
    let candidates = partition.candidates(&owned, rank, reach, moved);
    let mut all: Vec<usize> = owned.iter().copied().chain(candidates).collect();
    all.sort_unstable();
    let mut cloud = lattice_subset(&setup.domain, n, setup.kappa, setup.distribution, &all)?;
    setup.problem.boundary.apply(&mut cloud);
    let owned_local: Vec<u32> = owned
        .iter()
        .map(|i| all.binary_search(i).expect("owned is among all") as u32)
        .collect();
    Ok(hold(&cloud, |k| all[k] as u32, &owned_local, reach, rank))
}
