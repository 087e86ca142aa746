//! Neumann, Robin and pure-Neumann boundary conditions: manufactured-solution convergence in
//! 2D and 3D, the compatibility defect of pure-Neumann data, and the error for incompatible data.

mod common;

use anisph::analysis::study::{run_levels, StudyRow};
use anisph::analysis::{run_level, Setup};
use anisph::operators::GradientKind;
use anisph::problem::expr::Expr;
use anisph::problem::{BoundaryConditions, FaceCondition, Problem, ScalarField};
use anisph::scheme::SchemeKind;
use common::faces;

const P2: &str = "sin(pi*x)*cosh(y) + x*y^2";
const N2: [[&str; 2]; 2] = [["13/16", "3*sqrt(3)/16"], ["3*sqrt(3)/16", "7/16"]];

fn study<const D: usize>(setup: &Setup<D>, levels: &[usize]) -> StudyRow {
    StudyRow::new(
        String::new(),
        String::new(),
        run_levels(setup, levels, |_| {}).unwrap(),
    )
}

fn setup2(bc: &str, scheme: SchemeKind, gradient: GradientKind) -> Setup<2> {
    common::setup(P2, &N2, bc, scheme, gradient)
}

#[test]
fn lv_tensor_is_second_order_with_neumann_and_robin_faces_in_2d() {
    for bc in ["DNNN", "DRRR", "NDND"] {
        let r = study(
            &setup2(bc, SchemeKind::LvTensor, GradientKind::Quadratic),
            &[20, 40, 80],
        );
        let (ap, au) = (r.alpha_p.unwrap(), r.alpha_u.unwrap());
        assert!(
            ap >= 1.8 && au >= 1.5,
            "{bc}: alpha_p = {ap}, alpha_u = {au}"
        );
    }
}

#[test]
fn lukyanov_vuik_with_neumann_faces_converges_but_not_at_second_order() {
    // measured (jitter 0.3, quadratic gradient): alpha_p 1.29 (DNNN), 0.91 (DRRR), 0.97 (NDND);
    // the scalar normalisation's boundary-layer inconsistency is no longer hidden by Dirichlet data
    for bc in ["DNNN", "DRRR", "NDND"] {
        let r = study(
            &setup2(bc, SchemeKind::LukyanovVuik, GradientKind::Quadratic),
            &[20, 40, 80],
        );
        let ap = r.alpha_p.unwrap();
        assert!(ap >= 0.8, "{bc}: alpha_p = {ap}");
        assert!(
            r.levels[2].err_p < r.levels[0].err_p / 2.0,
            "{bc}: error does not fall"
        );
    }
}

#[test]
fn three_dimensional_neumann_and_robin_faces_converge() {
    let mut problem = Problem::<3>::manufactured(
        "sin(pi*x)*cosh(y) + x*y^2 + z^2",
        &[
            ["1", "0.2", "0.1"],
            ["0.2", "0.5", "0.05"],
            ["0.1", "0.05", "0.25"],
        ],
    )
    .unwrap();
    problem.boundary = faces("DNRNNR");
    let setup = Setup {
        scheme: SchemeKind::LvTensor,
        gradient: GradientKind::Quadratic,
        ..Setup::new(problem)
    };
    let r = study(&setup, &[8, 12, 16]);
    let ap = r.alpha_p.unwrap();
    assert!(ap >= 1.5, "3D alpha_p = {ap}");
}

#[test]
fn pure_neumann_converges_and_reports_its_compatibility_defect() {
    let setup = setup2("NNNN", SchemeKind::LvTensor, GradientKind::Quadratic);
    let mut defects = Vec::new();
    let levels: Vec<_> = [20, 40, 80]
        .iter()
        .map(|&n| {
            let (r, _) = run_level(&setup, n).unwrap();
            let c = r.neumann.expect("pure Neumann is detected");
            assert!(c.compatibility.relative < c.compatibility.tolerance);
            defects.push(c.compatibility.relative);
            r
        })
        .collect();
    // the quadrature defect of compatible data falls with the spacing
    assert!(defects[2] < defects[0] / 4.0, "defects {defects:?}");
    let r = StudyRow::new(String::new(), String::new(), levels);
    let ap = r.alpha_p.unwrap();
    assert!(ap >= 1.8, "pure Neumann alpha_p = {ap}");
}

/// A pure-Neumann system above `auto`'s LU limit is solved by GMRES (or BiCGStab) + AMG on
/// $A + e w^T$ (docs/method.md §8); its solution, multiplier and errors equal the bordered LU's.
#[test]
fn pure_neumann_krylov_solve_equals_the_bordered_lu() {
    let mut setup = setup2("NNNN", SchemeKind::LvTensor, GradientKind::Quadratic);
    setup.solver = anisph::linalg::SolverKind::Direct;
    let (lu, lu_sol) = run_level(&setup, 60).unwrap();
    assert_eq!(lu.solve.solver, "direct");
    for name in ["auto", "gmres+amg", "bicgstab+amg", "gmres+ilu0"] {
        setup.solver = name.parse().unwrap();
        let (k, sol) = run_level(&setup, 60).unwrap();
        assert!(
            k.solve.solver.contains("pure Neumann"),
            "{name}: {}",
            k.solve.solver
        );
        assert!(
            k.solve.residual <= 1e-9,
            "{name}: residual {}",
            k.solve.residual
        );
        let scale = lu_sol.pressure.iter().fold(0.0_f64, |m, p| m.max(p.abs()));
        let diff = sol
            .pressure
            .iter()
            .zip(&lu_sol.pressure)
            .fold(0.0_f64, |m, (a, b)| m.max((a - b).abs()));
        assert!(diff <= 1e-7 * scale, "{name}: max |p - p_LU| = {diff:e}");
        let (m, m_lu) = (
            k.neumann.unwrap().multiplier,
            lu.neumann.unwrap().multiplier,
        );
        assert!(
            (m - m_lu).abs() <= 1e-6 * m_lu.abs().max(1e-12),
            "{name}: {m} vs {m_lu}"
        );
        assert!((k.err_p - lu.err_p).abs() <= 1e-6 * lu.err_p, "{name}");
    }
}

#[test]
fn pure_neumann_with_incompatible_data_is_an_input_error() {
    // g = 1 with zero outflow: the integral of g is 1, the boundary flux 0
    let mut problem = Problem::<2>::new(
        anisph::problem::TensorField::Constant(
            anisph::geometry::SymTensor::new([[1.0, 0.0], [0.0, 1.0]], 0, &[0.0; 2]).unwrap(),
        ),
        ScalarField::Constant(1.0),
        ScalarField::Constant(0.0),
    );
    problem.boundary =
        BoundaryConditions::new(vec![
            FaceCondition::Neumann(Some(Expr::parse("0").unwrap()));
            4
        ]);
    let err = run_level(&Setup::new(problem.clone()), 10).unwrap_err();
    assert!(
        matches!(err, anisph::Error::IncompatibleNeumann { .. }) && err.is_input_error(),
        "{err}"
    );
    assert!(err.to_string().contains("incompatible"), "{err}");
    // the same source with the balancing outflow q = 1/4 per face is accepted
    problem.boundary = BoundaryConditions::new(vec![
        FaceCondition::Neumann(Some(
            Expr::parse("0.25").unwrap()
        ));
        4
    ]);
    let (r, _) = run_level(&Setup::new(problem), 10).unwrap();
    assert!(r.neumann.unwrap().compatibility.relative < 1e-12);
}

#[test]
fn neumann_without_a_flux_formula_or_exact_solution_is_rejected() {
    let mut problem = Problem::<2>::new(
        anisph::problem::TensorField::Constant(
            anisph::geometry::SymTensor::new([[1.0, 0.0], [0.0, 1.0]], 0, &[0.0; 2]).unwrap(),
        ),
        ScalarField::Constant(1.0),
        ScalarField::Constant(0.0),
    );
    problem.boundary = faces("DNDD");
    let err = run_level(&Setup::new(problem), 10).unwrap_err();
    assert!(err.to_string().contains("boundary.right"), "{err}");
}

#[test]
fn fused_assembly_equals_rows_then_restriction_bit_for_bit() {
    use anisph::analysis::with_discretisation;
    use anisph::assembly::{assemble, base_rhs, restrict, system_rows};
    // Dirichlet, Neumann and Robin faces: flux rows, Dirichlet columns and interior rows
    for (bc, scheme) in [
        ("DNRD", SchemeKind::LukyanovVuik),
        ("RDND", SchemeKind::ClearyMonaghan),
        ("DDDD", SchemeKind::LvTensor),
    ] {
        let setup = setup2(bc, scheme, GradientKind::Corrected);
        with_discretisation(&setup, 24, |d| {
            let fused = assemble(&d.scheme, d.ctx, d.cloud, d.problem, 1e-2)?;
            let rows = system_rows(
                &d.scheme,
                d.ctx,
                d.cloud,
                &d.problem.mobility,
                &d.problem.boundary.rows,
            );
            let two_step = restrict(
                &rows,
                d.cloud,
                &base_rhs(d.cloud, d.problem),
                &d.problem.dirichlet,
            );
            assert_eq!(fused.matrix, two_step.matrix, "{bc} {scheme}");
            assert_eq!(fused.rhs, two_step.rhs, "{bc} {scheme}");
            assert_eq!(fused.unknowns, two_step.unknowns, "{bc} {scheme}");
            assert!(fused.unknowns.len() < d.cloud.len());
            Ok(())
        })
        .unwrap();
    }
}

/// `-sum_L d.w_L / sum_L |d.w_L|` of a gradient row in the direction `d`: the sign and weight
/// of a flux row's diagonal.
fn diagonal_ratio(weights: &[[f64; 2]], d: &[f64; 2]) -> f64 {
    let c: Vec<f64> = weights.iter().map(|w| w[0] * d[0] + w[1] * d[1]).collect();
    -c.iter().sum::<f64>() / c.iter().map(|v| v.abs()).sum::<f64>()
}

#[test]
fn flux_rows_on_a_jittered_curved_boundary_have_positive_diagonals_and_stay_quadratic_exact() {
    use anisph::operators::{SphOperators, FLUX_DIAGONAL_RATIO};
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../cases/plate_holes_2d.toml");
    let case = anisph::io::Case::from_path(&path).unwrap();
    let setup = case.setup::<2>().unwrap();
    let m = [[0.8, 0.2 * 3f64.sqrt()], [0.2 * 3f64.sqrt(), 0.4]];
    let mut signed_wrong_by_the_plain_fit = 0;
    for seed in [7, 8, 9] {
        let jitter = anisph::cloud::Distribution::Jitter {
            amplitude: 0.3,
            seed,
        };
        let g = setup.geometry.as_ref().unwrap();
        let c = anisph::cloud::shaped_lattice(g, 80, setup.kappa, jitter).unwrap();
        let nl = anisph::neighbours::cell_grid(&c.positions, 2.0 * c.smoothing_length);
        let ops = SphOperators::new(&c, &nl, &setup.kernel)
            .unwrap()
            .with_quadratic_gradient();
        let s = c.surface.as_ref().unwrap();
        // the holes' particles (parts 1 and 2, face tags 2 and 4) are the flux particles
        for (i, n) in s
            .normals
            .iter()
            .enumerate()
            .filter(|&(i, _)| c.faces[i] & 0b110 != 0)
        {
            let d = [
                m[0][0] * n[0] + m[0][1] * n[1],
                m[1][0] * n[0] + m[1][1] * n[1],
            ];
            let row = ops.flux_gradient_row(i, &d);
            let ratio = diagonal_ratio(&row.weights, &d);
            assert!(
                ratio >= FLUX_DIAGONAL_RATIO,
                "seed {seed}, particle {i}: ratio {ratio}"
            );
            // exact for a quadratic
            let f = |x: &[f64; 2]| {
                1.0 + 2.0 * x[0] - x[1] + 3.0 * x[0] * x[0] - x[0] * x[1] + 0.5 * x[1] * x[1]
            };
            let xi = c.positions[i];
            let gx: [f64; 2] = std::array::from_fn(|k| {
                row.columns
                    .iter()
                    .zip(&row.weights)
                    .map(|(&j, w)| w[k] * (f(&c.positions[j as usize]) - f(&xi)))
                    .sum()
            });
            let exact = [2.0 + 6.0 * xi[0] - xi[1], -1.0 - xi[0] + xi[1]];
            assert!(
                (gx[0] - exact[0]).abs() + (gx[1] - exact[1]).abs() < 1e-8,
                "seed {seed}, particle {i}: {gx:?} vs {exact:?}"
            );
            let plain = ops.quadratic_gradient_row(i).unwrap();
            signed_wrong_by_the_plain_fit += usize::from(diagonal_ratio(&plain.weights, &d) <= 0.0);
        }
    }
    // the defect the choice removes: the plain least-squares fit signs some diagonals wrong
    assert!(signed_wrong_by_the_plain_fit > 0);
}
