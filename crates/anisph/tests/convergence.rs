//! Manufactured-solution convergence: observed orders of the deck study, Brookshaw's boundary
//! inconsistency, 3D, and agreement with the independent prototype of docs/method.md §14 (its Table P1).

use anisph::analysis::deck::{self, DeckParams};
use anisph::analysis::study::{run_levels, StudyRow};
use anisph::analysis::Setup;
use anisph::io::Case;
use anisph::scheme::SchemeKind;

fn study<const D: usize>(setup: &Setup<D>, levels: &[usize]) -> StudyRow {
    StudyRow::new(
        String::new(),
        String::new(),
        run_levels(setup, levels, |_| {}).unwrap(),
    )
}

fn deck_row(params: &DeckParams, index: usize) -> Setup<2> {
    deck::setups(params).unwrap().swap_remove(index).1
}

#[test]
fn deck_uniform_rows_converge_at_second_order() {
    let params = DeckParams::default();
    for index in [0, 3] {
        let r = study(&deck_row(&params, index), &[20, 40, 80]);
        let (ap, au) = (r.alpha_p.unwrap(), r.alpha_u.unwrap());
        assert!((1.85..=2.15).contains(&ap), "row {index}: alpha_p = {ap}");
        assert!((1.75..=2.1).contains(&au), "row {index}: alpha_u = {au}");
    }
}

#[test]
fn deck_uniform_errors_match_the_spec_prototype() {
    let text = include_str!("reference/prototype_table_p1.json");
    let reference: serde_json::Value = serde_json::from_str(text).unwrap();
    let params = DeckParams::default();
    for (row, index) in reference["rows"].as_array().unwrap().iter().zip([0, 3]) {
        let levels: Vec<usize> = row["n"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_u64().unwrap() as usize)
            .collect();
        let r = study(&deck_row(&params, index), &levels);
        for (k, l) in r.levels.iter().enumerate() {
            let (ep, eu) = (
                row["err_p"][k].as_f64().unwrap(),
                row["err_u"][k].as_f64().unwrap(),
            );
            // the reference has three significant digits
            assert!(
                (l.err_p / ep - 1.0).abs() < 0.01,
                "{} n={}: e_p {} vs {ep}",
                row["tensor"],
                l.n,
                l.err_p
            );
            assert!(
                (l.err_u / eu - 1.0).abs() < 0.01,
                "{} n={}: e_u {} vs {eu}",
                row["tensor"],
                l.n,
                l.err_u
            );
        }
    }
}

#[test]
fn deck_weakly_distorted_rows_on_three_levels() {
    let params = DeckParams::default();
    for index in [1, 4] {
        let r = study(&deck_row(&params, index), &[20, 40, 80]);
        let ap = r.alpha_p.unwrap();
        assert!(ap >= 1.4, "row {index}: alpha_p = {ap}");
    }
}

#[test]
fn brookshaw_is_limited_by_its_boundary_inconsistency() {
    let params = DeckParams {
        scheme: SchemeKind::Brookshaw,
        ..DeckParams::default()
    };
    for index in [0, 3] {
        let r = study(&deck_row(&params, index), &[20, 40, 80]);
        let ap = r.alpha_p.unwrap();
        assert!(ap < 1.3, "row {index}: brookshaw alpha_p = {ap}");
    }
}

#[test]
fn isotropic_heterogeneous_mobility_converges_at_second_order() {
    let case = Case::from_toml(
        r#"
dimension = 2
[domain]
min = [0.0, 0.0]
max = [1.0, 1.0]
[particles]
levels = [20, 40, 80]
[problem]
exact = "sin(pi*x)*cosh(y) + x*y^2"
tensor = [["1 + 0.5*sin(2*x + y)", "0"], ["0", "1 + 0.5*sin(2*x + y)"]]
"#,
        "het.toml",
    )
    .unwrap();
    for scheme in [SchemeKind::LvSpherical, SchemeKind::LukyanovVuik] {
        let mut s = case.setup::<2>().unwrap();
        s.scheme = scheme;
        let ap = study(&s, &case.levels).alpha_p.unwrap();
        assert!(ap >= 1.85, "{scheme}: alpha_p = {ap}");
    }
}

fn cube(levels: &[usize]) -> f64 {
    let case = Case::from_path(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../cases/cube_3d.toml"
    )))
    .unwrap();
    study(&case.setup::<3>().unwrap(), levels).alpha_p.unwrap()
}

#[test]
fn cube_3d_converges_at_second_order_on_small_levels() {
    let ap = cube(&[8, 12, 16]);
    assert!(ap >= 1.8, "alpha_p = {ap}");
}

#[test]
#[ignore = "slow (about 30 s in release)"]
fn cube_3d_converges_at_second_order_on_the_acceptance_levels() {
    let ap = cube(&[8, 12, 16, 24]);
    assert!(ap >= 1.8, "alpha_p = {ap}");
}

#[test]
fn one_dimensional_problem_converges() {
    let case = Case::from_toml(
        "dimension = 1\n[domain]\nmin = [0.0]\nmax = [2.0]\n[particles]\nlevels = [20, 40, 80]\n[problem]\nexact = \"exp(x)*sin(3*x)\"\ntensor = [[\"1 + x^2\"]]\n",
        "line.toml",
    )
    .unwrap();
    let ap = study(&case.setup::<1>().unwrap(), &case.levels)
        .alpha_p
        .unwrap();
    assert!(ap >= 1.8, "alpha_p = {ap}");
}

#[test]
fn lv_tensor_removes_the_stall_on_weakly_distorted_particles() {
    let params = DeckParams {
        scheme: SchemeKind::LvTensor,
        ..DeckParams::default()
    };
    for index in [0, 1, 3, 4] {
        let r = study(&deck_row(&params, index), &[20, 40, 80]);
        let ap = r.alpha_p.unwrap();
        assert!(ap >= 1.9, "row {index}: lv-tensor alpha_p = {ap}");
    }
}

#[test]
fn lv_tensor_with_quadratic_gradient_converges_at_second_order_on_highly_distorted_particles() {
    let params = DeckParams {
        scheme: SchemeKind::LvTensor,
        gradient: anisph::operators::GradientKind::Quadratic,
        ..DeckParams::default()
    };
    for index in [0, 2, 3, 5] {
        let r = study(&deck_row(&params, index), &[20, 40, 80]);
        let (ap, au) = (r.alpha_p.unwrap(), r.alpha_u.unwrap());
        assert!(ap >= 1.8, "row {index}: alpha_p = {ap}");
        assert!(au >= 1.5, "row {index}: alpha_u = {au}");
    }
}

#[test]
fn lv_tensor_converges_at_second_order_on_the_smooth_map() {
    // the corrected gradient: measured alpha_p 1.99 (D) / 1.96 (N) over 20, 40, 80
    for t in ["D", "N"] {
        let problem =
            anisph::problem::Problem::manufactured(deck::EXACT, &deck::tensor(t)).unwrap();
        let setup = Setup {
            scheme: SchemeKind::LvTensor,
            distribution: anisph::cloud::Distribution::Smooth { amplitude: 0.1 },
            ..Setup::new(problem)
        };
        let ap = study(&setup, &[20, 40, 80]).alpha_p.unwrap();
        assert!(ap >= 1.9, "{t}: alpha_p = {ap}");
    }
}

/// A shipped case.
fn shipped(name: &str) -> Case {
    Case::from_path(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../../cases/{name}.toml")),
    )
    .unwrap()
}

/// The shaped case's cloud at its finest level: the sum of its volumes over `area`, and the
/// orders of lv-tensor (the case's scheme) over its levels.
fn shaped_case<const D: usize>(name: &str, area: f64) -> (f64, f64, f64) {
    let case = shipped(name);
    let setup = case.setup::<D>().unwrap();
    let finest = *case.levels.last().unwrap();
    let geometry = setup.geometry.as_ref().expect("a shaped domain");
    let cloud =
        anisph::cloud::shaped_lattice(geometry, finest, setup.kappa, setup.distribution).unwrap();
    let volume: f64 = cloud.volumes.iter().sum();
    let r = study(&setup, &case.levels);
    (volume / area, r.alpha_p.unwrap(), r.alpha_u.unwrap())
}

fn assert_shaped(name: &str, (volume, ap, au): (f64, f64, f64)) {
    assert!(
        (volume - 1.0).abs() < 0.01,
        "{name}: sum of volumes / |domain| = {volume}"
    );
    assert!(
        ap >= 1.8 && au >= 1.5,
        "{name}: alpha_p = {ap}, alpha_u = {au}"
    );
}

#[test]
fn shaped_2d_cases_are_second_order_and_their_volumes_fill_the_domain() {
    use std::f64::consts::PI;
    assert_shaped("disk_2d", shaped_case::<2>("disk_2d", PI));
    assert_shaped(
        "annulus_2d",
        shaped_case::<2>("annulus_2d", PI * (1.0 - 0.16)),
    );
    assert_shaped("l_shape_2d", shaped_case::<2>("l_shape_2d", 0.75));
    let plate = 2.0 - PI * 0.04 - PI * 0.3 * 0.15;
    assert_shaped("plate_holes_2d", shaped_case::<2>("plate_holes_2d", plate));
    // the GeoJSON plate: its holes are 128-gons, of area (m/2) a b sin(2 pi/m)
    let gon = 64.0 * (2.0 * PI / 128.0).sin();
    let plate = 2.0 - gon * 0.04 - gon * 0.3 * 0.15;
    assert_shaped(
        "plate_geojson_2d",
        shaped_case::<2>("plate_geojson_2d", plate),
    );
}

#[test]
#[ignore = "slow (about 15 s in release)"]
fn shaped_3d_cases_are_second_order_and_their_volumes_fill_the_domain() {
    use std::f64::consts::PI;
    assert_shaped("ball_3d", shaped_case::<3>("ball_3d", 4.0 * PI / 3.0));
    assert_shaped(
        "cube_bore_3d",
        shaped_case::<3>("cube_bore_3d", 1.0 - PI * 0.04),
    );
}

#[test]
fn curved_flux_boundaries_are_second_order_for_every_jitter_seed_in_a_heterogeneous_medium() {
    // before flux rows chose their fit by its diagonal, seeds 8 and 9 stalled at one level
    // (error ratios 1.2 and 2.4 per halving) where one flux row's diagonal changed sign;
    // measured now: ratios 3.7-6.3, alpha_p 2.04-2.17
    let case = shipped("annulus_heterogeneous_2d");
    for seed in [7, 8, 9] {
        let setup = Setup {
            distribution: anisph::cloud::Distribution::Jitter {
                amplitude: 0.3,
                seed,
            },
            ..case.setup::<2>().unwrap()
        };
        let r = study(&setup, &case.levels);
        let errors: Vec<f64> = r.levels.iter().map(|l| l.err_p).collect();
        for pair in errors.windows(2) {
            assert!(
                pair[0] / pair[1] >= 3.3,
                "seed {seed}: errors per level {errors:?}"
            );
        }
        let ap = r.alpha_p.unwrap();
        assert!(ap >= 1.9, "seed {seed}: alpha_p = {ap}");
    }
}
