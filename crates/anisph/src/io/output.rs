//! The per-particle fields of a solve, as written to `.vtu` and `.csv`.

use super::fields::PointData;
use crate::analysis::monotone::ParticleFlags;
use crate::analysis::{Discretisation, Solution};
use crate::geometry::symmetric_eigen;
use rayon::prelude::*;

/// Fields: `p`, `p_exact` and `p_error` (when exact), `u` and `u_exact`, `M_eigenvalues` (D
/// components, ascending), `M_direction` (unit eigenvector of the largest eigenvalue), `volume`,
/// `kind` (0 interior, 1 Dirichlet, 2 flux), `faces` (bit mask), on a shaped domain `normal`
/// (outward, 0 inside) and `boundary` (the part's index, -1 inside, names in
/// [`PointData::part_names`]), `neighbours`, and, when given, the
/// monotonicity flags `flag_positive_offdiagonal`, `flag_infeasible_stencil`,
/// `flag_dmp_violation` (0/1).
pub fn solution_fields<const D: usize>(
    d: &Discretisation<'_, D>,
    solution: &Solution<D>,
    flags: Option<&ParticleFlags>,
) -> PointData {
    let cloud = d.cloud;
    let mut out = PointData::new(&cloud.positions);
    out.scalar("p", solution.pressure.clone());
    if let Some(pe) = &d.problem.exact_pressure {
        out.scalar("p_exact", pe.clone());
        out.scalar(
            "p_error",
            solution
                .pressure
                .iter()
                .zip(pe)
                .map(|(a, b)| a - b)
                .collect(),
        );
    }
    out.vector("u", &solution.velocity);
    if let Some(ue) = &d.problem.exact_velocity {
        out.vector("u_exact", ue);
    }
    let eig: Vec<_> = d
        .problem
        .mobility
        .par_iter()
        .map(|m| symmetric_eigen(m.matrix()))
        .collect();
    out.components(
        "M_eigenvalues",
        D,
        eig.iter().flat_map(|(v, _)| v.iter().copied()).collect(),
    );
    let dirs: Vec<[f64; D]> = eig.iter().map(|(_, v)| v[D - 1]).collect();
    out.vector("M_direction", &dirs);
    add_cloud_fields(&mut out, cloud);
    out.integer(
        "neighbours",
        (0..cloud.len()).map(|i| d.ctx.ops.neighbours.row(i).len() as i64),
    );
    if let Some(f) = flags {
        out.integer(
            "flag_positive_offdiagonal",
            f.positive_offdiagonal.iter().map(|&b| i64::from(b)),
        );
        out.integer(
            "flag_infeasible_stencil",
            f.infeasible_stencil.iter().map(|&b| i64::from(b)),
        );
        out.integer(
            "flag_dmp_violation",
            f.dmp_violation.iter().map(|&b| i64::from(b)),
        );
    }
    out
}

/// The fields of a cloud alone: `volume`, `kind`, `faces`, and on a domain with named parts
/// `normal`, `boundary` and the part names (see [`solution_fields`]).
pub fn cloud_fields<const D: usize>(cloud: &crate::cloud::ParticleCloud<D>) -> PointData {
    let mut out = PointData::new(&cloud.positions);
    add_cloud_fields(&mut out, cloud);
    out
}

fn add_cloud_fields<const D: usize>(out: &mut PointData, cloud: &crate::cloud::ParticleCloud<D>) {
    out.scalar("volume", cloud.volumes.clone());
    out.integer("kind", cloud.kinds.iter().map(|k| k.code()));
    out.integer("faces", cloud.faces.iter().map(|&f| i64::from(f)));
    if let Some(surface) = &cloud.surface {
        out.vector("normal", &surface.normals);
        out.integer(
            "boundary",
            cloud.faces.iter().map(|&f| match f {
                0 => -1,
                f => i64::from(f.trailing_zeros()),
            }),
        );
        out.part_names = surface.names.clone();
    }
}
