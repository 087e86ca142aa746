//! Shared helpers for the integration tests.
#![allow(dead_code)]

use anisph::analysis::Setup;
use anisph::cloud::{lattice, Distribution, ParticleCloud};
use anisph::geometry::{Aabb, SymTensor};
use anisph::kernel::{Kernel, KernelKind};
use anisph::neighbours::{cell_grid, NeighbourList};
use anisph::operators::GradientKind;
use anisph::problem::{BoundaryConditions, FaceCondition, Problem};
use anisph::scheme::SchemeKind;

/// A lattice cloud on the unit box with its neighbour list.
pub fn cloud<const D: usize>(n: usize, dist: Distribution) -> (ParticleCloud<D>, NeighbourList) {
    let c = lattice::<D>(&Aabb::unit(), n, 1.3, dist).unwrap();
    let nl = cell_grid(
        &c.positions,
        KernelKind::CubicSpline.support() * c.smoothing_length,
    );
    (c, nl)
}

/// A constant anisotropic SPD tensor in D dimensions (rotated, ratio 4).
pub fn tensor<const D: usize>() -> SymTensor<D> {
    let m: [[f64; D]; D] = std::array::from_fn(|i| {
        std::array::from_fn(|j| if i == j { 1.0 - 0.25 * i as f64 } else { 0.15 })
    });
    SymTensor::new(m, 0, &[0.0; D]).unwrap()
}

/// One letter per face in tag order: D Dirichlet, N Neumann, R Robin (alpha 1, beta 1/2).
pub fn faces(spec: &str) -> BoundaryConditions {
    BoundaryConditions::new(
        spec.chars()
            .map(|c| match c {
                'D' => FaceCondition::Dirichlet(None),
                'N' => FaceCondition::Neumann(None),
                _ => FaceCondition::Robin {
                    alpha: 1.0,
                    beta: 0.5,
                    gamma: None,
                },
            })
            .collect(),
    )
}

/// `scheme` on the manufactured problem (`exact`, `tensor`) with faces `bc` ([`faces`]) on the
/// boundary tests' jittered cloud (amplitude 0.3, seed 7).
pub fn setup<const D: usize>(
    exact: &str,
    tensor: &[[&str; D]; D],
    bc: &str,
    scheme: SchemeKind,
    gradient: GradientKind,
) -> Setup<D> {
    let mut problem = Problem::<D>::manufactured(exact, tensor).unwrap();
    problem.boundary = faces(bc);
    Setup {
        scheme,
        distribution: Distribution::Jitter {
            amplitude: 0.3,
            seed: 7,
        },
        gradient,
        ..Setup::new(problem)
    }
}
