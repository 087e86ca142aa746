//! The iterative solvers against the sparse LU on SPH systems, and AMG's scaling.

use anisph::analysis::{with_discretisation, Setup};
use anisph::assembly::{assemble, LinearSystem};
use anisph::linalg::{
    Amg, CsrMatrix, KrylovMethod, KrylovParams, LinearSolver, PrecondKind, SolverKind,
};
use anisph::problem::Problem;
use anisph::scheme::SchemeKind;

fn system<const D: usize>(problem: Problem<D>, scheme: SchemeKind, n: usize) -> LinearSystem {
    let setup = Setup {
        scheme,
        distribution: anisph::cloud::Distribution::Jitter {
            amplitude: 0.2,
            seed: 3,
        },
        ..Setup::new(problem)
    };
    with_discretisation(&setup, n, |d| {
        assemble(&d.scheme, d.ctx, d.cloud, d.problem, 1e-2)
    })
    .unwrap()
}

fn deck_2d(scheme: SchemeKind, n: usize) -> LinearSystem {
    let p = Problem::<2>::manufactured(
        anisph::analysis::deck::EXACT,
        &anisph::analysis::deck::tensor("N"),
    )
    .unwrap();
    system(p, scheme, n)
}

fn cube(scheme: SchemeKind, n: usize) -> LinearSystem {
    let p = Problem::<3>::manufactured(
        "sin(pi*x)*cosh(y) + x*y^2 + z^2",
        &[
            ["1", "0.2", "0.1"],
            ["0.2", "0.5", "0.05"],
            ["0.1", "0.05", "0.25"],
        ],
    )
    .unwrap();
    system(p, scheme, n)
}

fn krylov(method: KrylovMethod, preconditioner: PrecondKind) -> SolverKind {
    SolverKind::Krylov {
        method,
        preconditioner,
        params: KrylovParams {
            tolerance: 1e-10,
            max_iterations: 3000,
            restart: 50,
        },
    }
}

/// [`krylov`] with another tolerance and iteration limit (restart 50 as there).
fn krylov_to(
    method: KrylovMethod,
    preconditioner: PrecondKind,
    tolerance: f64,
    max_iterations: usize,
) -> SolverKind {
    let mut s = krylov(method, preconditioner);
    let p = s.params_mut().expect("a Krylov solver has parameters");
    (p.tolerance, p.max_iterations) = (tolerance, max_iterations);
    s
}

fn relative_difference(a: &[f64], b: &[f64]) -> f64 {
    let num: f64 = a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum();
    let den: f64 = b.iter().map(|y| y * y).sum();
    (num / den).sqrt()
}

#[test]
fn every_iterative_solver_matches_the_direct_solution_in_2d_and_3d() {
    for sys in [
        deck_2d(SchemeKind::LukyanovVuik, 40),
        deck_2d(SchemeKind::ClearyMonaghan, 40),
        cube(SchemeKind::LukyanovVuik, 10),
    ] {
        let (x_lu, _) = SolverKind::Direct.solve(&sys.matrix, &sys.rhs).unwrap();
        for method in [KrylovMethod::Gmres, KrylovMethod::Bicgstab] {
            for pc in [PrecondKind::Amg, PrecondKind::Ilu0, PrecondKind::Jacobi] {
                let (x, info) = krylov(method, pc).solve(&sys.matrix, &sys.rhs).unwrap();
                assert!(
                    info.residual <= 1e-9,
                    "{}: residual {}",
                    info.solver,
                    info.residual
                );
                let d = relative_difference(&x, &x_lu);
                assert!(d < 1e-7, "{}: |x - x_LU| / |x_LU| = {d}", info.solver);
                assert_eq!(info.history.len(), info.iterations + 1);
            }
        }
        let (x, info) = SolverKind::default().solve(&sys.matrix, &sys.rhs).unwrap();
        assert!(info.solver.starts_with("auto"), "{}", info.solver);
        assert!(relative_difference(&x, &x_lu) < 1e-7);
    }
}

/// The 5-point Laplacian with Dirichlet boundaries: symmetric positive definite.
fn laplacian(n: usize) -> CsrMatrix {
    let idx = |i: usize, j: usize| (i * n + j) as u32;
    let (mut ptr, mut cols, mut vals) = (vec![0], Vec::new(), Vec::new());
    for i in 0..n {
        for j in 0..n {
            let mut row = vec![(idx(i, j), 4.0)];
            if i > 0 {
                row.push((idx(i - 1, j), -1.0));
            }
            if i + 1 < n {
                row.push((idx(i + 1, j), -1.0));
            }
            if j > 0 {
                row.push((idx(i, j - 1), -1.0));
            }
            if j + 1 < n {
                row.push((idx(i, j + 1), -1.0));
            }
            row.sort_by_key(|e| e.0);
            for (c, v) in row {
                cols.push(c);
                vals.push(v);
            }
            ptr.push(cols.len());
        }
    }
    CsrMatrix::from_parts(n * n, n * n, ptr, cols, vals)
}

#[test]
fn cg_solves_a_symmetric_system_and_rejects_an_indefinite_one() {
    let a = laplacian(60);
    let b: Vec<f64> = (0..a.nrows()).map(|i| (i % 7) as f64 - 3.0).collect();
    let (x_lu, _) = SolverKind::Direct.solve(&a, &b).unwrap();
    for pc in [PrecondKind::None, PrecondKind::Jacobi, PrecondKind::Amg] {
        let (x, info) = krylov(KrylovMethod::Cg, pc).solve(&a, &b).unwrap();
        assert!(relative_difference(&x, &x_lu) < 1e-8, "{}", info.solver);
    }
    let neg: Vec<f64> = vec![1.0, -1.0];
    let indefinite = CsrMatrix::from_parts(2, 2, vec![0, 1, 2], vec![0, 1], neg);
    let err = krylov(KrylovMethod::Cg, PrecondKind::None)
        .solve(&indefinite, &[1.0, 1.0])
        .unwrap_err();
    assert!(
        err.to_string().contains("not symmetric positive definite"),
        "{err}"
    );
}

#[test]
fn too_few_iterations_is_a_no_convergence_error_with_the_residual() {
    let sys = deck_2d(SchemeKind::LukyanovVuik, 30);
    let s = krylov_to(KrylovMethod::Gmres, PrecondKind::Jacobi, 1e-12, 3);
    match s.solve(&sys.matrix, &sys.rhs) {
        Err(anisph::Error::NoConvergence {
            iterations,
            residual,
        }) => {
            assert_eq!(iterations, 3);
            assert!(residual > 1e-12 && residual.is_finite());
        }
        other => panic!("expected NoConvergence, got {other:?}"),
    }
}

/// BiCGStab's recurrence drifts from the true residual near a tight tolerance: on this system
/// (Brookshaw, 40 401 jittered particles, Jacobi) it met 1e-13 at iteration 545 while the true
/// residual was 2.9e-13, which the solver returned as converged. The solvers now restart
/// from the true residual until it meets the tolerance.
#[test]
fn a_tight_tolerance_is_met_by_the_true_residual() {
    let p = Problem::<2>::manufactured(
        anisph::analysis::deck::EXACT,
        &anisph::analysis::deck::tensor("N"),
    )
    .unwrap();
    let setup = Setup {
        scheme: SchemeKind::Brookshaw,
        distribution: anisph::cloud::Distribution::Jitter {
            amplitude: 0.3,
            seed: 3,
        },
        ..Setup::new(p)
    };
    let sys = with_discretisation(&setup, 200, |d| {
        assemble(&d.scheme, d.ctx, d.cloud, d.problem, 1e-2)
    })
    .unwrap();
    for (method, preconditioner) in [
        (KrylovMethod::Bicgstab, PrecondKind::Jacobi),
        (KrylovMethod::Gmres, PrecondKind::Ilu0),
    ] {
        let tolerance = 1e-13;
        let s = krylov_to(method, preconditioner, tolerance, 3000);
        let (x, info) = s.solve(&sys.matrix, &sys.rhs).unwrap();
        assert!(
            info.residual <= tolerance,
            "{}: true residual {:.3e} above {tolerance:e} after {} iterations",
            info.solver,
            info.residual,
            info.iterations
        );
        // the residual reported is that of the x returned
        let ax = sys.matrix.mul_vec(&x);
        let r: f64 = ax
            .iter()
            .zip(&sys.rhs)
            .map(|(p, q)| (q - p) * (q - p))
            .sum();
        let nb: f64 = sys.rhs.iter().map(|q| q * q).sum();
        let rel = (r / nb).sqrt();
        assert!(
            (rel - info.residual).abs() <= 1e-3 * rel,
            "{rel} against {}",
            info.residual
        );
    }
}

/// A tolerance below what the arithmetic attains stops after a few restarts from the true
/// residual, not at the iteration limit, with the residual reached.
#[test]
fn an_unattainable_tolerance_stops_early_with_the_residual() {
    let sys = deck_2d(SchemeKind::LukyanovVuik, 60);
    for method in [KrylovMethod::Bicgstab, KrylovMethod::Gmres] {
        let s = krylov_to(method, PrecondKind::Amg, 1e-19, 5000);
        match s.solve(&sys.matrix, &sys.rhs) {
            Err(anisph::Error::NoConvergence {
                iterations,
                residual,
            }) => {
                assert!(iterations < 500, "{method:?}: {iterations} iterations");
                assert!(
                    residual < 1e-12 && residual > 1e-18,
                    "{method:?}: {residual:e}"
                );
            }
            other => panic!("{method:?}: expected NoConvergence, got {other:?}"),
        }
    }
}

/// At the iteration limit the true residual must meet the tolerance itself: the factor 10 of
/// slack is for drift near a tight tolerance, not for a solve cut short.
#[test]
fn the_iteration_limit_just_short_of_the_tolerance_is_no_convergence() {
    let sys = deck_2d(SchemeKind::LukyanovVuik, 30);
    let tolerance = 1e-8;
    let gmres = |max_iterations| {
        krylov_to(
            KrylovMethod::Gmres,
            PrecondKind::Jacobi,
            tolerance,
            max_iterations,
        )
    };
    let (_, info) = gmres(3000).solve(&sys.matrix, &sys.rhs).unwrap();
    // the first iteration whose residual estimate is within 2-8 times the tolerance
    let k = info
        .history
        .iter()
        .position(|&r| r > 2.0 * tolerance && r < 8.0 * tolerance)
        .expect("an iteration between 2 and 8 times the tolerance");
    match gmres(k).solve(&sys.matrix, &sys.rhs) {
        Err(anisph::Error::NoConvergence {
            iterations,
            residual,
        }) => {
            assert_eq!(iterations, k);
            assert!(
                residual > tolerance && residual < 10.0 * tolerance,
                "{residual:e}"
            );
        }
        Ok((_, info)) => panic!(
            "expected NoConvergence at {k} iterations, got a solution at residual {:e}",
            info.residual
        ),
        Err(e) => panic!("expected NoConvergence at {k} iterations, got {e}"),
    }
}

/// AMG-GMRES iterations from 10^4 to 10^5 unknowns (2D full scheme): measured 10 and 10.
/// Logarithmic growth would allow the ratio log(10^5)/log(10^4) = 1.25.
#[test]
fn amg_iterations_grow_at_most_logarithmically() {
    let its: Vec<usize> = [100, 316]
        .iter()
        .map(|&n| {
            let sys = deck_2d(SchemeKind::LukyanovVuik, n);
            let (_, info) = krylov(KrylovMethod::Gmres, PrecondKind::Amg)
                .solve(&sys.matrix, &sys.rhs)
                .unwrap();
            let amg = Amg::new(&sys.matrix, &Default::default()).unwrap();
            assert!(
                amg.operator_complexity() < 2.0,
                "complexity {}",
                amg.operator_complexity()
            );
            info.iterations
        })
        .collect();
    let bound = (1.25 * its[0] as f64).ceil() as usize;
    assert!(its[1] <= bound, "iterations {its:?}");
}

#[test]
fn pure_neumann_systems_go_to_the_direct_solver_under_auto() {
    let mut p = Problem::<2>::manufactured(
        anisph::analysis::deck::EXACT,
        &anisph::analysis::deck::tensor("D"),
    )
    .unwrap();
    p.boundary = anisph::problem::BoundaryConditions::new(vec![
        anisph::problem::FaceCondition::Neumann(None);
        4
    ]);
    let sys = system(p, SchemeKind::LvTensor, 40);
    assert!(sys.neumann.is_some());
    let (_, info) = SolverKind::default().solve(&sys.matrix, &sys.rhs).unwrap();
    assert_eq!(info.solver, "auto: direct");
    let err = krylov(KrylovMethod::Gmres, PrecondKind::Jacobi)
        .solve(&sys.matrix, &sys.rhs)
        .unwrap_err();
    assert!(err.to_string().contains("zero diagonal"), "{err}");
}

/// hypre's solvers and BoomerAMG under anisph's GMRES agree with the LU (feature `hypre`).
#[cfg(feature = "hypre")]
#[test]
fn hypre_solvers_match_the_direct_solution_in_2d_and_3d() {
    use anisph::linalg::HypreMethod;
    let params = KrylovParams {
        tolerance: 1e-10,
        max_iterations: 500,
        restart: 50,
    };
    for sys in [
        deck_2d(SchemeKind::LukyanovVuik, 40),
        cube(SchemeKind::LukyanovVuik, 10),
    ] {
        let (x_lu, _) = SolverKind::Direct.solve(&sys.matrix, &sys.rhs).unwrap();
        let mut solvers = vec![
            SolverKind::Hypre {
                method: HypreMethod::Gmres,
                params,
            },
            SolverKind::Hypre {
                method: HypreMethod::Bicgstab,
                params,
            },
        ];
        for method in [KrylovMethod::Gmres, KrylovMethod::Bicgstab] {
            solvers.push(krylov(method, PrecondKind::BoomerAmg));
        }
        for solver in solvers {
            let (x, info) = solver.solve(&sys.matrix, &sys.rhs).unwrap();
            assert!(info.residual <= 1e-9, "{}: {}", info.solver, info.residual);
            let d = relative_difference(&x, &x_lu);
            assert!(d < 1e-7, "{}: |x - x_LU| / |x_LU| = {d}", info.solver);
        }
    }
}

/// Without the feature the hypre names still parse, and solving says how to rebuild.
#[cfg(not(feature = "hypre"))]
#[test]
fn hypre_solvers_without_the_feature_are_a_clear_error() {
    let sys = deck_2d(SchemeKind::LukyanovVuik, 10);
    for spec in ["hypre-gmres", "gmres+boomeramg"] {
        let solver: SolverKind = spec.parse().unwrap();
        let e = solver.solve(&sys.matrix, &sys.rhs).unwrap_err().to_string();
        assert!(e.contains("--features hypre"), "{spec}: {e}");
    }
}

/// A solver prepared once for a matrix (`solve::Prepared`) gives, for each of several right-hand sides, the same
/// bits as a set-up per solve (direct, GMRES + AMG, GMRES + AMG of the spherical part, and
/// `auto` on both sides of its LU limit), and reports the set-up with its first solve only.
#[test]
fn a_prepared_solver_equals_a_set_up_per_solve() {
    use anisph::solve::Prepared;
    let full = deck_2d(SchemeKind::LukyanovVuik, 40);
    let spherical = {
        let p = Problem::<2>::manufactured(
            anisph::analysis::deck::EXACT,
            &anisph::analysis::deck::tensor("N"),
        )
        .unwrap();
        system(p, SchemeKind::LvSpherical, 40)
    };
    let small = deck_2d(SchemeKind::LukyanovVuik, 12);
    let spherical_amg = SolverKind::Krylov {
        method: KrylovMethod::Gmres,
        preconditioner: PrecondKind::Amg,
        params: KrylovParams::default(),
    };
    let cases = [
        (SolverKind::Direct, &small, None, "direct"),
        (
            krylov(KrylovMethod::Gmres, PrecondKind::Amg),
            &full,
            None,
            "gmres+amg",
        ),
        (
            spherical_amg,
            &full,
            Some(spherical.matrix.clone()),
            "gmres+amg (AMG of the spherical part)",
        ),
        (SolverKind::default(), &small, None, "auto: direct"),
        (SolverKind::default(), &full, None, "auto: gmres+amg"),
    ];
    for (solver, sys, part, name) in cases {
        let n = sys.matrix.nrows();
        let rhs: Vec<Vec<f64>> = vec![
            sys.rhs.clone(),
            vec![1.0; n],
            (0..n).map(|i| ((i * 7) % 11) as f64 - 5.0).collect(),
        ];
        let prepare = || Prepared::new(solver, &sys.matrix, part.clone()).unwrap();
        let prepared = prepare();
        for (k, b) in rhs.iter().enumerate() {
            let (x, info) = prepared.solve(b).unwrap();
            let (want, once) = prepare().solve(b).unwrap();
            assert_eq!(x, want, "{name}, right-hand side {k}");
            assert_eq!(info.solver, name);
            assert_eq!(
                info.iterations, once.iterations,
                "{name}, right-hand side {k}"
            );
            assert_eq!(info.residual, once.residual, "{name}, right-hand side {k}");
            if k == 0 {
                assert!(info.setup_seconds > 0.0, "{name}: set-up not reported");
            } else {
                assert_eq!(info.setup_seconds, 0.0, "{name}: set-up reported twice");
            }
        }
        assert!(
            prepared.solve(&[1.0]).is_err(),
            "{name}: wrong length accepted"
        );
    }
}
