//! The binary's behaviour: exit codes, one-line errors, JSON output.

use std::path::PathBuf;
use std::process::{Command, Output};

fn anisph(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_anisph"))
        .args(args)
        .output()
        .unwrap()
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("anisph-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

const GOOD: &str = r#"dimension = 2
[domain]
min = [0.0, 0.0]
max = [1.0, 1.0]
[particles]
distribution = "jitter"
amplitude = 0.1
seed = 7
kappa = 1.3
levels = [10, 20]
[problem]
exact = "sin(pi*x)*cosh(y) + x*y^2"
tensor = [["13/16", "3*sqrt(3)/16"], ["3*sqrt(3)/16", "7/16"]]
[scheme]
name = "lukyanov-vuik"
kernel = "cubic-spline"
"#;

/// Runs `study` on a case with `text` and returns (exit code, stderr).
fn study_case(name: &str, text: &str) -> (i32, String) {
    let d = scratch(name);
    let p = d.join("case.toml");
    std::fs::write(&p, text).unwrap();
    let out = anisph(&["study", p.to_str().unwrap(), "-q"]);
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn bad_case_files_fail_with_one_line_and_exit_code_2() {
    let cases = [
        (
            "missing-key",
            GOOD.replace("dimension = 2\n", ""),
            "missing field `dimension`",
        ),
        (
            "unknown-key",
            GOOD.replace("seed = 7", "seed = 7\ncolour = 3"),
            "unknown field `colour`",
        ),
        (
            "not-spd",
            GOOD.replace("\"7/16\"]]", "\"-7/16\"]]"),
            "not positive definite",
        ),
        (
            "not-symmetric",
            GOOD.replace("[\"3*sqrt(3)/16\", \"7/16\"]", "[\"0.1\", \"7/16\"]"),
            "not symmetric",
        ),
        (
            "bad-formula",
            GOOD.replace("cosh(y)", "cosh(y"),
            "problem.exact",
        ),
        (
            "empty-levels",
            GOOD.replace("[10, 20]", "[]"),
            "particles.levels",
        ),
        (
            "bad-toml",
            GOOD.replace("[domain]", "[domain"),
            "case.toml:2:",
        ),
        (
            "not-spd-formula",
            GOOD.replace("\"7/16\"]]", "\"7/16 - x\"]]"),
            "not positive definite",
        ),
    ];
    for (name, text, expect) in cases {
        let (code, err) = study_case(name, &text);
        assert_eq!(code, 2, "{name}: exit code {code}, stderr {err}");
        assert!(err.contains(expect), "{name}: {err}");
        assert_eq!(
            err.trim_end().lines().count(),
            1,
            "{name}: not one line: {err}"
        );
        assert!(!err.contains("panicked"), "{name}: {err}");
    }
}

#[test]
fn missing_case_file_is_an_input_error() {
    let out = anisph(&["study", "/nonexistent/case.toml"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/case.toml"));
}

#[test]
fn schemes_lists_all_six() {
    let out = anisph(&["schemes"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for name in [
        "brookshaw",
        "cleary-monaghan",
        "schwaiger",
        "lv-spherical",
        "lukyanov-vuik",
    ] {
        assert!(
            text.lines().any(|l| l.starts_with(name)),
            "{name} missing:\n{text}"
        );
    }
    assert_eq!(text.lines().count(), 6);
}

#[test]
fn case_study_writes_json_with_the_documented_keys() {
    let d = scratch("json");
    let p = d.join("case.toml");
    std::fs::write(&p, GOOD).unwrap();
    let j = d.join("out.json");
    let out = anisph(&[
        "study",
        p.to_str().unwrap(),
        "-q",
        "--json",
        j.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&j).unwrap()).unwrap();
    assert_eq!(v["scheme"], "lukyanov-vuik");
    assert_eq!(v["kernel"], "cubic-spline");
    assert_eq!(v["kappa"], 1.3);
    let rows = v["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 1);
    for key in [
        "tensor",
        "distribution",
        "C_p",
        "alpha_p",
        "C_u",
        "alpha_u",
        "levels",
    ] {
        assert!(!rows[0][key].is_null(), "{key}");
    }
    let levels = rows[0]["levels"].as_array().unwrap();
    assert_eq!(levels.len(), 2);
    for key in [
        "n",
        "h",
        "particles",
        "err_p",
        "err_u",
        "err_p_max",
        "err_u_max",
    ] {
        assert!(levels[0][key].is_number(), "{key}");
    }
    assert_eq!(levels[1]["particles"], 441);
    assert!(levels[1]["err_p"].as_f64().unwrap() < levels[0]["err_p"].as_f64().unwrap());
}

#[test]
fn deck_study_small_levels_prints_the_table_with_the_deck_values() {
    let out = anisph(&["study", "deck", "--levels", "10,20", "-q"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("kappa 1.3"), "prints parameters:\n{text}");
    for needle in ["highly distorted", "1.991", "1.612", "alpha_p"] {
        assert!(text.contains(needle), "{needle} missing:\n{text}");
    }
}

#[test]
fn bad_flags_are_input_errors() {
    let out = anisph(&["study", "deck", "--scheme", "nope"]);
    assert_eq!(out.status.code(), Some(2));
    let out = anisph(&["study", "deck", "--kappa", "-1"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("kappa"));
}

#[test]
fn monotone_command_writes_the_documented_json() {
    let d = scratch("monotone");
    let j = d.join("m.json");
    let case = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../cases/rotated_aniso_2d.toml"
    );
    let out = anisph(&["monotone", case, "--n", "12", "--json", j.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("NOT monotone"));
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&j).unwrap()).unwrap();
    for key in [
        "scheme",
        "unknowns",
        "positive_offdiagonals",
        "rows_not_diagonally_dominant",
        "z_matrix",
        "m_matrix_certificate",
        "inverse_negative_entries",
        "dmp_max_violation",
        "infeasible_rows",
        "widened_rows",
    ] {
        assert!(v.get(key).is_some(), "{key} missing");
    }
    assert_eq!(v["z_matrix"], false);
    assert!(v["m_matrix_certificate"].is_null());
    assert!(v["inverse_negative_entries"].as_u64().unwrap() > 0);
}

#[test]
fn solve_prints_the_monotonicity_line() {
    let case = concat!(env!("CARGO_MANIFEST_DIR"), "/../../cases/deck_2d.toml");
    let out = anisph(&["solve", case, "--n", "16", "--scheme", "brookshaw"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("monotonicity:") && text.contains("errors (relative, interior)"),
        "{text}"
    );
}
