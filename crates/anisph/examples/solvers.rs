//! Compares the linear solvers on the deck's 2D (or 3D) systems: sparse LU against
//! AMG-, ILU(0)- and Jacobi-preconditioned Krylov methods, with set-up and solve times.
//!
//! `cargo run --release -p anisph --example solvers -- [2|3] [n] [scheme]`

use anisph::analysis::{with_discretisation, Setup};
use anisph::assembly::assemble;
use anisph::linalg::{LinearSolver, SolverKind};
use anisph::problem::Problem;
use anisph::scheme::SchemeKind;

fn run<const D: usize>(problem: Problem<D>, n: usize, scheme: SchemeKind) -> anisph::Result<()> {
    let setup = Setup {
        scheme,
        ..Setup::new(problem)
    };
    with_discretisation(&setup, n, |d| {
        let sys = assemble(&d.scheme, d.ctx, d.cloud, d.problem, 1e-2)?;
        println!(
            "{D}D n = {n}, scheme {scheme}: {} unknowns, {} non-zeros",
            sys.matrix.nrows(),
            sys.matrix.nnz()
        );
        let t = std::time::Instant::now();
        let amg = anisph::linalg::Amg::new(&sys.matrix, &Default::default())?;
        println!(
            "  AMG levels {:?}, operator complexity {:.2}, set-up {:.3} s",
            amg.sizes(),
            amg.operator_complexity(),
            t.elapsed().as_secs_f64()
        );
        let mut reference: Option<Vec<f64>> = None;
        for name in [
            "direct",
            "gmres+amg",
            "bicgstab+amg",
            "gmres+ilu0",
            "bicgstab+jacobi",
        ] {
            if name == "direct" && sys.matrix.nrows() > 200_000 {
                continue;
            }
            let mut solver: SolverKind = name.parse()?;
            if let Some(params) = solver.params_mut() {
                params.tolerance = 1e-8;
                params.max_iterations = 2000;
            }
            match solver.solve(&sys.matrix, &sys.rhs) {
                Ok((x, info)) => {
                    let diff = reference.as_ref().map(|r| {
                        let num: f64 = r.iter().zip(&x).map(|(a, b)| (a - b) * (a - b)).sum();
                        let den: f64 = r.iter().map(|a| a * a).sum();
                        (num / den).sqrt()
                    });
                    println!(
                        "  {:<16} setup {:>7.3} s  solve {:>7.3} s  iterations {:>5}  residual {:.1e}{}",
                        info.solver,
                        info.setup_seconds,
                        info.solve_seconds,
                        info.iterations,
                        info.residual,
                        diff.map_or(String::new(), |d| format!("  |x - x_LU|/|x_LU| {d:.1e}"))
                    );
                    if reference.is_none() {
                        reference = Some(x);
                    }
                }
                Err(e) => println!("  {name:<16} failed: {e}"),
            }
        }
        Ok(())
    })
}

fn main() -> anisph::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let dim = args.get(1).map_or(2, |s| s.parse().unwrap_or(2));
    let n = args.get(2).map_or(200, |s| s.parse().unwrap_or(200));
    let scheme: SchemeKind = args
        .get(3)
        .map_or(Ok(SchemeKind::LukyanovVuik), |s| s.parse())
        .unwrap_or_default();
    if dim == 3 {
        let p = Problem::<3>::manufactured(
            "sin(pi*x)*cosh(y) + x*y^2 + z^2",
            &[
                ["1", "0.2", "0.1"],
                ["0.2", "0.5", "0.05"],
                ["0.1", "0.05", "0.25"],
            ],
        )?;
        run(p, n, scheme)
    } else {
        let p = Problem::<2>::manufactured(
            anisph::analysis::deck::EXACT,
            &anisph::analysis::deck::tensor("N"),
        )?;
        run(p, n, scheme)
    }
}
