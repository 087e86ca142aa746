//! Solve a strongly anisotropic problem without an exact solution and write it for ParaView.
//!
//! `cargo run --release -p anisph --example anisotropic_solve` writes `anisotropic.vtu`.

use anisph::analysis::{solve_discretisation, with_discretisation, Setup};
use anisph::cloud::Distribution;
use anisph::geometry::SymTensor;
use anisph::io::{output, vtk};
use anisph::problem::{expr::Expr, Problem, ScalarField, TensorField};
use std::time::Instant;

fn main() -> anisph::Result<()> {
    // M = R(30 deg) diag(1, 1/100) R(30 deg)^T, a source on the central square, p = 0 outside
    let (s, c) = 30f64.to_radians().sin_cos();
    let l = 0.01;
    let m = [
        [c * c + l * s * s, (1.0 - l) * c * s],
        [(1.0 - l) * c * s, s * s + l * c * c],
    ];
    let problem = Problem::new(
        TensorField::Constant(SymTensor::new(m, 0, &[0.0, 0.0])?),
        ScalarField::Formula(Expr::parse(
            "step(0.1 - abs(x - 0.5))*step(0.1 - abs(y - 0.5))",
        )?),
        ScalarField::Constant(0.0),
    );
    let setup = Setup {
        distribution: Distribution::Jitter {
            amplitude: 0.2,
            seed: 1,
        },
        ..Setup::new(problem)
    };
    with_discretisation(&setup, 60, |d| {
        let (level, solution) =
            solve_discretisation(d, setup.solver, setup.solve_options, 60, Instant::now())?;
        let pmin = solution
            .pressure
            .iter()
            .cloned()
            .fold(f64::INFINITY, f64::min);
        println!(
            "{} particles, min p = {pmin:.3e} (negative: the scheme is not monotone here)",
            level.particles
        );
        vtk::write_vtu(
            "anisotropic.vtu".as_ref(),
            &output::solution_fields(d, &solution, None),
            vtk::VtuFormat::default(),
        )?;
        println!("wrote anisotropic.vtu");
        Ok(())
    })
}
