//! Shared helpers for the integration tests.
#![allow(dead_code)]

use anisph::cloud::{lattice, Distribution, ParticleCloud};
use anisph::geometry::{Aabb, SymTensor};
use anisph::kernel::{Kernel, KernelKind};
use anisph::neighbours::{cell_grid, NeighbourList};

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
