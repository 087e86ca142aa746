//! Criterion benchmarks of the kernels that dominate a solve: neighbour search, assembly,
//! SpMV, AMG set-up and an AMG-preconditioned GMRES solve, on the deck's 2D system
//! (jittered lattice, N tensor), and the generation of shaped clouds (the plate with holes,
//! the STL cube with a bore). `cargo bench -p anisph`; the whole pipeline at 10^5-10^7
//! particles is `anisph bench`, shaped clouds at 10^6 the example `shaped_cloud`.

#![allow(missing_docs)] // criterion_group! generates an undocumented function

use anisph::analysis::{deck, with_discretisation, Setup};
use anisph::assembly::{assemble, LinearSystem};
use anisph::cloud::shaped_lattice;
use anisph::cloud::{lattice, Distribution};
use anisph::geometry::Aabb;
use anisph::io::Case;
use anisph::kernel::{Kernel, KernelKind};
use anisph::linalg::Amg;
use anisph::linalg::{LinearSolver, SolverKind};
use anisph::neighbours::cell_grid;
use anisph::problem::Problem;
use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;

const N: usize = 200; // 40 401 particles

fn jitter() -> Distribution {
    Distribution::Jitter {
        amplitude: 0.1,
        seed: 7,
    }
}

fn system() -> LinearSystem {
    let problem = Problem::<2>::manufactured(deck::EXACT, &deck::tensor("N")).unwrap();
    let setup = Setup {
        distribution: jitter(),
        ..Setup::new(problem)
    };
    with_discretisation(&setup, N, |d| {
        assemble(&d.scheme, d.ctx, d.cloud, d.problem, 1e-2)
    })
    .unwrap()
}

fn kernels(c: &mut Criterion) {
    let cloud = lattice(&Aabb::<2>::unit(), N, 1.3, jitter()).unwrap();
    let radius = KernelKind::CubicSpline.support() * cloud.smoothing_length;
    c.bench_function("cell_grid 2D 40k", |b| {
        b.iter(|| cell_grid(black_box(&cloud.positions), radius))
    });
    let problem = Problem::<2>::manufactured(deck::EXACT, &deck::tensor("N")).unwrap();
    let setup = Setup {
        distribution: jitter(),
        ..Setup::new(problem)
    };
    c.bench_function("assembly lukyanov-vuik 2D 40k", |b| {
        b.iter(|| {
            with_discretisation(&setup, N, |d| {
                assemble(&d.scheme, d.ctx, d.cloud, d.problem, 1e-2)
            })
            .unwrap()
        })
    });
    let sys = system();
    let x: Vec<f64> = (0..sys.matrix.ncols()).map(|i| (i % 5) as f64).collect();
    c.bench_function("spmv full scheme 2D 40k", |b| {
        b.iter(|| sys.matrix.mul_vec(black_box(&x)))
    });
    c.bench_function("amg setup 2D 40k", |b| {
        b.iter(|| Amg::new(black_box(&sys.matrix), &Default::default()).unwrap())
    });
    let gmres: SolverKind = "gmres+amg".parse().unwrap();
    c.bench_function("gmres+amg solve 2D 40k", |b| {
        b.iter(|| gmres.solve(black_box(&sys.matrix), &sys.rhs).unwrap())
    });
}

/// The setup of a shipped case, read as a user's run reads it.
fn shipped<const D: usize>(name: &str) -> Setup<D> {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../cases")
        .join(name);
    Case::from_path(&path).unwrap().setup::<D>().unwrap()
}

fn shaped_clouds(c: &mut Criterion) {
    let plate = shipped::<2>("plate_holes_2d.toml");
    let plate_geometry = plate.geometry.clone().unwrap();
    c.bench_function("shaped cloud plate with holes 2D n=300", |b| {
        b.iter(|| shaped_lattice(&plate_geometry, 300, plate.kappa, plate.distribution).unwrap())
    });
    let bore = shipped::<3>("cube_stl_3d.toml");
    let bore_geometry = bore.geometry.clone().unwrap();
    c.bench_function("shaped cloud STL cube with a bore 3D n=40", |b| {
        b.iter(|| shaped_lattice(&bore_geometry, 40, bore.kappa, bore.distribution).unwrap())
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = kernels, shaped_clouds
}
criterion_main!(benches);
