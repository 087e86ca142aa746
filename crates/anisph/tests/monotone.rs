//! Monotonicity: M-matrix schemes are recognised, the full scheme's loss of monotonicity at
//! strong anisotropy is measured, and Seibold's stencils are positive, exact and convergent.

use anisph::analysis::deck::{self, DeckParams};
use anisph::analysis::monotone::{analyse, MonotoneParams};
use anisph::analysis::study::{run_levels, StudyRow};
use anisph::analysis::sweep::{rotated, rotated_test};
use anisph::analysis::{with_discretisation, Setup};
use anisph::assembly::operator;
use anisph::cloud::Distribution;
use anisph::problem::Problem;
use anisph::scheme::SchemeKind;
use anisph::solve::Limiter;

fn setup(problem: Problem<2>, scheme: SchemeKind, distribution: Distribution) -> Setup<2> {
    Setup {
        scheme,
        distribution,
        ..Setup::new(problem)
    }
}

fn tensor_strings<const D: usize>(m: [[f64; D]; D]) -> [[String; D]; D] {
    std::array::from_fn(|r| std::array::from_fn(|c| format!("{:.17e}", m[r][c])))
}

fn problem(m: [[f64; 2]; 2]) -> Problem<2> {
    let t = tensor_strings(m);
    let refs: [[&str; 2]; 2] = std::array::from_fn(|r| std::array::from_fn(|c| t[r][c].as_str()));
    Problem::manufactured(deck::EXACT, &refs).unwrap()
}

#[test]
fn brookshaw_and_cleary_monaghan_are_m_matrices_for_scalar_mobility() {
    let p = Problem::manufactured(
        deck::EXACT,
        &[["1 + 0.5*sin(2*x + y)", "0"], ["0", "1 + 0.5*sin(2*x + y)"]],
    )
    .unwrap();
    for scheme in [SchemeKind::Brookshaw, SchemeKind::ClearyMonaghan] {
        for dist in [
            Distribution::Uniform,
            Distribution::Jitter {
                amplitude: 0.3,
                seed: 3,
            },
        ] {
            let s = setup(p.clone(), scheme, dist);
            let r =
                with_discretisation(&s, 16, |d| analyse(d, &MonotoneParams::default())).unwrap();
            assert!(
                r.z_matrix,
                "{scheme} {dist}: {} positive off-diagonals",
                r.positive_offdiagonals
            );
            assert_eq!(r.m_matrix_certificate, Some(true), "{scheme} {dist}");
            assert_eq!(r.inverse_negative_entries, Some(0), "{scheme} {dist}");
            assert_eq!(r.rows_not_diagonally_dominant, 0, "{scheme} {dist}");
            assert_eq!(r.unknowns_not_connected, 0);
            assert!(
                r.dmp_max_violation == 0.0 && r.source_undershoot == 0.0,
                "{scheme} {dist}"
            );
            assert!(r.is_monotone());
        }
    }
}

#[test]
fn full_scheme_is_flagged_non_monotone_at_1000_to_1_with_the_undershoot_measured() {
    let r = rotated_test(
        SchemeKind::LukyanovVuik,
        Distribution::Uniform,
        20,
        1000.0,
        anisph::solve::Limiter::None,
    )
    .unwrap();
    assert!(!r.report.is_monotone());
    assert!(!r.report.z_matrix);
    assert!(r.report.inverse_negative_entries.unwrap() > 0);
    assert!(
        r.min_p < 0.0 && r.undershoot_relative > 1e-3,
        "min p = {}, relative {}",
        r.min_p,
        r.undershoot_relative
    );
    assert!(r.report.source_undershoot > 1e-3);
    let b = r.report.bouchon.unwrap();
    assert!(b.ratio > 0.3, "||A~||/m = {}", b.ratio);
    // the same analysis at ratio 2 finds no negative entry of the inverse (the prototype's, docs/method.md §14)
    let s = setup(
        problem(rotated(2.0, 30.0)),
        SchemeKind::LukyanovVuik,
        Distribution::Uniform,
    );
    let mild = with_discretisation(&s, 16, |d| analyse(d, &MonotoneParams::default())).unwrap();
    assert_eq!(mild.inverse_negative_entries, Some(0));
    assert!(mild.bouchon.unwrap().ratio < 0.2);
}

/// Above `AUTO_DIRECT_LIMIT` non-zeros the analysis solves with GMRES + AMG; its DMP numbers
/// and certificates match the sparse LU's.
#[test]
fn analysis_by_gmres_amg_matches_the_direct_one() {
    let iso = "1 + 0.5*sin(2*x + y)";
    let cases = [
        (
            Problem::manufactured(deck::EXACT, &[[iso, "0"], ["0", iso]]).unwrap(),
            SchemeKind::ClearyMonaghan,
        ),
        (problem(rotated(4.0, 30.0)), SchemeKind::LukyanovVuik),
    ];
    let direct = MonotoneParams {
        solver: anisph::linalg::SolverKind::Direct,
        ..MonotoneParams::default()
    };
    for (p, scheme) in cases {
        let s = setup(
            p,
            scheme,
            Distribution::Jitter {
                amplitude: 0.2,
                seed: 5,
            },
        );
        let (auto, lu) = with_discretisation(&s, 60, |d| {
            Ok((
                analyse(d, &MonotoneParams::default())?,
                analyse(d, &direct)?,
            ))
        })
        .unwrap();
        assert!(
            auto.solves.contains("gmres+amg"),
            "{scheme}: {}",
            auto.solves
        );
        assert!(lu.solves.starts_with("direct"), "{scheme}: {}", lu.solves);
        assert_eq!(
            auto.m_matrix_certificate, lu.m_matrix_certificate,
            "{scheme}"
        );
        for (a, b, what) in [
            (auto.dmp_overshoot, lu.dmp_overshoot, "overshoot"),
            (auto.dmp_undershoot, lu.dmp_undershoot, "undershoot"),
            (
                auto.source_undershoot,
                lu.source_undershoot,
                "source undershoot",
            ),
        ] {
            assert!((a - b).abs() <= 1e-10, "{scheme} {what}: {a:e} vs {b:e}");
        }
        assert_eq!(
            auto.bouchon.map(|b| b.spherical_m_matrix),
            lu.bouchon.map(|b| b.spherical_m_matrix),
            "{scheme}"
        );
    }
}

#[test]
fn seibold_is_an_m_matrix_wherever_its_lp_is_feasible() {
    let mut feasible_cases = 0;
    for ratio in [1.0, 4.0, 10.0, 100.0] {
        for angle in [0.0, 30.0, 45.0] {
            let s = setup(
                problem(rotated(ratio, angle)),
                SchemeKind::Seibold,
                Distribution::Uniform,
            );
            let r =
                with_discretisation(&s, 16, |d| analyse(d, &MonotoneParams::default())).unwrap();
            if r.infeasible_rows == 0 {
                feasible_cases += 1;
                assert!(
                    r.z_matrix && r.m_matrix_certificate == Some(true),
                    "ratio {ratio} at {angle}"
                );
                assert_eq!(r.inverse_negative_entries, Some(0));
                assert!(r.dmp_max_violation == 0.0 && r.source_undershoot == 0.0);
            } else {
                assert!(
                    r.flags.infeasible_stencil.iter().filter(|f| **f).count() == r.infeasible_rows
                );
            }
        }
    }
    assert!(feasible_cases >= 10, "{feasible_cases}");
}

#[test]
fn seibold_stencils_are_exact_for_quadratics_at_every_interior_particle() {
    let m = rotated(4.0, 30.0);
    let s = setup(
        problem(m),
        SchemeKind::Seibold,
        Distribution::Jitter {
            amplitude: 0.3,
            seed: 9,
        },
    );
    with_discretisation(&s, 12, |d| {
        let l = operator(&d.scheme, d.ctx);
        // p = x^2 - 3xy + 2y^2: M : H = 2 m_xx - 6 m_xy + 4 m_yy
        let p: Vec<f64> = d
            .cloud
            .positions
            .iter()
            .map(|x| x[0] * x[0] - 3.0 * x[0] * x[1] + 2.0 * x[1] * x[1])
            .collect();
        let exact = 2.0 * m[0][0] - 6.0 * m[0][1] + 4.0 * m[1][1];
        let lp = l.mul_vec(&p);
        for i in d.cloud.interior() {
            assert!(
                (lp[i] - exact).abs() < 1e-6 * exact.abs(),
                "particle {i}: {} vs {exact}",
                lp[i]
            );
        }
        Ok(())
    })
    .unwrap();
}

#[test]
fn seibold_converges_at_second_order_up_to_ratio_4() {
    let params = DeckParams {
        scheme: SchemeKind::Seibold,
        ..DeckParams::default()
    };
    // deck rows: D and N (ratio 4) on uniform and highly distorted (jitter 0.3) particles
    for index in [0, 2, 3, 5] {
        let (_, s) = deck::setups(&params).unwrap().swap_remove(index);
        let r = StudyRow::new(
            String::new(),
            String::new(),
            run_levels(&s, &[20, 40, 80], |_| {}).unwrap(),
        );
        assert!(
            r.alpha_p.unwrap() >= 1.8,
            "row {index}: alpha_p = {:?}",
            r.alpha_p
        );
    }
    let s = setup(
        problem(rotated(2.0, 45.0)),
        SchemeKind::Seibold,
        Distribution::Jitter {
            amplitude: 0.3,
            seed: 7,
        },
    );
    let r = StudyRow::new(
        String::new(),
        String::new(),
        run_levels(&s, &[20, 40, 80], |_| {}).unwrap(),
    );
    assert!(r.alpha_p.unwrap() >= 1.8, "ratio 2 at 45: {:?}", r.alpha_p);
}

#[test]
fn seibold_is_an_m_matrix_at_ratios_1e3_and_1e4_rotated_on_lattice_and_jitter() {
    // the search in the tensor's metric with the boundary crossings finds a positive stencil
    // for every row; the balls alone (metric_widenings = 0) do not
    let jitter = Distribution::Jitter {
        amplitude: 0.3,
        seed: 7,
    };
    for dist in [Distribution::Uniform, jitter] {
        for (ratio, angle) in [(1e3, 22.5), (1e3, 30.0), (1e4, 22.5), (1e4, 45.0)] {
            let s = setup(problem(rotated(ratio, angle)), SchemeKind::Seibold, dist);
            let r =
                with_discretisation(&s, 16, |d| analyse(d, &MonotoneParams::default())).unwrap();
            let at = format!("ratio {ratio} at {angle} on {dist}");
            assert_eq!(r.infeasible_rows, 0, "{at}");
            assert!(r.z_matrix && r.m_matrix_certificate == Some(true), "{at}");
            assert_eq!(r.inverse_negative_entries, Some(0), "{at}");
            assert!(
                r.dmp_max_violation <= 1e-12,
                "{at}: {}",
                r.dmp_max_violation
            );
            assert!(
                r.source_undershoot <= 1e-12,
                "{at}: {}",
                r.source_undershoot
            );
        }
    }
    let mut s = setup(
        problem(rotated(1e3, 30.0)),
        SchemeKind::Seibold,
        Distribution::Uniform,
    );
    s.seibold.metric_widenings = 0;
    let r = with_discretisation(&s, 16, |d| analyse(d, &MonotoneParams::default())).unwrap();
    assert!(r.infeasible_rows > 100, "{} rows", r.infeasible_rows);
}

/// The 3D problem with `exact` and $M = Q\,\mathrm{diag}(1, r^{-1}, r^{-1})\,Q^T$,
/// $Q = R_z(30°) R_y(30°)$.
fn rotated_3d(ratio: f64, exact: &str) -> Problem<3> {
    let (s, c) = 30f64.to_radians().sin_cos();
    let rz = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]];
    let ry = [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]];
    let q: [[f64; 3]; 3] =
        std::array::from_fn(|i| std::array::from_fn(|j| (0..3).map(|k| rz[i][k] * ry[k][j]).sum()));
    let l = [1.0, 1.0 / ratio, 1.0 / ratio];
    let m: [[f64; 3]; 3] = std::array::from_fn(|i| {
        std::array::from_fn(|j| (0..3).map(|k| q[i][k] * l[k] * q[j][k]).sum())
    });
    let t = tensor_strings(m);
    let refs: [[&str; 3]; 3] = std::array::from_fn(|r| std::array::from_fn(|c| t[r][c].as_str()));
    Problem::<3>::manufactured(exact, &refs).unwrap()
}

#[test]
fn seibold_is_an_m_matrix_at_ratio_1e3_rotated_in_3d() {
    // M = Q diag(1, 1e-3, 1e-3) Q^T, Q = Rz(30 deg) Ry(30 deg): one strong direction off every
    // axis; the balls alone leave every row without a positive stencil
    let p = rotated_3d(1000.0, "sin(x)*sinh(y) + z^2");
    let jitter = Distribution::Jitter {
        amplitude: 0.3,
        seed: 7,
    };
    for dist in [Distribution::Uniform, jitter] {
        let mut s = Setup {
            scheme: SchemeKind::Seibold,
            distribution: dist,
            ..Setup::new(p.clone())
        };
        let r = with_discretisation(&s, 8, |d| analyse(d, &MonotoneParams::default())).unwrap();
        assert_eq!(r.infeasible_rows, 0, "{dist}");
        assert!(r.z_matrix && r.m_matrix_certificate == Some(true), "{dist}");
        assert_eq!(r.inverse_negative_entries, Some(0), "{dist}");
        assert!(
            r.dmp_max_violation <= 1e-12 && r.source_undershoot <= 1e-12,
            "{dist}"
        );
        s.seibold.metric_widenings = 0;
        let r = with_discretisation(&s, 8, |d| analyse(d, &MonotoneParams::default())).unwrap();
        assert_eq!(r.infeasible_rows, 343, "{dist}: the balls alone");
    }
}

/// The direction-turning tensor of `cases/rotating_aniso_2d.toml`:
/// $(1 + x) R(t)\,\mathrm{diag}(1, 10^{-3}) R(t)^T$, $t = \pi/6 + xy/2$.
fn turning_problem() -> Problem<2> {
    let t = "(pi/6 + 0.5*x*y)";
    let (c2, s2) = (format!("cos{t}^2"), format!("sin{t}^2"));
    let cs = format!("(1 + x)*(1 - 1e-3)*cos{t}*sin{t}");
    let xx = format!("(1 + x)*({c2} + 1e-3*{s2})");
    let yy = format!("(1 + x)*({s2} + 1e-3*{c2})");
    Problem::manufactured(deck::EXACT, &[[&xx, &cs], [&cs, &yy]]).unwrap()
}

fn limited(mut s: Setup<2>) -> Setup<2> {
    s.solve_options.limiter = Limiter::Afc;
    s
}

/// The flux-corrected solve (`limiter = "afc"`) keeps the maximum principle where the linear
/// schemes lose it: the SPH schemes at 1000:1 rotated 30°, and seibold where the tensor's
/// direction turns at 1000:1 (rows without a positive stencil); lattice and jitter 0.3.
#[test]
fn the_afc_limiter_keeps_the_maximum_principle_where_the_linear_schemes_lose_it() {
    let rotated_1e3 = problem(rotated(1000.0, 30.0));
    let cases = [
        (SchemeKind::LukyanovVuik, rotated_1e3.clone()),
        (SchemeKind::Brookshaw, rotated_1e3),
        (SchemeKind::Seibold, turning_problem()),
    ];
    let params = MonotoneParams {
        limiter: Limiter::Afc,
        ..MonotoneParams::default()
    };
    for (scheme, p) in cases {
        for dist in [
            Distribution::Uniform,
            Distribution::Jitter {
                amplitude: 0.3,
                seed: 7,
            },
        ] {
            let s = setup(p.clone(), scheme, dist);
            let r = with_discretisation(&s, 16, |d| analyse(d, &params)).unwrap();
            let l = r.limited.expect("the limited checks ran");
            println!(
                "{scheme} {dist}: linear undershoot {:.2e}; afc: {} rows, DMP {:.1e}, source {:.1e}, Picard {} / {}",
                r.source_undershoot,
                l.rows_with_negative_couplings,
                l.dmp_max_violation,
                l.source_undershoot,
                l.dmp_picard_iterations,
                l.source_picard_iterations
            );
            // the linear scheme undershoots (so the test can fail), the limited one does not
            assert!(r.source_undershoot > 1e-3, "{scheme} {dist}");
            assert!(l.rows_with_negative_couplings > 0, "{scheme} {dist}");
            assert!(l.dmp_max_violation <= 1e-12, "{scheme} {dist}: {l:?}");
            assert!(l.source_undershoot <= 1e-12, "{scheme} {dist}: {l:?}");
            assert!(r.is_monotone(), "{scheme} {dist}");
        }
    }
}

/// Where nothing is negative (seibold, constant tensor at 100:1: an M-matrix) the limiter
/// changes nothing: one Picard step, the linear solution.
#[test]
fn the_afc_limiter_leaves_an_m_matrix_scheme_alone() {
    let s = setup(
        problem(rotated(100.0, 22.5)),
        SchemeKind::Seibold,
        Distribution::Uniform,
    );
    let plain = run_levels(&s, &[20], |_| {}).unwrap();
    let afc = run_levels(&limited(s), &[20], |_| {}).unwrap();
    let report = afc[0].limiter.as_ref().unwrap();
    assert_eq!(report.rows_with_negative_couplings, 0);
    assert_eq!(report.picard_iterations, 1);
    let rel = (afc[0].err_p - plain[0].err_p).abs() / plain[0].err_p;
    assert!(rel < 1e-9, "{} vs {}", afc[0].err_p, plain[0].err_p);
}

/// The limiter keeps the order where it cuts fluxes: lv-tensor with the quadratic gradient (the
/// scheme that is second order on jitter at this anisotropy without the limiter) at 1000:1
/// rotated 30° on a solution with an interior peak (rows limited at the solution on every
/// level), and seibold with the quadratic gradient on the turning tensor; lattice and jitter
/// 0.3.
#[test]
fn the_afc_limiter_keeps_second_order_at_1000_to_1() {
    let m = tensor_strings(rotated(1000.0, 30.0));
    let refs: [[&str; 2]; 2] = std::array::from_fn(|r| std::array::from_fn(|c| m[r][c].as_str()));
    let peak = Problem::manufactured("sin(pi*x)*sin(pi*y) + 0.5*x*y", &refs).unwrap();
    for dist in [
        Distribution::Uniform,
        Distribution::Jitter {
            amplitude: 0.3,
            seed: 7,
        },
    ] {
        let mut lv = limited(setup(peak.clone(), SchemeKind::LvTensor, dist));
        lv.gradient = anisph::operators::GradientKind::Quadratic;
        let mut seibold = limited(setup(turning_problem(), SchemeKind::Seibold, dist));
        seibold.gradient = anisph::operators::GradientKind::Quadratic;
        for (name, s, must_limit) in [("lv-tensor", lv, true), ("seibold", seibold, false)] {
            let levels = run_levels(&s, &[20, 40, 80], |_| {}).unwrap();
            let limited_rows: Vec<usize> = (levels.iter())
                .map(|l| l.limiter.as_ref().unwrap().limited_rows)
                .collect();
            let row = StudyRow::new(name.into(), dist.to_string(), levels);
            let (ap, au) = (row.alpha_p.unwrap(), row.alpha_u.unwrap());
            println!(
                "{name} {dist}: alpha_p {ap:.2}, alpha_u {au:.2}, limited rows {limited_rows:?}"
            );
            if must_limit {
                assert!(limited_rows.iter().all(|&k| k > 0), "{name} {dist}");
            }
            assert!(ap >= 1.8 && au >= 1.5, "{name} {dist}: {ap} {au}");
        }
    }
}

/// In 3D at 1000:1 (`cases/rotated_aniso_3d.toml`'s tensor): lv-tensor with the quadratic
/// gradient undershoots; with the limiter it keeps the maximum principle on the lattice and on
/// jitter 0.3 (n = 8), and converges with α_p ≥ 1.7, α_u ≥ 1.5 over n = 12–24 (lattice).
#[test]
fn the_afc_limiter_keeps_the_maximum_principle_and_the_order_in_3d() {
    let p = rotated_3d(1000.0, "sin(pi*x)*cosh(y) + x*y^2 + z^2");
    let params = MonotoneParams {
        limiter: Limiter::Afc,
        ..MonotoneParams::default()
    };
    let jitter = Distribution::Jitter {
        amplitude: 0.3,
        seed: 7,
    };
    for dist in [Distribution::Uniform, jitter] {
        let mut s = Setup {
            scheme: SchemeKind::LvTensor,
            distribution: dist,
            ..Setup::new(p.clone())
        };
        s.gradient = anisph::operators::GradientKind::Quadratic;
        s.solve_options.limiter = Limiter::Afc;
        let r = with_discretisation(&s, 8, |d| analyse(d, &params)).unwrap();
        let l = r.limited.unwrap();
        assert!(
            r.source_undershoot > 1e-3,
            "{dist}: {}",
            r.source_undershoot
        );
        assert!(
            l.dmp_max_violation <= 1e-12 && l.source_undershoot <= 1e-12,
            "{dist}: {l:?}"
        );
        if dist == Distribution::Uniform {
            let levels = run_levels(&s, &[12, 16, 20, 24], |_| {}).unwrap();
            let row = StudyRow::new("3D".into(), dist.to_string(), levels);
            let (ap, au) = (row.alpha_p.unwrap(), row.alpha_u.unwrap());
            println!("3D {dist}: alpha_p {ap:.2}, alpha_u {au:.2}");
            assert!(ap >= 1.7 && au >= 1.5, "{ap} {au}");
        }
    }
}
