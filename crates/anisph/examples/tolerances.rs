//! Whether each iterative solver meets the tolerance asked for on the true residual: the
//! deck's 2D N case (Brookshaw and Lukyanov–Vuik schemes, n = 50, 100, 200, uniform and 30 %
//! jittered particles) solved with five solver pairs at four tolerances, printing the true
//! relative residual over the tolerance. A line ends in `ABOVE` where it is above 1. Built
//! with the `hypre` feature, hypre's three solvers run too.
//!
//! `cargo run --release -p anisph --example tolerances`
//! `cargo run --release -p anisph --features hypre --example tolerances`

use anisph::analysis::{with_discretisation, Setup};
use anisph::assembly::assemble;
use anisph::cloud::Distribution;
use anisph::linalg::{LinearSolver, SolverKind};
use anisph::problem::Problem;
use anisph::scheme::SchemeKind;

fn main() -> anisph::Result<()> {
    let problem = Problem::<2>::manufactured(
        anisph::analysis::deck::EXACT,
        &anisph::analysis::deck::tensor("N"),
    )?;
    let mut names = vec![
        "gmres+amg",
        "bicgstab+amg",
        "gmres+ilu0",
        "gmres+jacobi",
        "bicgstab+jacobi",
    ];
    if anisph::linalg::HYPRE_AVAILABLE {
        names.extend(["hypre-gmres", "hypre-bicgstab", "hypre-amg"]);
    }
    let (mut above, mut total) = (0, 0);
    for scheme in [SchemeKind::Brookshaw, SchemeKind::LukyanovVuik] {
        for n in [50, 100, 200] {
            for distribution in [
                Distribution::Uniform,
                Distribution::Jitter {
                    amplitude: 0.3,
                    seed: 3,
                },
            ] {
                let setup = Setup {
                    scheme,
                    distribution,
                    ..Setup::new(problem.clone())
                };
                with_discretisation(&setup, n, |d| {
                    let sys = assemble(&d.scheme, d.ctx, d.cloud, d.problem, 1e-2)?;
                    for &name in &names {
                        for tolerance in [1e-8, 1e-10, 1e-12, 1e-13] {
                            let mut solver: SolverKind = name.parse()?;
                            if let Some(params) = solver.params_mut() {
                                params.tolerance = tolerance;
                                params.max_iterations = 5000;
                            }
                            let label =
                                format!("{scheme} n={n} {distribution} {name} tol={tolerance:e}");
                            total += 1;
                            match solver.solve(&sys.matrix, &sys.rhs) {
                                Ok((_, info)) => {
                                    let ratio = info.residual / tolerance;
                                    let flag = if ratio > 1.0 { "  ABOVE" } else { "" };
                                    above += usize::from(ratio > 1.0);
                                    println!(
                                        "{label}: {} iterations, residual/tolerance {ratio:.2}{flag}",
                                        info.iterations
                                    );
                                }
                                Err(e) => println!("{label}: {e}"),
                            }
                        }
                    }
                    Ok(())
                })?;
            }
        }
    }
    println!("{above} of {total} solves ended above the tolerance");
    Ok(())
}
