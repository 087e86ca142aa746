//! The full scheme's factored operator against the assembled matrix: the same products and
//! right-hand sides (Dirichlet, Neumann, Robin and pure-Neumann boundaries, both gradients of
//! the deviatoric part's first step, 2D and 3D), and the same solution from GMRES + AMG.

mod common;

use anisph::analysis::{with_discretisation, Discretisation, Setup};
use anisph::assembly::{assemble, assemble_factored, two_point_nnz};
use anisph::linalg::{Amg, KrylovMethod, KrylovParams, LinearOperator, LinearSolver};
use anisph::operators::GradientKind;
use anisph::scheme::{SchemeKind, SphericalPart};
use common::{faces, setup};

fn relative_difference(a: &[f64], b: &[f64]) -> f64 {
    let num: f64 = a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum();
    let den: f64 = b.iter().map(|y| y * y).sum();
    (num / den).sqrt()
}

/// Checks products and right-hand side of the factored system against the assembled one.
fn check<const D: usize>(d: &Discretisation<'_, D>, label: &str) -> anisph::Result<()> {
    let full = assemble(&d.scheme, d.ctx, d.cloud, d.problem, 1e-2)?;
    let f = assemble_factored(d.scheme, d.ctx, d.cloud, d.problem, 1e-2)?;
    assert!(f.is_factored(), "{label}: the deviatoric part is factored");
    let spherical = assemble(&SphericalPart(d.scheme), d.ctx, d.cloud, d.problem, 1e-2)?;
    assert_eq!(f.system.matrix, spherical.matrix, "{label}: A_S");
    // the count `auto` decides on equals the assembled spherical part's
    let unbordered = spherical
        .neumann_parts()
        .map_or(spherical.matrix.nnz(), |p| p.matrix.nnz());
    assert_eq!(two_point_nnz(d), unbordered, "{label}: counted non-zeros");
    assert_eq!(f.system.unknowns, full.unknowns, "{label}: unknowns");
    assert_eq!(LinearOperator::nrows(&f), full.matrix.nrows(), "{label}");
    // the deviatoric part is not small: A_S alone is far from A
    let n = full.matrix.nrows();
    let x: Vec<f64> = (0..n).map(|k| (0.37 * k as f64).sin() + 0.5).collect();
    let want = full.matrix.mul_vec(&x);
    let alone = relative_difference(&spherical.matrix.mul_vec(&x), &want);
    assert!(alone > 1e-3, "{label}: A_S x is {alone:.1e} from A x");
    let got = f.apply(&x);
    let e = relative_difference(&got, &want);
    assert!(e < 1e-12, "{label}: factored product off by {e:.1e}");
    let e = relative_difference(&f.system.rhs, &full.rhs);
    assert!(e < 1e-12, "{label}: right-hand side off by {e:.1e}");
    // a second product reuses the scratch buffers and must not depend on the first
    let y: Vec<f64> = (0..n).map(|k| (1.3 * k as f64).cos()).collect();
    let e = relative_difference(&f.apply(&y), &full.matrix.mul_vec(&y));
    assert!(e < 1e-12, "{label}: second product off by {e:.1e}");
    Ok(())
}

const P2: &str = "sin(pi*x)*cosh(y) + x*y^2";
const N2: [[&str; 2]; 2] = [["13/16", "3*sqrt(3)/16"], ["3*sqrt(3)/16", "7/16"]];

/// The full scheme with the deck's N tensor and Dirichlet faces on the jittered cloud.
fn deck_dirichlet() -> Setup<2> {
    setup(
        P2,
        &N2,
        "DDDD",
        SchemeKind::LukyanovVuik,
        GradientKind::Corrected,
    )
}

#[test]
fn the_factored_operator_equals_the_assembled_matrix_in_2d() {
    for (bc, scheme, gradient) in [
        ("DDDD", SchemeKind::LukyanovVuik, GradientKind::Corrected),
        ("DNRD", SchemeKind::LukyanovVuik, GradientKind::Corrected),
        ("RDND", SchemeKind::LvTensor, GradientKind::Quadratic),
        ("DDDD", SchemeKind::Brookshaw, GradientKind::Corrected),
        ("NNNN", SchemeKind::LukyanovVuik, GradientKind::Corrected),
    ] {
        let s = setup(P2, &N2, bc, scheme, gradient);
        let label = format!("{bc} {scheme} {gradient:?}");
        with_discretisation(&s, 20, |d| check(d, &label)).unwrap();
    }
    // the smooth map: widened quadratic rows at flux particles, with either gradient
    for gradient in [GradientKind::Corrected, GradientKind::Quadratic] {
        let mut s = setup(P2, &N2, "DNRN", SchemeKind::LvTensor, gradient);
        s.distribution = anisph::cloud::Distribution::Smooth { amplitude: 0.1 };
        with_discretisation(&s, 24, |d| check(d, "smooth map")).unwrap();
    }
}

#[test]
fn the_factored_operator_equals_the_assembled_matrix_in_3d() {
    let m = [
        ["1", "0.2", "0.1"],
        ["0.2", "0.5", "0.05"],
        ["0.1", "0.05", "0.25"],
    ];
    let s = setup(
        "sin(pi*x)*cosh(y) + x*y^2 + z^2",
        &m,
        "DDNDDR",
        SchemeKind::LukyanovVuik,
        GradientKind::Corrected,
    );
    with_discretisation(&s, 8, |d| check(d, "3D")).unwrap();
}

#[test]
fn without_a_deviatoric_part_the_factored_system_is_the_assembled_one() {
    let iso = [["1 + 0.5*sin(2*x + y)", "0"], ["0", "1 + 0.5*sin(2*x + y)"]];
    for (tensor, scheme) in [
        (&iso, SchemeKind::LukyanovVuik),
        (&N2, SchemeKind::LvSpherical),
    ] {
        let s = setup(P2, tensor, "DDDD", scheme, GradientKind::Corrected);
        with_discretisation(&s, 16, |d| {
            let full = assemble(&d.scheme, d.ctx, d.cloud, d.problem, 1e-2)?;
            let f = assemble_factored(d.scheme, d.ctx, d.cloud, d.problem, 1e-2)?;
            assert!(!f.is_factored(), "{scheme}");
            assert_eq!(f.system.matrix, full.matrix, "{scheme}");
            assert_eq!(f.system.rhs, full.rhs, "{scheme}");
            Ok(())
        })
        .unwrap();
    }
}

#[test]
fn gmres_with_amg_of_the_spherical_part_solves_the_factored_system() {
    with_discretisation(&deck_dirichlet(), 60, |d| {
        let full = assemble(&d.scheme, d.ctx, d.cloud, d.problem, 1e-2)?;
        let (direct, _) = anisph::linalg::SolverKind::Direct.solve(&full.matrix, &full.rhs)?;
        let f = assemble_factored(d.scheme, d.ctx, d.cloud, d.problem, 1e-2)?;
        let amg = Amg::new(&f.system.matrix, &Default::default())?;
        let params = KrylovParams {
            tolerance: 1e-10,
            ..KrylovParams::default()
        };
        let (x, info) = anisph::linalg::krylov_solve(
            KrylovMethod::Gmres,
            &f,
            &f.system.rhs,
            &params,
            &amg,
            0.0,
        )?;
        // the true residual of the assembled matrix meets the tolerance
        let r: Vec<f64> = full
            .matrix
            .mul_vec(&x)
            .iter()
            .zip(&full.rhs)
            .map(|(a, b)| b - a)
            .collect();
        let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
        let res = norm(&r) / norm(&full.rhs);
        assert!(res <= 1e-10 * 1.01, "residual {res:.2e}");
        assert!(
            info.iterations > 0 && info.iterations < 100,
            "{}",
            info.iterations
        );
        let e = relative_difference(&x, &direct);
        assert!(e < 1e-7, "factored GMRES vs LU: {e:.1e}");
        Ok(())
    })
    .unwrap();
}

#[test]
fn the_pipeline_keeps_the_deviatoric_part_factored_where_amg_of_the_spherical_part_solves() {
    use anisph::analysis::run_level;
    use anisph::linalg::{PrecondKind, SolverKind};
    use anisph::solve::{AmgMatrix, DeviatoricForm, SolveOptions};
    let base = deck_dirichlet();
    let with_options = |solver: SolverKind, solve_options: SolveOptions| Setup {
        solver,
        solve_options,
        ..base.clone()
    };
    let with = |solver: SolverKind| with_options(solver, SolveOptions::default());
    let gmres_amg = SolverKind::Krylov {
        method: KrylovMethod::Gmres,
        preconditioner: PrecondKind::Amg,
        params: KrylovParams::default(),
    };
    // n = 60: 3600 particles, about 7e4 non-zeros in the spherical part (auto: iterative)
    let (factored, sol) = run_level(&with(SolverKind::default()), 60).unwrap();
    assert!(factored.factored, "{}", factored.solve.solver);
    assert!(factored.solve.solver.contains("factored"));
    assert_eq!(sol.system.matrix.nnz(), factored.nnz);
    let (assembled, sol_a) = run_level(
        &with_options(
            SolverKind::default(),
            SolveOptions {
                deviatoric: DeviatoricForm::Assembled,
                ..SolveOptions::default()
            },
        ),
        60,
    )
    .unwrap();
    assert!(!assembled.factored);
    assert!(
        assembled.nnz > 2 * factored.nnz,
        "the deviatoric rows are longer"
    );
    let e = relative_difference(&sol.pressure, &sol_a.pressure);
    assert!(
        e < 1e-8,
        "factored and assembled solutions differ by {e:.1e}"
    );
    assert!((factored.err_p - assembled.err_p).abs() < 1e-6 * assembled.err_p);
    assert_eq!(factored.solve.iterations, assembled.solve.iterations);
    // an explicit GMRES + AMG too; the direct solver and ILU(0) need the matrix
    assert!(run_level(&with(gmres_amg), 30).unwrap().0.factored);
    let full_amg = SolveOptions {
        amg_matrix: AmgMatrix::Full,
        ..SolveOptions::default()
    };
    for setup in [
        with(SolverKind::Direct),
        with(SolverKind::Krylov {
            method: KrylovMethod::Gmres,
            preconditioner: PrecondKind::Ilu0,
            params: KrylovParams::default(),
        }),
        with_options(gmres_amg, full_amg),
    ] {
        let (r, _) = run_level(&setup, 30).unwrap();
        assert!(!r.factored, "{}", r.solve.solver);
    }
    // auto keeps LU for small systems and for pure Neumann (assembled, bordered)
    assert!(
        !run_level(&with(SolverKind::default()), 20)
            .unwrap()
            .0
            .factored
    );
    let mut neumann = with(SolverKind::default());
    neumann.problem.boundary = faces("NNNN");
    let (r, _) = run_level(&neumann, 60).unwrap();
    assert!(!r.factored && r.neumann.is_some(), "{}", r.solve.solver);
}

#[test]
fn auto_falls_back_on_the_lu_of_the_assembled_system_when_factored_gmres_fails() {
    use anisph::analysis::run_level;
    use anisph::linalg::SolverKind;
    let base = deck_dirichlet();
    let mut auto = SolverKind::default();
    auto.params_mut().unwrap().max_iterations = 1;
    let (r, sol) = run_level(
        &Setup {
            solver: auto,
            ..base.clone()
        },
        60,
    )
    .unwrap();
    assert!(
        r.solve.solver.starts_with("auto: direct (gmres+amg failed"),
        "{}",
        r.solve.solver
    );
    assert!(!r.factored, "the returned system is the assembled one");
    let (lu, sol_lu) = run_level(
        &Setup {
            solver: SolverKind::Direct,
            ..base
        },
        60,
    )
    .unwrap();
    assert_eq!(sol.system.matrix, sol_lu.system.matrix);
    assert_eq!(r.nnz, lu.nnz);
    let e = relative_difference(&sol.pressure, &sol_lu.pressure);
    assert!(e < 1e-12, "{e:.1e}");
}
