//! Discontinuous, random and smooth heterogeneous media: the two-layer test, regions in case
//! files, lognormal fields, and second order where M(r) varies smoothly (flux faces, pure
//! Neumann, jittered clouds in 1D/2D/3D, the smooth map).

mod common;

use anisph::analysis::distortion::Variant;
use anisph::analysis::layered::{self, TwoLayer};
use anisph::cloud::Distribution;
use anisph::io::Case;
use anisph::operators::GradientKind;
use anisph::scheme::SchemeKind;

fn variant(scheme: SchemeKind) -> Variant {
    Variant {
        scheme,
        gradient: GradientKind::Corrected,
    }
}

/// Measured (uniform lattice, levels 20, 60, 100): cleary-monaghan 0.95 (isotropic layers),
/// lukyanov-vuik 1.18 / 1.09, lv-tensor 1.03 / 1.11 (isotropic / anisotropic layers).
#[test]
fn harmonic_schemes_converge_across_a_jump_at_first_order_or_better() {
    for (ratio, schemes) in [
        (
            1.0,
            vec![
                SchemeKind::ClearyMonaghan,
                SchemeKind::LvSpherical,
                SchemeKind::LukyanovVuik,
                SchemeKind::LvTensor,
            ],
        ),
        (0.25, vec![SchemeKind::LukyanovVuik, SchemeKind::LvTensor]),
    ] {
        let test = TwoLayer {
            ratio,
            ..TwoLayer::default()
        };
        let variants: Vec<_> = schemes.into_iter().map(variant).collect();
        let rows = layered::run(
            &test,
            &variants,
            &[Distribution::Uniform],
            &[20, 60, 100],
            &Default::default(),
        )
        .unwrap();
        for r in rows {
            let ap = r.alpha_p.unwrap();
            assert!(ap >= 0.9, "ratio {ratio}, {}: alpha_p = {ap}", r.scheme);
            assert!(r.interface_error.is_finite() && r.elsewhere_error.is_finite());
            assert!(r.err_p[2] < r.err_p[0] / 3.0, "{}: {:?}", r.scheme, r.err_p);
        }
    }
}

/// On jittered clouds (eps = 0.3) the fitted order over three levels depends on the seed:
/// measured 0.69-1.25 for lukyanov-vuik and lv-tensor over seeds 2, 3, 7. Before the
/// flux-consistent first-moment term (`SchemeContext::pair_mobilities`) the error stalled or grew.
#[test]
fn harmonic_schemes_converge_across_a_jump_on_jittered_clouds() {
    let variants = [
        variant(SchemeKind::LukyanovVuik),
        variant(SchemeKind::LvTensor),
    ];
    for ratio in [1.0, 0.25] {
        let test = TwoLayer {
            ratio,
            ..TwoLayer::default()
        };
        for seed in [2, 3, 7] {
            let d = [Distribution::Jitter {
                amplitude: 0.3,
                seed,
            }];
            for r in
                layered::run(&test, &variants, &d, &[20, 60, 100], &Default::default()).unwrap()
            {
                let ap = r.alpha_p.unwrap();
                assert!(
                    ap >= 0.6,
                    "ratio {ratio}, seed {seed}, {}: alpha_p = {ap}",
                    r.scheme
                );
                assert!(
                    r.err_p[1] < r.err_p[0] && r.err_p[2] < r.err_p[0] / 2.5,
                    "{:?}",
                    r.err_p
                );
            }
        }
    }
}

#[test]
fn seibold_refuses_a_discontinuous_medium() {
    let rows = layered::run(
        &TwoLayer::default(),
        &[variant(SchemeKind::Seibold)],
        &[Distribution::Uniform],
        &[20],
        &Default::default(),
    )
    .unwrap();
    let why = rows[0].not_applicable.as_deref().unwrap();
    assert!(why.contains("non-conservative"), "{why}");
}

/// The two-layer problem written with `[[problem.region]]` gives the same system as the
/// library's formula tensor.
#[test]
fn regions_in_a_case_file_build_the_layered_tensor() {
    let toml = r#"
dimension = 2
[domain]
min = [0.0, 0.0]
max = [1.0, 1.0]
[particles]
levels = [20, 60]
[problem]
exact = "cosh(y)*(x - 0.525)*(step(0.525 - x) + step(x - 0.525)/10) + y^2"
tensor = [[1, 0], [0, 0.25]]
[[problem.region]]
where = "x > 0.525"
tensor = [[10, 0], [0, 2.5]]
[scheme]
name = "lv-tensor"
"#;
    let case = Case::from_toml(toml, "layers.toml").unwrap();
    let setup = case.setup::<2>().unwrap();
    let (from_case, _) = anisph::analysis::run_level(&setup, 20).unwrap();
    let lib = anisph::analysis::Setup {
        scheme: SchemeKind::LvTensor,
        ..anisph::analysis::Setup::new(TwoLayer::default().problem().unwrap())
    };
    let (from_lib, _) = anisph::analysis::run_level(&lib, 20).unwrap();
    assert!(
        (from_case.err_p - from_lib.err_p).abs() < 1e-12 * from_lib.err_p,
        "{} vs {}",
        from_case.err_p,
        from_lib.err_p
    );
    for (bad, needle) in [
        ("x >> 0.5", "problem.region[0].where"),
        ("x", "expected a comparison"),
        ("x > 0.5 and q < 1", "unknown name"),
    ] {
        let t = toml.replace("x > 0.525", bad);
        let err = Case::from_toml(&t, "layers.toml").unwrap_err().to_string();
        assert!(err.contains(needle), "{bad}: {err}");
    }
}

/// A lognormal medium from a case file: SPD everywhere, seeded, solvable, with the pressure
/// between its Dirichlet values (no source). The base tensor has ratio 2, inside
/// lukyanov-vuik's monotone range (docs/monotonicity.md); with ratio 10 the same medium
/// undershoots by 7 % (measured), as the monotonicity study predicts.
#[test]
fn lognormal_medium_case_solves_and_is_reproducible() {
    let toml = r#"
dimension = 2
[domain]
min = [0.0, 0.0]
max = [1.0, 1.0]
[particles]
n = 30
[problem]
source = "0"
dirichlet = "1 - x"
tensor = { eigenvalues = [1.0, 0.5], angle = 20 }
[problem.random]
variance = 1.0
correlation_length = [0.2, 0.05]
seed = 11
[boundary]
bottom = { neumann = "0" }
top = { neumann = "0" }
"#;
    let case = Case::from_toml(toml, "random.toml").unwrap();
    let run = || {
        let setup = case.setup::<2>().unwrap();
        anisph::analysis::with_discretisation(&setup, 30, |d| {
            let (_, sol) = anisph::analysis::solve_discretisation(
                d,
                setup.solver,
                setup.solve_options,
                30,
                std::time::Instant::now(),
            )?;
            let m: Vec<f64> = d.problem.mobility.iter().map(|t| t.spherical()).collect();
            Ok((sol.pressure, m))
        })
        .unwrap()
    };
    let (p, m) = run();
    let (p2, _) = run();
    assert_eq!(p, p2, "seeded: the same field and solution twice");
    let (lo, hi) = m
        .iter()
        .fold((f64::INFINITY, 0.0_f64), |(a, b), &v| (a.min(v), b.max(v)));
    assert!(hi / lo > 5.0, "the field varies: {lo}..{hi}");
    let (pmin, pmax) = p
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    assert!(pmin > -0.05 && pmax < 1.05, "p in [{pmin}, {pmax}]");
    let bad = toml.replace(
        "correlation_length = [0.2, 0.05]",
        "correlation_length = [0.2]",
    );
    let err = Case::from_toml(&bad, "random.toml")
        .unwrap_err()
        .to_string();
    assert!(err.contains("problem.random.correlation_length"), "{err}");
}

// Smooth heterogeneous media: M(r) = m(r) T. Before the mobility-gradient correction of
// `lv-tensor` (docs/method.md §5.2) these set-ups lost their order: alpha_p 0.51 next to one
// Neumann face on the lattice, 0.93 pure Neumann, 1.05 with mixed faces at jitter 0.3, 0.71 and
// 0.56 on jittered clouds in 2D and 1D; and on the smooth map the quadratic gradient's one-sided
// fits failed (alpha_p 1.32) until they were widened (docs/method.md §6).

use anisph::analysis::study::{run_levels, StudyRow};
use anisph::analysis::truncation::{truncation, RowClass};
use anisph::analysis::Setup;
use anisph::problem::Problem;

/// The heterogeneity of these tests.
const M: &str = "(1 + 0.5*sin(2*x + y))";

/// $m(r)$ times the entries `t`.
fn scaled<const D: usize>(t: [[&str; D]; D], m: &str) -> [[String; D]; D] {
    std::array::from_fn(|r| {
        std::array::from_fn(|c| match t[r][c] {
            "0" => "0".to_string(),
            e => format!("{m}*({e})"),
        })
    })
}

fn het_setup<const D: usize>(
    exact: &str,
    tensor: &[[String; D]; D],
    bc: &str,
    distribution: Distribution,
) -> Setup<D> {
    let t: [[&str; D]; D] = std::array::from_fn(|r| std::array::from_fn(|c| tensor[r][c].as_str()));
    let mut problem = Problem::<D>::manufactured(exact, &t).unwrap();
    problem.boundary = common::faces(bc);
    Setup {
        distribution,
        scheme: SchemeKind::LvTensor,
        gradient: GradientKind::Quadratic,
        ..Setup::new(problem)
    }
}

fn orders<const D: usize>(setup: &Setup<D>, levels: &[usize]) -> (f64, f64, StudyRow) {
    let r = StudyRow::new(
        String::new(),
        String::new(),
        run_levels(setup, levels, |_| {}).unwrap(),
    );
    (r.alpha_p.unwrap(), r.alpha_u.unwrap(), r)
}

const N2: [[&str; 2]; 2] = [["13/16", "3*sqrt(3)/16"], ["3*sqrt(3)/16", "7/16"]];
const I2: [[&str; 2]; 2] = [["1", "0"], ["0", "1"]];
const P2: &str = "sin(pi*x)*cosh(y) + x*y^2";
const LEVELS: [usize; 4] = [20, 40, 80, 160];

/// Measured: alpha_p 2.02, alpha_u 1.98 (was 0.51 / 0.76).
#[test]
fn lv_tensor_is_second_order_next_to_a_neumann_face_in_a_heterogeneous_medium() {
    let setup = het_setup(P2, &scaled(I2, "(1 + x)"), "DNDD", Distribution::Uniform);
    let (ap, au, _) = orders(&setup, &LEVELS);
    assert!(ap >= 1.9 && au >= 1.8, "alpha_p {ap}, alpha_u {au}");
}

/// The cause, measured: the truncation error of the rows next to the Neumann face is O(1)
/// without the correction (1.23, 1.22, 1.19, 1.18) and falls with it (0.12, 0.086, 0.049, 0.026).
#[test]
fn the_mobility_correction_makes_the_rows_next_to_a_flux_face_consistent() {
    let setup = het_setup(P2, &scaled(I2, "(1 + x)"), "DNDD", Distribution::Uniform);
    let near: Vec<f64> = LEVELS
        .iter()
        .map(|&n| {
            let t = truncation(&setup, n).unwrap();
            let c = t
                .classes
                .iter()
                .find(|c| c.class == RowClass::NearFlux)
                .unwrap();
            c.spherical.unwrap().max
        })
        .collect();
    assert!(near[3] < near[0] / 3.0, "near-flux truncation {near:?}");
    assert!(near.windows(2).all(|w| w[1] < w[0]), "{near:?}");
}

/// Measured: alpha_p 1.99, alpha_u 1.99 (was 0.93 to n = 80, and n = 160 did not finish in
/// 115 s: the LU of the bordered system); n = 160 is now GMRES + AMG on A + e w^T.
#[test]
fn pure_neumann_in_a_heterogeneous_anisotropic_medium_is_second_order_and_iterative() {
    let setup = het_setup(P2, &scaled(N2, M), "NNNN", Distribution::Uniform);
    let (ap, au, r) = orders(&setup, &LEVELS);
    assert!(ap >= 1.9 && au >= 1.8, "alpha_p {ap}, alpha_u {au}");
    let finest = &r.levels[3].solve;
    assert!(finest.solver.contains("A + e w^T"), "{}", finest.solver);
    assert!(finest.residual <= 1e-9, "{}", finest.residual);
}

/// Measured: alpha_p 2.00, alpha_u 2.01, e_p(160) 2.9e-4 against seibold's 3.7e-4 (was 1.05 /
/// 1.00 and 4.0e-3).
#[test]
fn mixed_faces_on_a_jittered_cloud_in_a_heterogeneous_medium() {
    let jitter = Distribution::Jitter {
        amplitude: 0.3,
        seed: 7,
    };
    let setup = het_setup(P2, &scaled(N2, M), "DNNR", jitter);
    let (ap, au, _) = orders(&setup, &LEVELS);
    assert!(ap >= 1.9 && au >= 1.8, "alpha_p {ap}, alpha_u {au}");
}

/// Jitter 0.3 (0.2 in 1D), all faces Dirichlet but the 3D case's flux faces. Measured: 1D
/// 2.06 / 2.04 (was 0.56 / 1.55); 2D with m(r) [[1, 0.3], [0.3, 0.5]] 1.92 / 1.98 (was 1.05 /
/// 1.03; seeds 1-5: 1.92-1.94); 3D with Neumann and Robin faces to n = 32: 1.95 / 2.00 (was
/// 1.00 at n = 24-32).
#[test]
fn jittered_heterogeneous_media_are_second_order_in_1d_2d_and_3d() {
    let jitter = |amplitude, seed| Distribution::Jitter { amplitude, seed };
    let s1 = het_setup(
        "sin(3*x)*exp(x)",
        &[["1 + 0.5*x".to_string()]],
        "DD",
        jitter(0.2, 7),
    );
    let (ap, au, _) = orders(&s1, &LEVELS);
    assert!(ap >= 1.9 && au >= 1.8, "1D: alpha_p {ap}, alpha_u {au}");
    let t2 = scaled([["1", "0.3"], ["0.3", "0.5"]], M);
    let s2 = het_setup("cos(2*x)*exp(y) + x*y", &t2, "DDDD", jitter(0.3, 11));
    let (ap, au, _) = orders(&s2, &LEVELS);
    assert!(ap >= 1.85 && au >= 1.8, "2D: alpha_p {ap}, alpha_u {au}");
    let t3 = scaled(
        [
            ["1", "0.2", "0.1"],
            ["0.2", "0.5", "0.05"],
            ["0.1", "0.05", "0.25"],
        ],
        "(1 + 0.5*sin(2*x + y - z))",
    );
    let s3 = het_setup(
        "cos(2*x)*exp(y) + x*y + z^2*y",
        &t3,
        "DNDRDD",
        jitter(0.3, 7),
    );
    let (ap, au, _) = orders(&s3, &[8, 12, 16, 24, 32]);
    assert!(ap >= 1.9 && au >= 1.8, "3D: alpha_p {ap}, alpha_u {au}");
}

/// The smooth map delta = 0.1 stretches the cloud by up to 1.63 next to the boundary, where
/// the quadratic gradient's one-sided fit then widens its neighbourhood. Measured: alpha_p
/// 1.92, alpha_u 1.98 (was 1.32 / 0.82, a boundary gradient error of O(1)).
#[test]
fn lv_tensor_with_the_quadratic_gradient_is_second_order_on_the_smooth_map() {
    let smooth = Distribution::Smooth { amplitude: 0.1 };
    let setup = het_setup("cos(2*x)*exp(y) + x*y", &scaled(N2, M), "DDDD", smooth);
    let (ap, au, _) = orders(&setup, &LEVELS);
    assert!(ap >= 1.9 && au >= 1.8, "alpha_p {ap}, alpha_u {au}");
}

/// A well (point source of rate 1, spread over r_w = 0.2) at the centre of [-1, 1]² in a
/// rotated anisotropic medium (eigenvalues 10 and 1 at 30°), with the free-space Green's
/// function on the boundary: away from the well (|r| > 3 r_w) `lv-tensor` with the quadratic
/// gradient converges to it at second order. Measured (rms error outside 3 r_w): n = 40, 80,
/// 160, 320: 5.97e-4, 1.94e-4, 5.47e-5, 1.43e-5 (orders 1.62, 1.83, 1.94). The discrete rate
/// is the well's rate to rounding at every level.
#[test]
fn a_point_source_converges_to_the_anisotropic_greens_function_away_from_the_well() {
    // M^-1 = R diag(1/10, 1) R^T, R the rotation by 30 degrees; det M = 10
    let (c, s) = (std::f64::consts::FRAC_PI_6.cos(), 0.5);
    let (a, b, d) = (0.1 * c * c + s * s, -0.9 * c * s, 0.1 * s * s + c * c);
    let green = move |x: f64, y: f64| {
        -(a * x * x + 2.0 * b * x * y + d * y * y).ln()
            / (4.0 * std::f64::consts::PI * 10f64.sqrt())
    };
    let toml = r#"dimension = 2
[domain]
min = [-1.0, -1.0]
max = [1.0, 1.0]
[particles]
n = 40
[problem]
source = "0"
dirichlet = "-log((0.1*cos(pi/6)^2 + sin(pi/6)^2)*x^2 - 2*0.9*cos(pi/6)*sin(pi/6)*x*y + (0.1*sin(pi/6)^2 + cos(pi/6)^2)*y^2 + 1e-30)/(4*pi*sqrt(10))"
tensor = { eigenvalues = [10.0, 1.0], angle = 30.0 }
[[problem.well]]
at = [0.0, 0.0]
rate = 1.0
radius = 0.2
[scheme]
name = "lv-tensor"
gradient = "quadratic"
"#;
    let case = Case::from_toml(toml, "well.toml").unwrap();
    let setup = case.setup::<2>().unwrap();
    let (mut h, mut e) = (Vec::new(), Vec::new());
    for n in [80, 160, 320] {
        let (err, rate) = anisph::analysis::with_discretisation(&setup, n, |dis| {
            let (_, sol) = anisph::analysis::solve_discretisation(
                dis,
                setup.solver,
                setup.solve_options,
                n,
                std::time::Instant::now(),
            )?;
            let cloud = dis.cloud;
            let rate: f64 = (0..cloud.len())
                .filter(|&i| cloud.kinds[i] == anisph::cloud::ParticleKind::Interior)
                .map(|i| cloud.volumes[i] * dis.problem.source[i])
                .sum();
            let far: Vec<f64> = cloud
                .positions
                .iter()
                .zip(&sol.pressure)
                .filter(|(r, _)| r[0].hypot(r[1]) > 0.6)
                .map(|(r, p)| p - green(r[0], r[1]))
                .collect();
            let rms = (far.iter().map(|v| v * v).sum::<f64>() / far.len() as f64).sqrt();
            Ok((rms, rate))
        })
        .unwrap();
        assert!((rate - 1.0).abs() < 1e-13, "n = {n}: discrete rate {rate}");
        h.push(2.0 / n as f64);
        e.push(err);
    }
    let fit = anisph::analysis::fit_rate(&h, &e).unwrap();
    assert!(fit.order >= 1.8, "alpha_p {:.2} (errors {e:?})", fit.order);
}

/// A well at a no-flow corner is a quarter of the same well in the middle of a box twice the
/// size (mirror symmetry): the quarter's well pressure must match the full well's, and its
/// mass balance must fall with h. Measured (isotropic, r_w = 0.2, quarter n = 20, 40, 80,
/// full n = 160 on [-1, 1]^2): well pressure 0.3399, 0.3790, 0.3832 against 0.3839; balance
/// 1.23e-1, 1.57e-2, 1.97e-3. Before the flux particles within r_w took their share of the
/// spread source (normalised over the interior only) the quarter gave 0.442 at n = 80 and a
/// balance of 1.6e-1, converging at first order.
#[test]
fn a_well_at_a_no_flow_corner_is_a_quarter_of_the_centred_well() {
    let case = |min: f64, rate: f64, flux_faces: &str| {
        let toml = format!(
            r#"dimension = 2
[domain]
min = [{min}, {min}]
max = [1.0, 1.0]
[particles]
n = 20
[problem]
source = "0"
dirichlet = "0"
tensor = [[1, 0], [0, 1]]
[[problem.well]]
name = "w"
at = [0.0, 0.0]
rate = {rate}
radius = 0.2
[boundary]
{flux_faces}
[scheme]
name = "lv-tensor"
gradient = "quadratic"
"#
        );
        Case::from_toml(&toml, "well.toml")
            .unwrap()
            .setup::<2>()
            .unwrap()
    };
    let full = case(-1.0, 1.0, "");
    let (reference, _) = anisph::analysis::run_level(&full, 160).unwrap();
    assert!(reference.balance.relative < 1e-3, "{:?}", reference.balance);
    let quarter = case(
        0.0,
        0.25,
        "left = { neumann = \"0\" }\nbottom = { neumann = \"0\" }",
    );
    let (mut h, mut balance) = (Vec::new(), Vec::new());
    let mut pressure = 0.0;
    for n in [20, 40, 80] {
        let (r, _) = anisph::analysis::run_level(&quarter, n).unwrap();
        assert!((r.balance.sources - 0.25).abs() < 1e-14, "{:?}", r.balance);
        let no_flow: f64 = (r.boundary_flow.iter())
            .filter(|p| p.condition == "neumann")
            .map(|p| p.outflow.abs())
            .sum();
        assert!(
            no_flow < 1e-4,
            "n = {n}: leak through the no-flow faces {no_flow}"
        );
        h.push(1.0 / n as f64);
        balance.push(r.balance.relative);
        pressure = r.wells[0].pressure;
    }
    let well = reference.wells[0].pressure;
    assert!(
        (pressure - well).abs() < 0.01 * well,
        "well pressure {pressure} in the quarter, {well} in the full box"
    );
    let fit = anisph::analysis::fit_rate(&h, &balance).unwrap();
    assert!(
        fit.order >= 2.0,
        "balance {balance:?}: order {:.2}",
        fit.order
    );
}

// ---- graded clouds ----

use anisph::analysis::run_level;
use anisph::cloud::Grading;
use std::sync::Arc;

/// Relative spacing 1/4 at (0.3, 0.3), 1 far from it: a 4:1 graded cloud.
const REFINED: &str = "1 - 0.75*exp(-((x-0.3)^2 + (y-0.3)^2)/0.04)";
/// A bump of width 0.1 at the refined spot on a bilinear background.
const BUMP: &str = "exp(-((x-0.3)^2 + (y-0.3)^2)/0.01) + x*y";

/// The study's finest graded level has at most the error of `uniform` at n = 160 with at most
/// half its particles.
fn beats_with_half_the_particles(graded: &StudyRow, uniform: &Setup<2>) {
    let (fine, _) = run_level(uniform, 160).unwrap();
    let g = graded.levels.last().unwrap();
    assert!(
        g.err_p <= fine.err_p && 2 * g.particles <= fine.particles,
        "graded {} particles e_p {:.3e}, uniform {} particles e_p {:.3e}",
        g.particles,
        g.err_p,
        fine.particles,
        fine.err_p
    );
}

fn graded(setup: Setup<2>) -> Setup<2> {
    let expr = anisph::problem::expr::Expr::parse(REFINED)
        .unwrap()
        .compile();
    let grading = Grading::new(REFINED, 7, move |x| expr.eval(x));
    Setup {
        grading: Some(Arc::new(grading)),
        ..setup
    }
}

/// The bump in a heterogeneous, rotated anisotropic medium with a Neumann face (lv-tensor,
/// quadratic gradient): second order on the graded cloud, and its level 96, with under half the
/// particles of the uniform lattice at n = 160, has the smaller error (measured below).
#[test]
fn a_graded_cloud_is_second_order_and_reaches_the_uniform_error_with_half_the_particles() {
    let uniform = het_setup(BUMP, &scaled(N2, M), "DNDD", Distribution::Uniform);
    let refined = graded(het_setup(
        BUMP,
        &scaled(N2, M),
        "DNDD",
        Distribution::Uniform,
    ));
    let (ap, au, r) = orders(&refined, &[24, 48, 96]);
    assert!(ap >= 1.7 && au >= 1.5, "graded alpha_p {ap}, alpha_u {au}");
    beats_with_half_the_particles(&r, &uniform);
}

/// The same in a shaped domain (`cases/graded_plate_2d.toml`: the square less a hole with a
/// Neumann face, refined 4:1 at the bump beside the hole). Measured: alpha_p 1.73, alpha_u
/// 1.87; at n = 96, 11 580 particles, e_p 1.02e-3, against 2.38e-3 on the uniform cloud at
/// n = 160 (24 187 particles) and 1.70e-3 at n = 192 (34 721). The fill's seed matters: seeds
/// 8, 9, 10 give alpha_p 1.68, 1.90, 1.84 (README).
#[test]
fn a_graded_cloud_in_a_shaped_domain_is_second_order_beside_a_curved_flux_face() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../cases/graded_plate_2d.toml"
    );
    let text = std::fs::read_to_string(path).unwrap();
    let refined = Case::from_toml(&text, path).unwrap().setup::<2>().unwrap();
    let (ap, au, r) = orders(&refined, &[24, 48, 96]);
    assert!(ap >= 1.7 && au >= 1.5, "graded alpha_p {ap}, alpha_u {au}");
    let uniform_text: String = text
        .lines()
        .filter(|l| !l.starts_with("spacing") && !l.starts_with("seed"))
        .map(|l| format!("{l}\n"))
        .collect();
    let uniform = Case::from_toml(&uniform_text, path)
        .unwrap()
        .setup::<2>()
        .unwrap();
    beats_with_half_the_particles(&r, &uniform);
}

/// The pair rule reduces to today's scheme: a lattice given per-particle smoothing lengths that
/// are all equal solves to the same bits (every scheme path: corrected and quadratic
/// gradients, the deviatoric part, a Neumann and a Robin face, seibold's LP).
#[test]
fn equal_per_particle_smoothing_lengths_give_the_uniform_cloud_bit_for_bit() {
    let jitter = Distribution::Jitter {
        amplitude: 0.3,
        seed: 7,
    };
    for (scheme, gradient) in [
        (SchemeKind::LvTensor, GradientKind::Quadratic),
        (SchemeKind::LukyanovVuik, GradientKind::Corrected),
        (SchemeKind::Seibold, GradientKind::Corrected),
    ] {
        let base = Setup {
            scheme,
            gradient,
            ..het_setup(P2, &scaled(N2, M), "DNDR", jitter)
        };
        let mut cloud = anisph::analysis::particles(&base, 24).unwrap();
        let plain = Setup {
            cloud: Some(Arc::new(cloud.clone())),
            ..base.clone()
        };
        cloud.smoothing_lengths = Some(vec![cloud.smoothing_length; cloud.len()]);
        let per_particle = Setup {
            cloud: Some(Arc::new(cloud)),
            ..base
        };
        let (_, a) = run_level(&plain, 24).unwrap();
        let (_, b) = run_level(&per_particle, 24).unwrap();
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&a.pressure), bits(&b.pressure), "{scheme:?}");
    }
}

// Layers thinner than the domain, with a deviatoric part: three layers 0.1 thick
// (k = 1, 10, 0.5) with M = diag(k, k/10) (2D) or diag(k, k, k/10) (3D) and the flow across
// them, whose exact p is piecewise linear with a continuous normal flux. Before the one-sided
// gradients next to the jumps (docs/method.md §8.3), the deviatoric part's gradient straddled
// the kinks: e_p 0.66, 0.28, 0.12 at n = 20, 40, 80 in 2D, 9.3 and 0.37 at n = 20, 40 in 3D.

/// The three-layer slab across the last axis, as a case file.
fn three_layers(dimension: usize, scheme: &str, gradient: &str, cloud: &str) -> Case {
    let z = if dimension == 2 { "y" } else { "z" };
    let k = format!("(1 + 9*step({z} - 0.1) - 9.5*step({z} - 0.2))");
    let exact =
        format!("(10*{z} - 9*step({z} - 0.1)*({z} - 0.1) + 19*step({z} - 0.2)*({z} - 0.2))/3.1");
    let (domain, tensor, sides) = if dimension == 2 {
        (
            "min = [0.0, 0.0]\nmax = [1.0, 0.3]",
            format!(r#"[["{k}", "0"], ["0", "0.1*{k}"]]"#),
            "left = { neumann = \"0\" }\nright = { neumann = \"0\" }",
        )
    } else {
        (
            "min = [0.0, 0.0, 0.0]\nmax = [1.0, 1.0, 0.3]",
            format!(r#"[["{k}", "0", "0"], ["0", "{k}", "0"], ["0", "0", "0.1*{k}"]]"#),
            "left = { neumann = \"0\" }\nbottom = { neumann = \"0\" }",
        )
    };
    let toml = format!(
        "dimension = {dimension}\n[domain]\n{domain}\n[particles]\n{cloud}\n[problem]\nexact = \"{exact}\"\ntensor = {tensor}\n[boundary]\n{sides}\n[scheme]\nname = \"{scheme}\"\ngradient = \"{gradient}\"\n"
    );
    Case::from_toml(&toml, "layers.toml").unwrap()
}

/// A layer whose mobility rises tenfold along a tanh of width `w` at y = 0.1 across the box
/// [0, 1] x [0, 0.3], M = k(y) diag(1, 0.1), flow across it (k p' = 1: the exact p in closed
/// form), no flow through the sides.
fn tanh_layer(w: f64) -> Case {
    let u = format!("((y-0.1)/{w})");
    let k = format!("(5.5 + 4.5*tanh{u})");
    let exact = format!("{w}*(5.5*{u} - 4.5*log(5.5*cosh{u} + 4.5*sinh{u}))/(5.5^2-4.5^2)");
    let toml = format!(
        "dimension = 2\n[domain]\nmin = [0.0, 0.0]\nmax = [1.0, 0.3]\n[particles]\nn = 80\n[problem]\nexact = \"{exact}\"\ntensor = [[\"{k}\", \"0\"], [\"0\", \"0.1*{k}\"]]\n[boundary]\nleft = {{ neumann = \"0\" }}\nright = {{ neumann = \"0\" }}\n[scheme]\nname = \"lv-tensor\"\ngradient = \"quadratic\"\n"
    );
    Case::from_toml(&toml, "tanh.toml").unwrap()
}

/// A smooth formula that changes faster than the cloud resolves is examined as a medium with
/// jumps and reported steep (`solve` and `study` warn that its error is not controlled):
/// measured at n = 80 (spacing 0.0125), a tanh of width 0.003 flags 405 particles (e_p 1.34;
/// 7.0 before it was examined); one of width 0.03 flags none and converges (e_p 3.0e-2).
#[test]
fn a_steep_smooth_layer_is_flagged_where_the_cloud_does_not_resolve_it() {
    for (w, steep) in [(0.003, true), (0.03, false)] {
        let setup = tanh_layer(w).setup::<2>().unwrap();
        let (r, _) = anisph::analysis::run_level(&setup, 80).unwrap();
        let flagged = r.interfaces.is_some_and(|j| j.steep && j.near > 0);
        assert_eq!(flagged, steep, "width {w}: {:?}", r.interfaces);
        if !steep {
            assert!(r.err_p < 0.05, "width {w}: e_p {}", r.err_p);
        }
    }
}

/// Measured: e_p and e_u at most 1.6e-13 in 2D (n = 20, 40; the jittered n = 20, whose middle
/// layer is two spacings thick, 7.0e-2: one flux row's one-sided fits all fail there), 3.3e-10
/// in 3D (the solver's tolerance).
#[test]
fn flow_across_thin_anisotropic_layers_is_exact_with_one_sided_gradients() {
    for (scheme, gradient) in [("lv-tensor", "quadratic"), ("lukyanov-vuik", "corrected")] {
        for cloud in [
            "n = 40",
            "n = 40\ndistribution = \"jitter\"\namplitude = 0.3",
        ] {
            let setup = three_layers(2, scheme, gradient, cloud)
                .setup::<2>()
                .unwrap();
            let (r, _) = anisph::analysis::run_level(&setup, 40).unwrap();
            assert!(r.err_p < 1e-9 && r.err_u < 1e-8, "{scheme}, {cloud}: {r:?}");
            let j = r.interfaces.expect("a layered medium reports its jumps");
            assert!(
                j.one_sided && j.near > 0 && j.median_side_share >= 0.5,
                "{j:?}"
            );
        }
    }
    let setup = three_layers(3, "lv-tensor", "quadratic", "n = 20")
        .setup::<3>()
        .unwrap();
    let (r, _) = anisph::analysis::run_level(&setup, 20).unwrap();
    assert!(r.err_p < 1e-8 && r.err_u < 1e-7, "3D: {r:?}");
}

/// Dipping layers (normal at 20° from the vertical, jumps at 0.35 and 0.65 along it) whose
/// tensors differ in shape as well as size (eigenvalue ratios 0.1, 0.3, 0.05, turned by 30°,
/// -20°, 60°): only the sum of the spherical and deviatoric fluxes is continuous, and the
/// two-point flux across a jump is first order. Measured, lv-tensor + quadratic, n = 20, 40,
/// 80: e_p 2.63e-2, 1.22e-2, 5.76e-3, e_u 0.116, 0.084, 0.060 (before: 0.28, 0.28, 0.053 and
/// e_u 3.8, 7.3, 2.1).
#[test]
fn dipping_layers_of_different_tensors_converge() {
    let n = [20f64.to_radians().sin(), 20f64.to_radians().cos()];
    let tensor = |k: f64, angle: f64, ratio: f64| {
        let (c, s) = (angle.to_radians().cos(), angle.to_radians().sin());
        let (a, b) = (k, k * ratio);
        [
            [a * c * c + b * s * s, (a - b) * c * s],
            [(a - b) * c * s, a * s * s + b * c * c],
        ]
    };
    let layers = [
        tensor(1.0, 30.0, 0.1),
        tensor(10.0, -20.0, 0.3),
        tensor(0.5, 60.0, 0.05),
    ];
    let xi = format!("({:.17}*x + {:.17}*y)", n[0], n[1]);
    let (s1, s2) = (format!("step({xi} - 0.35)"), format!("step({xi} - 0.65)"));
    let entry = |r: usize, c: usize| {
        let [a, b, d] = layers.map(|m| m[r][c]);
        format!("({a:.17} + {:.17}*{s1} + {:.17}*{s2})", b - a, d - b)
    };
    // the slope along the normal is 1/(n.M n) in each layer: the normal flux is 1 throughout
    let slope = layers.map(|m| {
        1.0 / (0..2)
            .map(|r| (0..2).map(|c| n[r] * m[r][c] * n[c]).sum::<f64>())
            .sum::<f64>()
    });
    let exact = format!(
        "({:.17}*{xi} + {:.17}*{s1}*({xi} - 0.35) + {:.17}*{s2}*({xi} - 0.65))",
        slope[0],
        slope[1] - slope[0],
        slope[2] - slope[1]
    );
    let toml = format!(
        "dimension = 2\n[domain]\nmin = [0.0, 0.0]\nmax = [1.0, 1.0]\n[particles]\nn = 20\n[problem]\nexact = \"{exact}\"\ntensor = [[\"{}\", \"{}\"], [\"{}\", \"{}\"]]\n[scheme]\nname = \"lv-tensor\"\ngradient = \"quadratic\"\n",
        entry(0, 0),
        entry(0, 1),
        entry(1, 0),
        entry(1, 1)
    );
    let setup = Case::from_toml(&toml, "dip.toml")
        .unwrap()
        .setup::<2>()
        .unwrap();
    let (ap, au, r) = orders(&setup, &[20, 40, 80]);
    let e: Vec<f64> = r.levels.iter().map(|l| l.err_p).collect();
    assert!(
        ap >= 0.9 && au >= 0.4 && e[2] < 1e-2,
        "alpha_p {ap}, alpha_u {au}, e_p {e:?}"
    );
}
