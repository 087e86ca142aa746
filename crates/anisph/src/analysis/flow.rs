//! What flows after a solve: each well's rate and pressure, the outflow through each boundary
//! part, and the discrete mass balance (docs/method.md, "Fluxes and the mass balance").
//!
//! The outflow through a part is $\oint u_h\cdot n\,dS$ of the velocity $u_h = -M\langle\nabla
//! p_h\rangle^*$ the solve reports, by the part's surface quadrature
//! ([`crate::problem::face_areas`]). The balance compares it with the sources,
//! $\int g\,dV$ by the particle volumes (the wells' share is their rates exactly):
//! $|\int g\,dV - \sum_P F_P|$ relative to the size of the flow, the larger of $\int |g|\,dV$
//! and the through-flow $\tfrac12\sum_P |F_P|$ (a flow driven by its boundary data has no
//! sources). It is a consistency measure of the discrete solution (the exact flow balances
//! exactly) and falls as $h$ falls.

use crate::geometry::Vector;
use crate::problem::{SampledProblem, SampledWell};

/// A well's rate and pressure after the solve.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct WellReport {
    /// Its name.
    pub name: String,
    /// The rate it injects (negative: produces).
    pub rate: f64,
    /// The mean pressure over its particles, weighted as its source.
    pub pressure: f64,
    /// The interior particles it is spread over.
    pub particles: usize,
}

impl WellReport {
    /// The report of `well` for the pressure `p`.
    pub fn of(well: &SampledWell, p: &[f64], volumes: &[f64]) -> Self {
        Self {
            name: well.name.clone(),
            rate: well.rate,
            pressure: well.pressure(p, volumes),
            particles: well.particles.len(),
        }
    }
}

/// The flow out of the domain through one boundary part.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct PartFlux {
    /// The part: a face of the box or a named part of a shaped domain.
    pub name: String,
    /// Its condition (`dirichlet`, `neumann`, `robin`).
    pub condition: &'static str,
    /// $\oint u_h\cdot n\,dS$: positive out of the domain.
    pub outflow: f64,
    /// On a Neumann part, $\oint q\,dS$ of its datum (what `outflow` should be).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub prescribed: Option<f64>,
    /// With an exact solution: $\oint u\cdot n\,dS$ of its velocity by the same quadrature.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub exact: Option<f64>,
    /// The boundary particles on it.
    pub particles: usize,
}

/// The discrete mass balance: sources against the outflow through the boundary.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Balance {
    /// $\int g\,dV$ (wells included).
    pub sources: f64,
    /// $\sum_P F_P$ over the boundary parts.
    pub outflow: f64,
    /// The size of the flow: the larger of $\int |g|\,dV$ and $\tfrac12\sum_P |F_P|$.
    pub scale: f64,
    /// $|$`sources` $-$ `outflow`$|$ / `scale` (0 when the scale is 0).
    pub relative: f64,
}

/// The outflow through every boundary part of `problem` for `velocity` (one vector per
/// particle), and the balance with its sources.
pub fn boundary_flow<const D: usize>(
    problem: &SampledProblem<D>,
    volumes: &[f64],
    velocity: &[Vector<D>],
) -> (Vec<PartFlux>, Balance) {
    let parts: Vec<PartFlux> = (problem.boundary.parts.iter())
        .map(|p| PartFlux {
            name: p.name.clone(),
            condition: p.condition,
            outflow: p.outflow(velocity),
            prescribed: p.prescribed,
            exact: problem.exact_velocity.as_ref().map(|u| p.outflow(u)),
            particles: p.quadrature.len(),
        })
        .collect();
    let (sources, sources_abs) = problem.source_integral(volumes);
    let outflow: f64 = parts.iter().map(|p| p.outflow).sum();
    let through = 0.5 * parts.iter().map(|p| p.outflow.abs()).sum::<f64>();
    let scale = sources_abs.max(through);
    let relative = match scale > 0.0 {
        true => (sources - outflow).abs() / scale,
        false => 0.0,
    };
    let balance = Balance {
        sources,
        outflow,
        scale,
        relative,
    };
    (parts, balance)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cloud::{lattice, Distribution};
    use crate::geometry::Aabb;
    use crate::problem::{BoundaryConditions, FaceCondition, Problem, ScalarField, TensorField};

    /// A linear flow u = (1, 2) through the unit square: each face's outflow is exact for the
    /// trapezoid rule, and with no sources the balance is 0 to rounding.
    #[test]
    fn a_uniform_flow_leaves_through_each_face_by_its_normal_component() {
        let mut cloud = lattice(&Aabb::<2>::unit(), 8, 1.3, Distribution::Uniform).unwrap();
        let mut problem = Problem::<2>::new(
            TensorField::Constant(crate::geometry::SymTensor::isotropic(1.0)),
            ScalarField::Constant(0.0),
            ScalarField::Constant(0.0),
        );
        problem.boundary = BoundaryConditions::new(vec![
            FaceCondition::Dirichlet(None),
            FaceCondition::Dirichlet(None),
            FaceCondition::Neumann(Some(crate::problem::expr::Expr::parse("2").unwrap())),
            FaceCondition::Neumann(Some(crate::problem::expr::Expr::parse("2").unwrap())),
        ]);
        problem.boundary.apply(&mut cloud);
        let sampled = problem.sample(&cloud).unwrap();
        let u = vec![[1.0, 2.0]; cloud.len()];
        let (parts, balance) = boundary_flow(&sampled, &cloud.volumes, &u);
        let out: Vec<f64> = parts.iter().map(|p| p.outflow).collect();
        let expected = [-1.0, 1.0, -2.0, 2.0];
        for (o, e) in out.iter().zip(expected) {
            assert!((o - e).abs() < 1e-12, "{out:?}");
        }
        assert_eq!(parts[0].condition, "dirichlet");
        assert_eq!(parts[0].prescribed, None);
        // the flux particles of the top face (corners are Dirichlet): 7 of its 9 particles
        let top = parts[3].prescribed.unwrap();
        assert!((top - 2.0 * 7.0 / 8.0).abs() < 1e-12, "{top}");
        assert!(
            balance.relative < 1e-12 && balance.scale > 0.0,
            "{balance:?}"
        );
    }
}
