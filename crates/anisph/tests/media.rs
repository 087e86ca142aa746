//! Discontinuous and random media: the two-layer test, regions in case files, lognormal fields.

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
        let rows =
            layered::run(&test, &variants, &[Distribution::Uniform], &[20, 60, 100]).unwrap();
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
            for r in layered::run(&test, &variants, &d, &[20, 60, 100]).unwrap() {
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
