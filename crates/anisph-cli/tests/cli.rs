//! The binary's behaviour: exit codes, one-line errors, JSON output.

use std::path::PathBuf;
use std::process::{Command, Output};

fn anisph(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_anisph"))
        .args(args)
        .output()
        .unwrap()
}

/// Asserts that a run succeeded, showing its stderr if not.
fn assert_ok(out: &std::process::Output) {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Reads a JSON file the CLI wrote.
fn read_json(path: impl AsRef<std::path::Path>) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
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
            "boundary-unknown-face",
            format!("{GOOD}[boundary]\nfront = \"neumann\"\n"),
            "boundary.front: a 2D box has no face",
        ),
        (
            "boundary-bad-word",
            format!("{GOOD}[boundary]\nleft = \"neuman\"\n"),
            "boundary.left: `neuman`",
        ),
        (
            "boundary-two-kinds",
            format!("{GOOD}[boundary]\nleft = {{ neumann = \"0\", dirichlet = \"1\" }}\n"),
            "exactly one of",
        ),
        (
            "boundary-robin-beta-zero",
            format!("{GOOD}[boundary]\ntop = {{ robin = {{ alpha = 1, beta = 0 }} }}\n"),
            "non-zero beta",
        ),
        (
            "region-bad-condition",
            format!("{GOOD}[[problem.region]]\nwhere = \"x\"\ntensor = [[1, 0], [0, 1]]\n"),
            "problem.region[0].where",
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
    for command in ["study", "solve", "monotone"] {
        let out = anisph(&[command, "/nonexistent/case.toml"]);
        assert_eq!(out.status.code(), Some(2), "{command}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("/nonexistent/case.toml"), "{command}: {err}");
        // the cause once, not once from the message and again from the error's source
        assert_eq!(
            err.matches("No such file or directory").count(),
            1,
            "{command}: {err}"
        );
    }
}

/// A reader that closes the pipe early (`anisph schemes | head -1`) must not make the CLI
/// report a panic: it exits quietly with 141, the shell's code for SIGPIPE. The read end is
/// closed before the child writes, which nearly always wins the race; a child that finished
/// writing first exits 0, so the test retries until it has seen one broken pipe.
#[test]
fn a_closed_pipe_exits_quietly_with_141() {
    let mut broken = 0;
    for _ in 0..20 {
        let mut child = Command::new(env!("CARGO_BIN_EXE_anisph"))
            .arg("schemes")
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        drop(child.stdout.take());
        let out = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!err.contains("panicked"), "{err}");
        match out.status.code() {
            Some(0) => {}
            Some(141) => broken += 1,
            other => panic!("exit {other:?}: {err}"),
        }
        if broken > 0 {
            break;
        }
    }
    assert!(broken > 0, "never saw the broken pipe in 20 tries");
}

#[test]
fn schemes_lists_all_seven() {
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
    assert_eq!(text.lines().count(), 7);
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
    assert_ok(&out);
    let v = read_json(&j);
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
    assert_ok(&out);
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
    // before any work: no header on stdout
    for (flag, value) in [
        ("--repeat", "0"),
        ("--tolerance", "0"),
        ("--tolerance", "1.5"),
    ] {
        let out = anisph(&["bench", "--sizes", "1000", "--dims", "2", flag, value]);
        assert_eq!(out.status.code(), Some(2), "{flag} {value}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(&flag[2..]), "{flag} {value}: {err}");
        assert!(out.stdout.is_empty(), "{flag} {value}");
    }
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
    assert_ok(&out);
    assert!(String::from_utf8_lossy(&out.stdout).contains("NOT monotone"));
    let v = read_json(&j);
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
    assert_ok(&out);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("monotonicity:") && text.contains("errors (relative, interior)"),
        "{text}"
    );
}

/// `solve -v` names every phase before the solve, in the order they ran.
#[test]
fn verbose_solve_names_the_phases_before_the_solve() {
    let case = concat!(env!("CARGO_MANIFEST_DIR"), "/../../cases/deck_2d.toml");
    let out = anisph(&["solve", case, "-v", "--no-output", "--n", "10"]);
    assert_ok(&out);
    let text = String::from_utf8_lossy(&out.stdout);
    let line = (text.lines())
        .find(|l| l.trim_start().starts_with("time:"))
        .unwrap_or_else(|| panic!("no time line: {text}"));
    let phases = [
        "cloud ",
        "sampling ",
        "neighbours ",
        "operators ",
        "assembly and solve ",
    ];
    let at: Vec<usize> = (phases.iter())
        .map(|p| {
            line.find(p)
                .unwrap_or_else(|| panic!("{p:?} missing: {line}"))
        })
        .collect();
    assert!(at.windows(2).all(|w| w[0] < w[1]), "{line}");
}

#[test]
fn solve_keeps_the_deviatoric_part_factored_unless_told_or_writing_the_matrix() {
    let case = concat!(env!("CARGO_MANIFEST_DIR"), "/../../cases/deck_2d.toml");
    let run = |extra: &[&str]| {
        let mut args = vec!["solve", case, "--n", "60", "--no-monotone"];
        args.extend_from_slice(extra);
        let out = anisph(&args);
        assert_ok(&out);
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    let line = |text: &str, key: &str| {
        text.lines()
            .find(|l| l.contains(key))
            .unwrap_or_else(|| panic!("no `{key}` in {text}"))
            .to_string()
    };
    // the default (auto: GMRES + AMG of the spherical part at this size) and the flag
    let factored = run(&["--no-output"]);
    assert!(
        line(&factored, "non-zeros").contains("deviatoric part factored"),
        "{factored}"
    );
    assert!(line(&factored, "solver").contains("deviatoric part factored"));
    let assembled = run(&["--no-output", "--deviatoric", "assembled"]);
    assert!(!assembled.contains("factored"), "{assembled}");
    // the same solution: the same errors to the digits printed
    assert_eq!(line(&factored, "errors"), line(&assembled, "errors"));
    // the case key, and a bad value of either
    let d = scratch("deviatoric");
    let text = std::fs::read_to_string(case).unwrap();
    let with_key = |v: &str| {
        let p = d.join(format!("case_{v}.toml"));
        std::fs::write(&p, format!("{text}\n[solver]\ndeviatoric = \"{v}\"\n")).unwrap();
        p
    };
    let p = with_key("assembled");
    let out = anisph(&[
        "solve",
        p.to_str().unwrap(),
        "--n",
        "60",
        "--no-monotone",
        "--no-output",
    ]);
    assert_ok(&out);
    assert!(!String::from_utf8_lossy(&out.stdout).contains("factored"));
    let p = with_key("lazy");
    let out = anisph(&["solve", p.to_str().unwrap(), "--no-monotone", "--no-output"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("solver.deviatoric") && err.contains("lazy"),
        "{err}"
    );
    let out = anisph(&["solve", case, "--deviatoric", "lazy"]);
    assert_eq!(out.status.code(), Some(2));
    // a key or flag that would have no effect with the solver is refused
    let p = d.join("case_direct.toml");
    std::fs::write(
        &p,
        format!("{text}\n[solver]\nname = \"direct\"\namg_matrix = \"full\"\n"),
    )
    .unwrap();
    let out = anisph(&["solve", p.to_str().unwrap(), "--no-monotone", "--no-output"]);
    assert_eq!(out.status.code(), Some(2), "{out:?}");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("solver.amg_matrix") && err.contains("no effect"),
        "{err}"
    );
    let out = anisph(&[
        "solve",
        case,
        "--solver",
        "gmres+ilu0",
        "--deviatoric",
        "assembled",
    ]);
    assert_eq!(out.status.code(), Some(2), "{out:?}");
    assert!(String::from_utf8_lossy(&out.stderr).contains("--deviatoric"));
    // writing the matrix out assembles it whole
    let dir = d.join("res");
    let exported = run(&["--out", dir.to_str().unwrap(), "--export-matrix"]);
    assert!(!exported.contains("factored"), "{exported}");
    let header = std::fs::read_to_string(dir.join("deck_2d_A.mtx")).unwrap();
    let size = header
        .lines()
        .find(|l| !l.starts_with('%'))
        .unwrap()
        .to_string();
    let nnz = line(&assembled, "non-zeros");
    let nnz = nnz.split(", ").find(|s| s.ends_with("non-zeros")).unwrap();
    assert!(
        size.ends_with(nnz.trim_end_matches(" non-zeros")),
        "{size} against {nnz}"
    );
}

/// Runs `solve` on a case (and optional point file) in a scratch folder: (exit code, stderr).
fn solve_case(name: &str, case: &str, points: Option<&str>, extra: &[&str]) -> (i32, String) {
    let d = scratch(name);
    std::fs::write(d.join("case.toml"), case).unwrap();
    if let Some(p) = points {
        std::fs::write(d.join("points.csv"), p).unwrap();
    }
    let c = d.join("case.toml");
    let mut args = vec!["solve", c.to_str().unwrap(), "-q", "--no-monotone"];
    args.extend_from_slice(extra);
    let out = anisph(&args);
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

const POINTS_CASE: &str = r#"dimension = 2
[domain]
min = [0.0, 0.0]
max = [1.0, 1.0]
[particles]
file = "points.csv"
kappa = 1.3
[problem]
exact = "x + y"
tensor = [["1", "0"], ["0", "1"]]
"#;

fn lattice_csv(n: usize, extra: &str, kind: bool) -> String {
    let mut s = String::from(if kind { "x,y,kind\n" } else { "x,y\n" });
    for j in 0..=n {
        for i in 0..=n {
            let k = if kind { ",0" } else { "" };
            s.push_str(&format!(
                "{},{}{k}\n",
                i as f64 / n as f64,
                j as f64 / n as f64
            ));
        }
    }
    s.push_str(extra);
    s
}

/// (name, case, point file, extra arguments, exit code, expected texts)
type BadInput = (
    &'static str,
    String,
    Option<String>,
    Vec<&'static str>,
    i32,
    Vec<&'static str>,
);

#[test]
fn bad_inputs_of_solve_fail_clearly() {
    // (name, case, points, extra args, exit code, expected text)
    let bicg = GOOD.replace(
        "[scheme]",
        "[solver]\nname = \"bicgstab\"\npreconditioner = \"jacobi\"\nmax_iterations = 1\n[scheme]",
    );
    let cases: Vec<BadInput> = vec![
        (
            "wrong-type",
            GOOD.replace("kappa = 1.3", "kappa = \"big\""),
            None,
            vec![],
            2,
            vec!["case.toml:9:", "invalid type"],
        ),
        (
            "formula-position",
            GOOD.replace("x*y^2", "x*y^^2"),
            None,
            vec![],
            2,
            vec!["problem.exact", "character 25"],
        ),
        (
            "spd-eigenvalues",
            GOOD.replace("\"7/16\"]]", "\"-7/16\"]]"),
            None,
            vec![],
            2,
            vec!["not positive definite", "eigenvalues"],
        ),
        (
            "nan-in-points",
            POINTS_CASE.into(),
            Some(lattice_csv(4, "0.5,nan\n", false)),
            vec![],
            2,
            vec!["points.csv:27", "not finite"],
        ),
        (
            "inf-in-points",
            POINTS_CASE.into(),
            Some(lattice_csv(4, "inf,0.5\n", false)),
            vec![],
            2,
            vec!["points.csv:27", "not finite"],
        ),
        (
            "duplicate-points",
            POINTS_CASE.into(),
            Some(lattice_csv(4, "0.5,0.5\n", false)),
            vec![],
            2,
            vec!["points.csv:27", "duplicate", "line 14"],
        ),
        (
            "isolated-particle",
            POINTS_CASE.into(),
            Some(lattice_csv(8, "0.5,1.6\n", false)),
            vec![],
            2,
            vec!["particle 81", "falls apart into 2 clusters of [81, 1]"],
        ),
        (
            "stray-cluster",
            POINTS_CASE.into(),
            Some(lattice_csv(8, "0.3,1.6\n0.35,1.6\n0.4,1.6\n", false)),
            vec![],
            2,
            vec!["falls apart into 2 clusters of [81, 3]", "particle 81"],
        ),
        (
            // a chain of particles leaving the lattice along a line (a support cut on
            // purpose): the chain's neighbours are collinear
            "collinear-neighbours",
            POINTS_CASE.replace("kappa = 1.3", "kappa = 1.3\nincomplete_support = \"allow\""),
            Some(lattice_csv(
                8,
                "1.1,0.5\n1.2,0.5\n1.3,0.5\n1.4,0.5\n1.5,0.5\n1.6,0.5\n",
                false,
            )),
            vec![],
            1,
            vec![
                "renormalisation matrix of particle 84",
                "singular",
                "5 neighbours",
            ],
        ),
        (
            "unmarked-boundary",
            POINTS_CASE.into(),
            Some(lattice_csv(6, "", true)),
            vec![],
            2,
            vec!["incomplete kernel support", "kind"],
        ),
        (
            "no-dirichlet",
            POINTS_CASE.replace("kappa = 1.3", "kappa = 1.3\nincomplete_support = \"allow\""),
            Some(lattice_csv(6, "", true)),
            vec![],
            2,
            vec!["no Dirichlet particle"],
        ),
        (
            "no-convergence",
            bicg,
            None,
            vec![],
            1,
            vec!["did not converge", "after 1 iterations"],
        ),
        (
            "unwritable-output",
            GOOD.into(),
            None,
            vec!["--out", "/proc/anisph-cannot-write"],
            2,
            vec!["/proc/anisph-cannot-write"],
        ),
        (
            "n-too-small",
            GOOD.into(),
            None,
            vec!["--n", "1"],
            2,
            vec!["--n 1", "at least 2 cells per side"],
        ),
    ];
    assert_refused(cases);
}

/// Runs `solve` on each bad input: its exit code, one line of stderr holding every expected
/// text, no panic.
fn assert_refused(cases: Vec<BadInput>) {
    for (name, case, points, extra, code, expect) in cases {
        let (got, err) = solve_case(name, &case, points.as_deref(), &extra);
        assert_eq!(got, code, "{name}: exit code {got}, stderr {err}");
        for e in expect {
            assert!(err.contains(e), "{name}: `{e}` not in: {err}");
        }
        assert_eq!(
            err.trim_end().lines().count(),
            1,
            "{name}: not one line: {err}"
        );
        assert!(!err.contains("panicked"), "{name}: {err}");
    }
}

/// The reliability report's hostile inputs (silently wrong answers and crashes before): each
/// is now refused with exit code 2 and a line that names the cause.
#[test]
fn hostile_inputs_are_refused_with_the_cause() {
    let uniform = |extra: &str| {
        GOOD.replace(
            "distribution = \"jitter\"\namplitude = 0.1\nseed = 7\n",
            extra,
        )
    };
    let tensor = |m: &str| {
        GOOD.replace(
            "tensor = [[\"13/16\", \"3*sqrt(3)/16\"], [\"3*sqrt(3)/16\", \"7/16\"]]",
            &format!("tensor = [[\"{m}\", \"0\"], [\"0\", \"{m}\"]]"),
        )
    };
    let layer = "1 + 9*step(x-0.525) - 1.05*step(x-0.51)*step(0.52-x)";
    let scaled = |f: f64| {
        let mut s = String::from("x,y\n");
        for j in 0..=10 {
            for i in 0..=10 {
                s.push_str(&format!(
                    "{:e},{:e}\n",
                    f * i as f64 / 10.0,
                    f * j as f64 / 10.0
                ));
            }
        }
        s
    };
    let points = |extra: &str| POINTS_CASE.replace("kappa = 1.3", &format!("kappa = 1.3\n{extra}"));
    let cases: Vec<BadInput> = vec![
        // 2: a tensor negative between particles (min p -0.096 before)
        ("negative-between", tensor(layer).replace("exact = \"sin(pi*x)*cosh(y) + x*y^2\"", "source = \"1\""), None, vec!["--n", "20"], 2, vec!["problem.tensor", "-5.000e-2", "positive definite everywhere"]),
        // 3: extreme scales (p error 1.7e18 / "singular" before)
        ("tiny-tensor", tensor("1e-170"), None, vec![], 2, vec!["problem.tensor", "other units"]),
        ("huge-tensor", tensor("1e200"), None, vec![], 2, vec!["problem.tensor", "other units"]),
        // 5: settings that were dropped without a word
        ("volume-column", points(""), Some(lattice_csv(4, "", false).replacen("x,y", "x,y,Volume", 1).replace('\n', ",0.01\n").replacen("x,y,Volume,0.01", "x,y,Volume", 1)), vec![], 2, vec!["`Volume`", "did you mean `volume`"]),
        ("duplicate-x", points(""), Some(lattice_csv(4, "", false).replacen("x,y", "x,y,x", 1).replace('\n', ",0\n").replacen("x,y,x,0", "x,y,x", 1)), vec![], 2, vec!["column `x` appears twice"]),
        ("amplitude-uniform", uniform("amplitude = 0.2\n"), None, vec![], 2, vec!["particles.amplitude", "jitter"]),
        ("n-with-file", points("n = 20"), Some(lattice_csv(4, "", false)), vec![], 2, vec!["particles.n", "point file is one cloud"]),
        ("distribution-with-file", points("distribution = \"jitter\""), Some(lattice_csv(4, "", false)), vec![], 2, vec!["particles.distribution"]),
        ("flag-n-with-file", POINTS_CASE.into(), Some(lattice_csv(4, "", false)), vec!["--n", "20"], 2, vec!["--n", "point file is one cloud"]),
        ("factored-export", GOOD.into(), None, vec!["--solver", "gmres", "--deviatoric", "factored", "--export-matrix", "--out", "out"], 2, vec!["--deviatoric", "multiplied out"]),
        // 6: sizes (a panic, a wrap to "no Dirichlet particle", 55 GB before)
        ("n-1e9", GOOD.into(), None, vec!["--n", "1000000000"], 2, vec!["particles"]),
        ("n-u32", GOOD.into(), None, vec!["--n", "4294967295"], 2, vec!["more than the"]),
        ("n-20000", GOOD.into(), None, vec!["--n", "20000"], 2, vec!["GB", "available", "--no-memory-check"]),
        ("modes", GOOD.replace("exact = \"sin(pi*x)*cosh(y) + x*y^2\"", "source = \"1\"").replace("[scheme]", "[problem.random]\nvariance = 1.0\ncorrelation_length = 0.2\nmodes = 1000000000000\n[scheme]"), None, vec![], 2, vec!["random.modes"]),
        // 8: coordinates scaled by 1e200 and 1e-200 (a panic before)
        ("coordinates-1e200", POINTS_CASE.into(), Some(scaled(1e200)), vec![], 2, vec!["domain", "other units"]),
        ("coordinates-1e-200", POINTS_CASE.into(), Some(scaled(1e-200)), vec![], 2, vec!["domain", "other units"]),
        // 10: smaller ones
        ("tolerance-1e-300", GOOD.replace("[scheme]", "[solver]\nname = \"gmres\"\ntolerance = 1e-300\n[scheme]"), None, vec![], 2, vec!["solver.tolerance", "double precision cannot reach"]),
        ("n-zero", GOOD.replace("levels = [10, 20]", "n = 0"), None, vec![], 2, vec!["particles.n", "n >= 2"]),
    ];
    assert_refused(cases);
    // 10: monotone on a pure-Neumann case names the reason; plot names a file it cannot read
    let out = anisph(&[
        "monotone",
        concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../cases/pure_neumann_2d.toml"
        ),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("pure-Neumann system is singular"));
    let d = scratch("plot_binary");
    let bin = d.join("result.csv");
    std::fs::write(&bin, [0xffu8, 0xfe, 0x00, 0x81, b'\n', 0x90]).unwrap();
    let out = anisph(&["plot", bin.to_str().unwrap(), "--field", "p"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("result.csv"),
        "{out:?}"
    );
    // 4: a study of a point-file case (the same file solved once per level before)
    let d = scratch("study_points");
    std::fs::write(d.join("points.csv"), lattice_csv(4, "", false)).unwrap();
    std::fs::write(d.join("case.toml"), POINTS_CASE).unwrap();
    let out = anisph(&["study", d.join("case.toml").to_str().unwrap(), "-q"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("a point file is one cloud") && err.contains("anisph solve"),
        "{err}"
    );
    // -q and -v together: a usage error
    let (code, err) = solve_case("quiet_verbose", GOOD, None, &["-v"]);
    assert_eq!(code, 2);
    assert!(err.contains("cannot be used with"), "{err}");
    // bench at an impossible size
    let out = anisph(&["bench", "--sizes", "1e15", "--dims", "2"]);
    assert_eq!(
        out.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // 5: kappa far outside the measured range runs, with a warning
    let (code, err) = solve_case("kappa_100", GOOD, None, &["--kappa", "4", "--n", "10"]);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("warning: kappa = 4 is outside"), "{err}");
}

/// A sparse LU too large for the memory (the five-spot at n = 640 was killed by the system at
/// 24 GB with no message, in the monotonicity analysis's LU fallback) is refused before it is
/// allocated: `--solver direct` fails naming the LU and both sizes; a solve whose analysis
/// needs the LU writes its solution and says the analysis was not made. `--memory` lowers
/// what the checks count as available, so a small case shows it.
#[test]
fn an_lu_that_would_not_fit_is_refused_before_it_is_allocated() {
    let d = scratch("lu_memory");
    let case = d.join("case.toml");
    std::fs::write(&case, GOOD).unwrap();
    let case = case.to_str().unwrap();
    // the case at n = 20 with 3 MB counted as available
    let capped = |extra: &[&str]| {
        let mut args = vec!["--memory", "0.003", "solve", case, "--n", "20"];
        args.extend_from_slice(extra);
        anisph(&args)
    };
    let out = capped(&["--no-output", "--solver", "direct"]);
    assert_eq!(out.status.code(), Some(1), "{out:?}");
    let err = String::from_utf8_lossy(&out.stderr);
    for part in [
        "the LU of 361 unknowns",
        "would need about 4 MB",
        "3 MB are available",
        "--no-memory-check",
    ] {
        assert!(err.contains(part), "{part}: {err}");
    }
    // the main solve iterative, the analysis of a small system by LU: not analysed, exit 0
    let dir = d.join("out");
    let out = capped(&["--solver", "gmres+amg", "--out", dir.to_str().unwrap()]);
    assert_ok(&out);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains(
            "monotonicity: not analysed: linear solver `direct` failed: the LU of 361 unknowns"
        ),
        "{text}"
    );
    assert!(
        dir.join("case.vtu").is_file() && dir.join("case.csv").is_file(),
        "{text}"
    );
    // the same with room for the LU: analysed
    let out = anisph(&[
        "solve",
        case,
        "--n",
        "20",
        "--solver",
        "gmres+amg",
        "--no-output",
    ]);
    assert_ok(&out);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("monotonicity: not a Z-matrix"), "{text}");
    // and --memory must be a positive number of GB
    let out = anisph(&["--memory", "-1", "solve", case]);
    assert_eq!(out.status.code(), Some(2), "{out:?}");
}

#[test]
fn failed_outputs_leave_no_partial_files() {
    let d = scratch("partial");
    std::fs::write(d.join("case.toml"), GOOD).unwrap();
    // the output folder exists but the vtu name is taken by a folder: the write fails
    let out = d.join("out");
    std::fs::create_dir_all(out.join("case.vtu")).unwrap();
    let r = anisph(&[
        "solve",
        d.join("case.toml").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "-q",
        "--no-monotone",
    ]);
    assert_eq!(
        r.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );
    let names: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(
        names,
        vec!["case.vtu".to_string()],
        "left behind: {names:?}"
    );
}

#[test]
fn points_from_a_file_with_tensor_columns_solve() {
    let mut pts = String::from("x,y,m_xx,m_xy,m_yy\n");
    for j in 0..=16 {
        for i in 0..=16 {
            pts.push_str(&format!(
                "{},{},1,0.2,0.5\n",
                i as f64 / 16.0,
                j as f64 / 16.0
            ));
        }
    }
    let case = POINTS_CASE
        .replace("exact = \"x + y\"", "source = \"1\"")
        .replace(
            "tensor = [[\"1\", \"0\"], [\"0\", \"1\"]]",
            "tensor = \"file\"",
        );
    let d = scratch("file-tensor");
    std::fs::write(d.join("case.toml"), &case).unwrap();
    std::fs::write(d.join("points.csv"), &pts).unwrap();
    let r = anisph(&[
        "solve",
        d.join("case.toml").to_str().unwrap(),
        "--out",
        d.join("out").to_str().unwrap(),
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let text = String::from_utf8_lossy(&r.stdout);
    assert!(
        text.contains("289 particles") && text.contains("225 unknowns"),
        "{text}"
    );
    let csv = std::fs::read_to_string(d.join("out").join("case.csv")).unwrap();
    assert_eq!(csv.lines().count(), 290);
}

/// Columns `x`, `y`, `p` of a solve's CSV output, one row per particle.
fn xyp(csv: &str) -> Vec<[f64; 3]> {
    let mut lines = csv.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |c: &str| head.iter().position(|h| *h == c).unwrap();
    let (x, y, p) = (col("x"), col("y"), col("p"));
    lines
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|t| t.parse().unwrap()).collect();
            [v[x], v[y], v[p]]
        })
        .collect()
}

#[test]
fn a_shuffled_point_file_solves_the_same_in_morton_and_input_order() {
    // a 21x21 lattice in a scrambled row order, with a tensor that varies in space
    let n = 20;
    let total = (n + 1) * (n + 1);
    let mut pts = String::from("x,y,m_xx,m_xy,m_yy\n");
    let mut rows = Vec::new();
    for k in 0..total {
        let idx = (k * 97) % total; // 97 is coprime to 441: a bijection
        let (i, j) = (idx % (n + 1), idx / (n + 1));
        let (x, y) = (i as f64 / n as f64, j as f64 / n as f64);
        rows.push([x, y]);
        pts.push_str(&format!("{x},{y},{},0.2,0.5\n", 1.0 + x * y));
    }
    let case = POINTS_CASE
        .replace("exact = \"x + y\"", "source = \"1\"")
        .replace(
            "tensor = [[\"1\", \"0\"], [\"0\", \"1\"]]",
            "tensor = \"file\"",
        );
    let d = scratch("morton-order");
    std::fs::write(d.join("points.csv"), &pts).unwrap();
    let mut outputs = Vec::new();
    for (name, order) in [("morton", ""), ("input", "order = \"input\"\n")] {
        let c = d.join(format!("{name}.toml"));
        std::fs::write(
            &c,
            case.replace("kappa = 1.3\n", &format!("kappa = 1.3\n{order}")),
        )
        .unwrap();
        let r = anisph(&[
            "solve",
            c.to_str().unwrap(),
            "--no-monotone",
            "--out",
            d.join("out").to_str().unwrap(),
        ]);
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        let text = String::from_utf8_lossy(&r.stdout);
        assert!(
            text.contains(&format!("numbered in {name} order")),
            "{text}"
        );
        outputs.push(xyp(&std::fs::read_to_string(
            d.join("out").join(format!("{name}.csv")),
        )
        .unwrap()));
    }
    let (morton, input) = (&outputs[0], &outputs[1]);
    assert_eq!(morton.len(), total);
    let pmax = input.iter().map(|r| r[2].abs()).fold(0.0, f64::max);
    assert!(pmax > 1e-3, "a non-trivial solution: max |p| {pmax}");
    for (k, (a, b)) in morton.iter().zip(input).enumerate() {
        // both written in the file's row order
        assert_eq!([a[0], a[1]], rows[k], "row {k}");
        assert_eq!([b[0], b[1]], rows[k], "row {k}");
        assert!(
            (a[2] - b[2]).abs() <= 1e-9 * pmax,
            "row {k}: p {} vs {}",
            a[2],
            b[2]
        );
    }
    // `order` without a point file is an error that names the key
    let (code, err) = solve_case(
        "order-no-file",
        &GOOD.replace("[problem]", "order = \"morton\"\n[problem]"),
        None,
        &[],
    );
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("particles.order"), "{err}");
}

#[test]
fn help_in_the_readme_matches_the_binary() {
    let out = anisph(&["--help"]);
    let help = String::from_utf8_lossy(&out.stdout);
    let readme =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../README.md")).unwrap();
    assert!(
        readme.contains(help.trim()),
        "README's CLI reference differs from `anisph --help`:\n{help}"
    );
}

#[test]
fn a_written_vtu_can_be_read_back_as_the_particles_of_a_case() {
    let d = scratch("vtu-in");
    std::fs::write(d.join("first.toml"), GOOD).unwrap();
    let out = d.join("out");
    let r = anisph(&[
        "solve",
        d.join("first.toml").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "-q",
        "--no-monotone",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let case = POINTS_CASE.replace("points.csv", "out/first.vtu");
    std::fs::write(d.join("second.toml"), case).unwrap();
    let r = anisph(&[
        "solve",
        d.join("second.toml").to_str().unwrap(),
        "--no-monotone",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let text = String::from_utf8_lossy(&r.stdout);
    // 11x11 jittered lattice, 81 unknowns; p = x + y is reproduced by the corrected scheme
    assert!(text.contains("121 particles, 81 unknowns"), "{text}");
    assert!(text.contains("p L2"), "{text}");
    // the file is binary (appended, compressed): cut short, or with its data cut in the
    // middle, it is refused with exit 2 naming the file (and the array), not read in part
    let bytes = std::fs::read(out.join("first.vtu")).unwrap();
    assert!(String::from_utf8_lossy(&bytes).contains("<AppendedData encoding=\"raw\">"));
    let middle = bytes.len() / 2;
    let spliced = [&bytes[..middle], &bytes[middle + 40..]].concat();
    for (label, broken, message) in [
        ("truncated", bytes[..bytes.len() - 30].to_vec(), "truncated"),
        ("spliced", spliced, "array `"),
    ] {
        std::fs::write(out.join("first.vtu"), &broken).unwrap();
        let r = anisph(&[
            "solve",
            d.join("second.toml").to_str().unwrap(),
            "--no-monotone",
        ]);
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "{label}: {err}");
        assert!(
            err.contains("first.vtu") && err.contains(message),
            "{label}: {err}"
        );
        assert!(!err.contains("panicked"), "{label}: {err}");
    }
}

#[test]
fn pure_neumann_incompatible_data_is_one_line_exit_2() {
    let text = r#"dimension = 2
[domain]
min = [0.0, 0.0]
max = [1.0, 1.0]
[particles]
levels = [10]
[problem]
source = "1"
tensor = [[1, 0], [0, 1]]
[boundary]
left = { neumann = "0" }
right = { neumann = "0" }
bottom = { neumann = "0" }
top = { neumann = "0" }
"#;
    let (code, err) = study_case("incompatible", text);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("incompatible") && err.trim_end().lines().count() == 1,
        "{err}"
    );
}

#[test]
fn new_studies_run_and_write_json() {
    let d = scratch("studies");
    let j = d.join("d3.json");
    let out = anisph(&[
        "study",
        "deck",
        "--dim",
        "3",
        "--levels",
        "4,6",
        "-q",
        "--json",
        j.to_str().unwrap(),
    ]);
    assert_ok(&out);
    let v = read_json(&j);
    assert_eq!(v["rows"].as_array().unwrap().len(), 6);
    assert_eq!(v["parameters"]["dimension"], 3);

    // the distortion study on two small levels for lv-tensor, with `extra` flags, into `name`
    let distortion = |name: &str, extra: &[&str]| {
        let j = d.join(name);
        let mut args = vec![
            "study",
            "distortion",
            "--levels",
            "8,12",
            "--kappa",
            "1.3",
            "--scheme",
            "lv-tensor",
            "-q",
            "--json",
        ];
        let path = j.to_str().unwrap().to_string();
        args.push(&path);
        args.extend_from_slice(extra);
        assert_ok(&anisph(&args));
        read_json(&j)
    };
    let v = distortion("dist.json", &[]);
    // one scheme x 4 tensors (D, N, mI, mN) x 8 distributions x 1 kappa
    assert_eq!(v["rows"].as_array().unwrap().len(), 32);
    assert!(v["rows"][0]["alpha_p"].is_number());

    // several seeds: one row per combination, the jittered ones with a draw per seed
    let v = distortion("dist_seeds.json", &["--tensors", "mN", "--seeds", "1,2,3"]);
    let rows = v["rows"].as_array().unwrap().clone();
    assert_eq!(rows.len(), 8);
    for r in &rows {
        let draws = r["draws"].as_array().unwrap().len();
        let jittered = r["family"] == "jitter" && r["amplitude"].as_f64().unwrap() > 0.0;
        assert_eq!(draws, if jittered { 3 } else { 1 }, "{r}");
        assert_eq!(r["tensor"], "mN");
    }
    // an unknown tensor, and --tensors outside the distortion study, are refused
    let out = anisph(&["study", "distortion", "--tensors", "Q", "-q"]);
    assert_eq!(out.status.code(), Some(2), "{out:?}");
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown tensor `Q`"));
    let out = anisph(&["study", "deck", "--seeds", "1,2", "-q"]);
    assert_eq!(out.status.code(), Some(2), "{out:?}");

    let j = d.join("layered.json");
    let out = anisph(&[
        "study",
        "layered",
        "--levels",
        "20,60",
        "--scheme",
        "seibold",
        "--json",
        j.to_str().unwrap(),
    ]);
    assert_ok(&out);
    assert!(String::from_utf8_lossy(&out.stdout).contains("not applicable"));

    let out = anisph(&["study", "deck", "--dim", "4", "-q"]);
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn anisph_scan_caps_the_reported_neighbour_search_and_a_bad_value_is_an_input_error() {
    let run = |value: Option<&str>, args: &[&str]| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_anisph"));
        match value {
            Some(v) => c.env("ANISPH_SCAN", v),
            None => c.env_remove("ANISPH_SCAN"),
        };
        c.args(args).output().unwrap()
    };
    let out = run(Some("avx3"), &["schemes"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(out.stdout.is_empty());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("ANISPH_SCAN") && err.contains("`avx3`"),
        "{err}"
    );
    assert_eq!(err.lines().count(), 1, "{err}");
    // a value that is not UTF-8 names no version either
    #[cfg(unix)]
    {
        use std::os::unix::ffi::OsStrExt;
        let out = Command::new(env!("CARGO_BIN_EXE_anisph"))
            .env("ANISPH_SCAN", std::ffi::OsStr::from_bytes(b"avx\xff"))
            .arg("schemes")
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2));
        assert!(String::from_utf8_lossy(&out.stderr).contains("ANISPH_SCAN"));
    }
    let d = scratch("scan");
    let j = d.join("bench.json");
    let mut bench: Vec<&str> =
        "bench --sizes 400 --dims 2 --repeat 1 --full none --no-locality --json"
            .split(' ')
            .collect();
    bench.push(j.to_str().unwrap());
    let version = |value| {
        assert_ok(&run(value, &bench));
        read_json(&j)["neighbour_search"]
            .as_str()
            .unwrap()
            .to_string()
    };
    assert_eq!(version(Some("scalar")), "scalar");
    let fastest = version(None);
    assert!(
        ["scalar", "avx2", "avx512"].contains(&fastest.as_str()),
        "{fastest}"
    );
    // a cap above what the CPU has caps nothing; an empty value is no cap
    assert_eq!(version(Some("avx512")), fastest);
    assert_eq!(version(Some("")), fastest);
    let capped = version(Some("avx2"));
    assert!(["scalar", "avx2"].contains(&capped.as_str()), "{capped}");
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn bench_writes_json_and_the_exported_systems() {
    let d = scratch("bench");
    let j = d.join("bench.json");
    let m = d.join("mtx");
    let out = anisph(&[
        "bench",
        "--sizes",
        "2000",
        "--dims",
        "2,3",
        "--repeat",
        "1",
        "--json",
        j.to_str().unwrap(),
        "--export-matrix",
        m.to_str().unwrap(),
    ]);
    assert_ok(&out);
    // the progress line is drawn on a terminal only, never into a redirected stderr
    assert!(
        out.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v = read_json(&j);
    let rows = v["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 2);
    for r in rows {
        for key in [
            "neighbours_seconds",
            "assembly_full_seconds",
            "assembly_full_factored_seconds",
            "factored_product_seconds",
            "amg_setup_seconds",
            "spmv_gb_per_s",
            "triad_gb_per_s",
            "spmv_bandwidth_fraction",
            "amg_setup_spmvs",
            "amg_cycle_seconds",
            "amg_cycle_spmvs",
            "amg_cycle_bandwidth_fraction",
            "amg_spmv_seconds",
        ] {
            assert!(r[key].as_f64().unwrap() > 0.0, "{key}");
        }
        // the hierarchy: the finest level is the full system's, the complexities at least 1
        let levels = r["amg_levels"].as_array().unwrap();
        assert_eq!(levels[0], r["unknowns"]);
        for key in ["amg_operator_complexity", "amg_grid_complexity"] {
            assert!(r[key].as_f64().unwrap() >= 1.0, "{key}");
        }
        assert!(r["solve_full"]["residual"].as_f64().unwrap() <= 1e-7);
        assert!(r["solve_full_spherical_amg"]["residual"].as_f64().unwrap() <= 1e-7);
        // the factored operator: the same GMRES + AMG, so about the same iterations
        let (fi, si) = (
            r["solve_full_factored"]["iterations"].as_u64().unwrap(),
            r["solve_full_spherical_amg"]["iterations"]
                .as_u64()
                .unwrap(),
        );
        assert!(r["solve_full_factored"]["residual"].as_f64().unwrap() <= 1e-7);
        assert!(
            fi.abs_diff(si) <= 1,
            "factored {fi} against assembled {si} iterations"
        );
        assert_eq!(r["amg_matrix"], "full");
        // the locality rows: the same cloud randomly numbered, then Morton-ordered
        for key in ["shuffled", "morton"] {
            let l = &r["locality"][key];
            assert!(l["spmv_gb_per_s"].as_f64().unwrap() > 0.0, "{key}");
            assert!(l["neighbours_seconds"].as_f64().unwrap() > 0.0, "{key}");
        }
        // the two-point assembly's memory: the matrix itself and not much more (Linux)
        if let Some(m) = r["assembly_two_point_memory_ratio"].as_f64() {
            assert!(m < 10.0, "assembly memory {m}x the matrix");
        }
        // the hypre rows exist exactly when the feature is built
        for key in ["hypre_two_point", "hypre_full"] {
            if cfg!(feature = "hypre") {
                assert!(r[key]["residual"].as_f64().unwrap() <= 1e-7, "{key}");
                assert!(r[key]["iterations"].as_u64().unwrap() >= 1, "{key}");
            } else {
                assert!(r[key].is_null(), "{key}");
            }
        }
        let tag = format!("{}d_{}", r["dimension"], r["particles"]);
        for f in [
            format!("points_{tag}.csv"),
            format!("A_full_{tag}.mtx"),
            format!("b_two_point_{tag}.mtx"),
            format!("meta_{tag}.json"),
        ] {
            assert!(m.join(&f).exists(), "{f}");
        }
    }
}

#[test]
fn bench_exports_binary_arrays_whose_sizes_match_the_meta_json() {
    let d = scratch("bench_binary");
    let bin = d.join("bin");
    let out = anisph(&[
        "bench",
        "--sizes",
        "2000",
        "--dims",
        "2",
        "--repeat",
        "1",
        "--export-matrix",
        bin.to_str().unwrap(),
        "--export-format",
        "binary",
    ]);
    assert_ok(&out);
    let metas: Vec<_> = std::fs::read_dir(&bin)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().starts_with("meta_"))
        .collect();
    assert_eq!(metas.len(), 1);
    let meta: serde_json::Value = read_json(metas[0].path());
    let len = |f: String| std::fs::metadata(bin.join(f)).unwrap().len();
    let n = meta["unknowns"].as_u64().unwrap();
    let particles = meta["particles"].as_u64().unwrap();
    assert_eq!(
        len(meta["points"].as_str().unwrap().into()),
        particles * 5 * 8
    );
    for name in ["two_point", "full"] {
        let stem = meta[name].as_str().unwrap();
        assert_eq!(len(format!("{stem}.indptr")), (n + 1) * 8);
        let nnz = len(format!("{stem}.indices")) / 4;
        assert!(nnz > n, "{name}");
        assert_eq!(len(format!("{stem}.data")), nnz * 8);
        assert_eq!(
            len(meta[format!("rhs_{name}")].as_str().unwrap().into()),
            n * 8
        );
    }
}

#[test]
fn bench_with_full_none_runs_the_two_point_scheme_only() {
    let d = scratch("bench_none");
    let j = d.join("none.json");
    let out = anisph(&[
        "bench",
        "--sizes",
        "2000",
        "--dims",
        "3",
        "--repeat",
        "1",
        "--full",
        "none",
        "--no-locality",
        "--json",
        j.to_str().unwrap(),
    ]);
    assert_ok(&out);
    let v = read_json(&j);
    let r = &v["rows"][0];
    for key in [
        "nnz_full",
        "assembly_full_seconds",
        "assembly_full_factored_seconds",
        "solve_full",
        "solve_full_spherical_amg",
        "solve_full_factored",
        "hypre_full",
        "locality",
    ] {
        assert!(r[key].is_null(), "{key}");
    }
    assert_eq!(r["spmv_matrix"], "two-point");
    assert_eq!(r["amg_matrix"], "two-point");
    assert!(r["solve_two_point"]["residual"].as_f64().unwrap() <= 1e-7);
    let out = anisph(&["bench", "--dims", "4"]);
    assert_eq!(out.status.code(), Some(2));
}

#[cfg(not(feature = "hypre"))]
#[test]
fn a_hypre_solver_without_the_feature_is_an_input_error_naming_the_rebuild() {
    let d = scratch("nohypre");
    let p = d.join("case.toml");
    std::fs::write(&p, GOOD).unwrap();
    let out = anisph(&["solve", p.to_str().unwrap(), "--solver", "hypre-gmres"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("--features hypre"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn plot_writes_png_or_svg_by_extension_and_fails_cleanly() {
    let d = scratch("plot");
    std::fs::write(d.join("case.toml"), GOOD).unwrap();
    let out = d.join("out");
    let r = anisph(&[
        "solve",
        d.join("case.toml").to_str().unwrap(),
        "--n",
        "8",
        "--out",
        out.to_str().unwrap(),
        "-q",
        "--no-monotone",
    ]);
    assert_ok(&r);
    let csv = out.join("case.csv");
    let plot = |dest: &std::path::Path| {
        anisph(&[
            "plot",
            csv.to_str().unwrap(),
            "--field",
            "p_error",
            "--out",
            dest.to_str().unwrap(),
        ])
    };
    let png = d.join("p.png");
    assert_ok(&plot(&png));
    assert_eq!(&std::fs::read(&png).unwrap()[..4], b"\x89PNG");
    let svg = d.join("p.svg");
    assert_ok(&plot(&svg));
    assert!(std::fs::read_to_string(&svg).unwrap().starts_with("<svg"));
    // another extension, or a folder that does not exist: one line, exit code 2, no file
    for (dest, expect) in [
        (d.join("p.jpg"), "PNG or SVG"),
        (d.join("missing").join("p.png"), "missing"),
    ] {
        let r = plot(&dest);
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "{err}");
        assert!(err.contains(expect), "{err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{err}");
        assert!(!dest.exists());
    }
    // nothing but the two plots, the case and the outputs: no temporary file left over
    let mut names: Vec<String> = std::fs::read_dir(&d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, ["case.toml", "out", "p.png", "p.svg"]);
}

/// An output path that cannot be written fails before any work (no header, no solve), not at
/// the end of a long run; a folder that does not exist yet but can be made is fine.
#[test]
fn unwritable_outputs_fail_before_any_work() {
    let d = scratch("early");
    let case = d.join("case.toml");
    std::fs::write(&case, GOOD).unwrap();
    let c = case.to_str().unwrap();
    let missing = d.join("missing").join("x.json");
    let m = missing.to_str().unwrap();
    let file_as_dir = d.join("case.toml").join("sub");
    let f = file_as_dir.to_str().unwrap();
    for args in [
        vec!["study", c, "--json", m],
        vec!["study", c, "--report", f],
        vec!["study", "deck", "--json", m],
        vec!["monotone", c, "--n", "8", "--json", m],
        vec!["bench", "--json", m],
        vec!["bench", "--export-matrix", f],
        vec!["solve", c, "--n", "8", "--out", f],
    ] {
        let out = anisph(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(out.stdout.is_empty(), "{args:?}: work was done");
        assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: {err}");
        assert!(
            err.contains("missing") || err.contains("not a folder"),
            "{args:?}: {err}"
        );
    }
    let fresh = d.join("new").join("sub");
    let out = anisph(&[
        "solve",
        c,
        "--n",
        "8",
        "--out",
        fresh.to_str().unwrap(),
        "-q",
    ]);
    assert_ok(&out);
    assert!(fresh.join("case.csv").exists());
    // no probe file left behind
    assert!(std::fs::read_dir(&d).unwrap().all(|e| !e
        .unwrap()
        .file_name()
        .to_string_lossy()
        .contains("probe")));
}

#[test]
fn no_output_writes_nothing_even_with_an_output_directory_and_conflicts_with_out() {
    let d = scratch("no-output");
    let case = d.join("case.toml");
    std::fs::write(&case, format!("{GOOD}[output]\ndirectory = \"res\"\n")).unwrap();
    // run from another folder: the case's directory is relative to the case, as its file is
    let elsewhere = d.join("elsewhere");
    std::fs::create_dir_all(&elsewhere).unwrap();
    let run = |extra: &[&str]| {
        let mut args = vec!["solve", case.to_str().unwrap(), "--no-monotone"];
        args.extend_from_slice(extra);
        Command::new(env!("CARGO_BIN_EXE_anisph"))
            .args(&args)
            .current_dir(&elsewhere)
            .output()
            .unwrap()
    };
    let out = run(&["--no-output"]);
    assert_ok(&out);
    assert!(String::from_utf8_lossy(&out.stdout).contains("(no outputs: --no-output)"));
    assert!(
        !d.join("res").exists(),
        "--no-output wrote {}",
        d.join("res").display()
    );
    // without the flag the case's directory is written (the test above can fail)
    assert_ok(&run(&[]));
    assert!(d.join("res").join("case.vtu").exists());
    assert!(!elsewhere.join("res").exists());
    for clash in [
        &["--no-output", "--out", "x"][..],
        &["--no-output", "--export-matrix"],
    ] {
        let out = run(clash);
        assert_eq!(out.status.code(), Some(2), "{clash:?}");
        assert!(String::from_utf8_lossy(&out.stderr).contains("cannot be used with"));
    }
}

/// Every flag of every study changes the run or is refused with exit code 2: the flags the
/// studies used to accept and ignore (layered: --kappa, --kernel, --solver, --report, -q;
/// distortion: --kernel, --solver; a case: --seed; monotone and deck: each other's flags).
#[test]
fn every_study_flag_changes_the_run_or_is_refused() {
    let d = scratch("flags");
    let run_json = |args: &[&str], name: &str| {
        let j = d.join(name);
        let mut a = args.to_vec();
        let path = j.to_str().unwrap().to_string();
        a.extend_from_slice(&["--json", &path]);
        let out = anisph(&a);
        assert_ok(&out);
        read_json(&j)
    };
    // layered: kappa, kernel and solver reach the run (its JSON and its errors)
    let base = [
        "study",
        "layered",
        "--scheme",
        "lv-tensor",
        "--levels",
        "12,16",
    ];
    let plain = run_json(&base, "l0.json");
    let mut with = base.to_vec();
    with.extend_from_slice(&[
        "--kappa",
        "1.6",
        "--kernel",
        "wendland-c2",
        "--solver",
        "direct",
    ]);
    let changed = run_json(&with, "l1.json");
    assert_eq!(changed["discretisation"]["kappa"], 1.6);
    assert_eq!(changed["discretisation"]["kernel"], "wendland-c2");
    assert_eq!(changed["discretisation"]["solver"], "direct");
    assert_ne!(plain["rows"][0]["err_p"], changed["rows"][0]["err_p"]);
    for refused in [&["--report", "x"][..], &["-q"][..]] {
        let mut a = base.to_vec();
        a.extend_from_slice(refused);
        let out = anisph(&a);
        assert_eq!(out.status.code(), Some(2), "{refused:?}: {out:?}");
    }
    // distortion: kernel and solver reach the run
    let base = [
        "study",
        "distortion",
        "--scheme",
        "lv-tensor",
        "--kappa",
        "1.3",
        "--levels",
        "8,12",
        "--tensors",
        "N",
        "-q",
    ];
    let plain = run_json(&base, "d0.json");
    let mut with = base.to_vec();
    with.extend_from_slice(&["--kernel", "wendland-c2", "--solver", "gmres+ilu0"]);
    let changed = run_json(&with, "d1.json");
    assert_eq!(changed["parameters"]["kernel"], "wendland-c2");
    assert_eq!(changed["parameters"]["solver"], "gmres+ilu0");
    assert_ne!(plain["rows"][0]["err_p"], changed["rows"][0]["err_p"]);
    // a case: --seed redraws its jitter, and is refused for a lattice
    let p = d.join("case.toml");
    std::fs::write(&p, GOOD).unwrap();
    let case = p.to_str().unwrap();
    let seven = run_json(&["study", case, "-q"], "c0.json");
    let two = run_json(&["study", case, "--seed", "2", "-q"], "c1.json");
    assert_ne!(
        seven["rows"][0]["levels"][0]["err_p"],
        two["rows"][0]["levels"][0]["err_p"]
    );
    let lattice = d.join("lattice.toml");
    std::fs::write(
        &lattice,
        GOOD.replace("distribution = \"jitter\"\namplitude = 0.1\nseed = 7\n", ""),
    )
    .unwrap();
    let out = anisph(&["study", lattice.to_str().unwrap(), "--seed", "2", "-q"]);
    assert_eq!(out.status.code(), Some(2), "{out:?}");
    assert!(String::from_utf8_lossy(&out.stderr).contains("neither jittered nor graded"));
    // the sweeps do not take each other's flags
    for args in [
        vec!["study", "monotone", "--kappa", "1.6"],
        vec!["study", "monotone", "--solver", "direct"],
        vec!["study", "deck", "--n-check", "8"],
        vec!["study", "deck", "--seeds", "1,2"],
        vec!["study", "layered", "--tensors", "N"],
        vec!["monotone", case, "--solver", "direct"],
    ] {
        let out = anisph(&args);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {out:?}");
    }
    // solve and monotone take the choices: --kappa changes the neighbour count they print
    let neighbours = |args: &[&str]| {
        let out = anisph(args);
        assert_ok(&out);
        String::from_utf8_lossy(&out.stdout)
            .lines()
            .find(|l| l.contains("neighbours per particle"))
            .unwrap_or_default()
            .to_string()
    };
    let solve = ["solve", case, "--no-monotone", "--no-output"];
    let mut wider = solve.to_vec();
    wider.extend_from_slice(&["--kappa", "1.6"]);
    assert_ne!(neighbours(&solve), neighbours(&wider));
    let out = anisph(&["monotone", case, "--kappa", "1.6", "--n", "10"]);
    assert_ok(&out);
    assert!(String::from_utf8_lossy(&out.stdout).contains("kappa 1.6"));
}

/// The L-shape of the reliability report: (i/20, j/20), i, j = 0..20, without i > 10 and
/// j > 10; with a `kind` column marking its whole boundary (1) or none (the bounding box).
fn l_shape(with_kinds: bool) -> String {
    let mut csv = String::from(if with_kinds { "x,y,kind\n" } else { "x,y\n" });
    for j in 0..=20 {
        for i in 0..=20 {
            if i > 10 && j > 10 {
                continue;
            }
            let on_boundary = i == 0
                || j == 0
                || i == 20
                || j == 20
                || (i == 10 && j >= 10)
                || (j == 10 && i >= 10);
            csv.push_str(&format!("{},{}", i as f64 / 20.0, j as f64 / 20.0));
            if with_kinds {
                csv.push_str(if on_boundary { ",1" } else { ",0" });
            }
            csv.push('\n');
        }
    }
    csv
}

fn point_case(dir: &std::path::Path, points: &str, extra: &str) -> PathBuf {
    std::fs::write(dir.join("points.csv"), points).unwrap();
    let case = dir.join("case.toml");
    std::fs::write(
        &case,
        format!(
            "dimension = 2\n[domain]\nmin = [0.0, 0.0]\nmax = [1.0, 1.0]\n[particles]\nfile = \"points.csv\"\n{extra}\n[problem]\nexact = \"sin(pi*x)*cosh(y) + x*y^2\"\ntensor = [[\"13/16\", \"3*sqrt(3)/16\"], [\"3*sqrt(3)/16\", \"7/16\"]]\n"
        ),
    )
    .unwrap();
    case
}

/// The relative L2 error of p that `solve` prints.
fn printed_p_error(out: &Output) -> f64 {
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text
        .lines()
        .find(|l| l.contains("p L2"))
        .expect("an error line");
    let after = line.split("p L2 ").nth(1).unwrap();
    after.split(',').next().unwrap().trim().parse().unwrap()
}

#[test]
fn a_cloud_whose_boundary_is_not_its_box_is_refused_unless_marked_or_allowed() {
    let d = scratch("l_shape");
    let solve = |case: &PathBuf| {
        anisph(&[
            "solve",
            case.to_str().unwrap(),
            "--no-output",
            "--no-monotone",
        ])
    };
    // unmarked: the cut edges would be solved as interior particles (p error 0.40 before)
    let case = point_case(&d, &l_shape(false), "");
    let out = solve(&case);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("incomplete kernel support"), "{err}");
    assert!(err.contains("kind"), "{err}");
    // marked with a kind column: the right answer
    let case = point_case(&d, &l_shape(true), "");
    let out = solve(&case);
    assert_ok(&out);
    let e = printed_p_error(&out);
    assert!(e < 5e-3, "p error {e}");
    // the user says the cloud is what they mean
    let case = point_case(&d, &l_shape(false), "incomplete_support = \"allow\"");
    let out = solve(&case);
    assert_ok(&out);
    let case = point_case(&d, &l_shape(false), "incomplete_support = \"maybe\"");
    let out = anisph(&["solve", case.to_str().unwrap(), "--no-output"]);
    assert_eq!(out.status.code(), Some(2));
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn a_stray_cluster_is_an_error_naming_the_clusters() {
    let d = scratch("stray");
    // a 21 x 21 lattice plus a 3 x 3 cluster at (1.5, 1.5) spaced 0.03 (p error 4.9 before)
    let mut csv = String::from("x,y\n");
    for j in 0..=20 {
        for i in 0..=20 {
            csv.push_str(&format!("{},{}\n", i as f64 / 20.0, j as f64 / 20.0));
        }
    }
    for j in 0..3 {
        for i in 0..3 {
            csv.push_str(&format!(
                "{},{}\n",
                1.5 + 0.03 * i as f64,
                1.5 + 0.03 * j as f64
            ));
        }
    }
    let case = point_case(&d, &csv, "incomplete_support = \"allow\"");
    let out = anisph(&["solve", case.to_str().unwrap(), "--no-output"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("falls apart into 2 clusters of [441, 9]"),
        "{err}"
    );
    std::fs::remove_dir_all(d).unwrap();
}

/// SIGTERM while the outputs are being written: no temporary stays behind, no output appears
/// half-made, and the exit code is 130.
#[cfg(unix)]
#[test]
fn a_terminated_solve_leaves_no_temporary_files() {
    let d = scratch("sigterm");
    std::fs::write(d.join("case.toml"), GOOD).unwrap();
    let out = d.join("out");
    let mut child = Command::new(env!("CARGO_BIN_EXE_anisph"))
        .args([
            "solve",
            d.join("case.toml").to_str().unwrap(),
            "--n",
            "400",
            "--no-monotone",
            "-q",
        ])
        .arg("--out")
        .arg(&out)
        .spawn()
        .unwrap();
    let temporaries = || -> Vec<String> {
        std::fs::read_dir(&out)
            .map(|r| {
                r.filter_map(|e| e.ok())
                    .map(|e| e.file_name().to_string_lossy().into_owned())
                    .filter(|n| n.contains(".tmp-"))
                    .collect()
            })
            .unwrap_or_default()
    };
    // wait until a temporary exists (the writing phase), then terminate
    let start = std::time::Instant::now();
    while temporaries().is_empty() && start.elapsed().as_secs() < 120 {
        if let Ok(Some(_)) = child.try_wait() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    let caught = !temporaries().is_empty();
    let _ = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status();
    let status = child.wait().unwrap();
    assert!(
        caught,
        "the solve ended before its outputs were being written"
    );
    assert_eq!(status.code(), Some(130), "{status:?}");
    assert!(temporaries().is_empty(), "{:?}", temporaries());
    // outputs are all there or none is
    let have = |f: &str| out.join(f).exists();
    assert_eq!(have("case.vtu"), have("case.csv"));
    std::fs::remove_dir_all(d).unwrap();
}

/// The `kind` column of a CSV file (as strings), in row order.
fn csv_column(path: &std::path::Path, column: &str) -> Vec<String> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let k = header.iter().position(|h| *h == column).unwrap();
    lines
        .map(|l| l.split(',').nth(k).unwrap().to_string())
        .collect()
}

/// `solve CASE --n 20 --no-monotone --out OUT`, checked to succeed.
fn solve_at_20(case: &std::path::Path, out: &std::path::Path) -> Output {
    let run = anisph(&[
        "solve",
        case.to_str().unwrap(),
        "--n",
        "20",
        "--no-monotone",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_ok(&run);
    run
}

/// A new kind for the particle at (x, y), or none to keep the file's.
type KindChange = dyn Fn(f64, f64) -> Option<&'static str>;

#[test]
fn a_solves_output_with_flux_particles_reads_back_and_kinds_must_match_the_boundary() {
    let d = scratch("flux_kinds");
    let case = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../cases/neumann_2d.toml"),
    )
    .unwrap();
    std::fs::write(d.join("generated.toml"), &case).unwrap();
    let first = solve_at_20(&d.join("generated.toml"), &d.join("first"));
    let kinds = csv_column(&d.join("first/generated.csv"), "kind");
    assert!(kinds.iter().any(|k| k == "2") && kinds.iter().any(|k| k == "1"));
    // the same case on the solve's own output, .vtu and .csv: the same kinds, the same accuracy
    let from_file = |file: &str| {
        let text = case
            .replace("distribution = \"jitter\"", &format!("file = \"{file}\""))
            .replace("amplitude = 0.3\n", "")
            .replace("levels = [20, 40, 80]\n", "");
        std::fs::write(d.join("from_file.toml"), text).unwrap();
        anisph(&[
            "solve",
            d.join("from_file.toml").to_str().unwrap(),
            "--no-monotone",
            "--out",
            d.join("second").to_str().unwrap(),
        ])
    };
    for file in ["first/generated.vtu", "first/generated.csv"] {
        let second = from_file(file);
        assert_ok(&second);
        assert_eq!(
            csv_column(&d.join("second/from_file.csv"), "kind"),
            kinds,
            "{file}"
        );
        let (e1, e2) = (printed_p_error(&first), printed_p_error(&second));
        // the file's h is kappa (|box|/N)^(1/D), a little smaller than the lattice's
        assert!(
            (e2 / e1 - 1.0).abs() < 0.2,
            "{file}: p error {e2} against {e1}"
        );
    }
    // kinds that contradict [boundary] are refused, naming the particle and the fix
    let points = std::fs::read_to_string(d.join("first/generated.csv")).unwrap();
    let header: Vec<&str> = points.lines().next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (x, y, kind) = (col("x"), col("y"), col("kind"));
    let edited = |change: &KindChange| {
        let mut out = String::from("x,y,volume,kind\n");
        for line in points.lines().skip(1) {
            let v: Vec<&str> = line.split(',').collect();
            let (px, py) = (v[x].parse::<f64>().unwrap(), v[y].parse::<f64>().unwrap());
            let k = change(px, py).unwrap_or(v[kind]);
            out.push_str(&format!("{},{},{},{k}\n", v[x], v[y], v[col("volume")]));
        }
        std::fs::write(d.join("edited.csv"), out).unwrap();
        from_file("edited.csv")
    };
    fn inside(t: f64) -> bool {
        t > 0.0 && t < 1.0
    }
    let refusals: [(&KindChange, &str); 3] = [
        (
            &|px, py| (px == 0.0 && inside(py)).then_some("2"),
            "lies on `left`, which [boundary] makes dirichlet",
        ),
        (
            &|px, py| (px == 1.0 && inside(py)).then_some("dirichlet"),
            "lies only on `right`, whose condition in [boundary] is neumann",
        ),
        (
            &|px, py| ((px - 0.5).abs() < 0.03 && (py - 0.5).abs() < 0.03).then_some("flux"),
            "lies on no face of the bounding box",
        ),
    ];
    for (change, expected) in refusals {
        let out = edited(change);
        assert_eq!(out.status.code(), Some(2));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(expected) && err.contains("particle "), "{err}");
    }
    std::fs::remove_dir_all(d).unwrap();
}

/// A 2D case on `parts` (the `[[domain.part]]` tables) with `extra` after them.
fn shaped(parts: &str, extra: &str) -> String {
    format!("dimension = 2\n{parts}\n[particles]\nn = 20\n[problem]\nexact = \"x*y + x\"\ntensor = {{ eigenvalues = [1.0, 0.2], angle = 30 }}\n{extra}")
}

/// A 3D case on `parts`.
fn shaped3(parts: &str) -> String {
    format!("dimension = 3\n{parts}\n[particles]\nn = 8\n[problem]\nexact = \"x*y + z\"\ntensor = [[\"1\", \"0\", \"0\"], [\"0\", \"1\", \"0\"], [\"0\", \"0\", \"1\"]]\n")
}

const DISK: &str =
    "[[domain.part]]\nshape = \"disk\"\ncentre = [0.0, 0.0]\nradius = 1.0\nname = \"rim\"";

#[test]
fn bad_geometry_is_refused_in_one_line_and_writes_nothing() {
    let hole = |c: &str, op: &str| {
        format!("{DISK}\n[[domain.part]]\nshape = \"disk\"\ncentre = {c}\nradius = 1.0\noperation = \"{op}\"")
    };
    let cases: Vec<BadInput> = vec![
        ("unknown-part", shaped(DISK, "[boundary]\nhole = \"neumann\""), None, vec![], 2, vec!["boundary.hole", "no part `hole`", "rim"]),
        ("apart", shaped(&hole("[3.0, 0.0]", "intersection"), ""), None, vec![], 2, vec!["empty"]),
        ("no-interior", shaped(&hole("[1.5, 1.5]", "intersection"), ""), None, vec![], 2, vec!["no interior"]),
        ("all-removed", shaped(&hole("[0.0, 0.0]", "difference"), ""), None, vec![], 2, vec!["no interior"]),
        ("sdf-positive", shaped("[[domain.part]]\nshape = \"sdf\"\nsdf = \"1 + x^2 + y^2\"\nmin = [-1.0, -1.0]\nmax = [1.0, 1.0]", ""), None, vec![], 2, vec!["no interior"]),
        ("unbounded", shaped("[[domain.part]]\nshape = \"half-space\"\npoint = [0.0, 0.0]\nnormal = [1.0, 0.0]", ""), None, vec![], 2, vec!["unbounded"]),
        ("coarse", shaped(DISK, ""), None, vec!["--n", "2"], 2, vec!["too coarse", "increase n"]),
        ("wrong-key", shaped(&format!("{DISK}\nmin = [0.0, 0.0]"), ""), None, vec![], 2, vec!["domain.part[0].min", "takes centre, radius"]),
        ("box-and-parts", shaped(&format!("[domain]\nmin = [0.0, 0.0]\nmax = [1.0, 1.0]\n{DISK}"), ""), None, vec![], 2, vec!["not both"]),
        ("cylinder-2d", shaped("[[domain.part]]\nshape = \"cylinder\"\nfrom = [0.0, 0.0]\nto = [1.0, 0.0]\nradius = 1.0", ""), None, vec![], 2, vec!["cylinder is 3D"]),
        ("smooth-map", shaped(DISK, "").replace("n = 20", "n = 20\ndistribution = \"smooth\"\namplitude = 0.05"), None, vec![], 2, vec!["smooth map", "box"]),
        ("bowtie", shaped("[[domain.part]]\nshape = \"polygon\"\nvertices = [[0.0, 0.0], [3.0, 1.0], [3.0, 0.0], [0.0, 2.0]]", ""), None, vec![], 2, vec!["domain.part[0].vertices", "crosses itself"]),
        ("open-stl", shaped3("[[domain.part]]\nshape = \"stl\"\nfile = \"open.stl\""), None, vec![], 2, vec!["open.stl", "not closed"]),
        ("empty-stl", shaped3("[[domain.part]]\nshape = \"stl\"\nfile = \"empty.stl\""), None, vec![], 2, vec!["empty.stl"]),
        ("missing-geojson", shaped("[[domain.part]]\nshape = \"polygon\"\nfile = \"nowhere.geojson\"", ""), None, vec![], 2, vec!["nowhere.geojson"]),
        ("line-geojson", shaped("[[domain.part]]\nshape = \"polygon\"\nfile = \"line.geojson\"", ""), None, vec![], 2, vec!["LineString is not a region"]),
    ];
    for (name, ..) in &cases {
        let _ = std::fs::remove_dir_all(scratch(name));
    }
    // a tetrahedron without one face; an STL with no triangles; a GeoJSON line
    let facet = |v: [[f64; 3]; 3]| {
        let p: Vec<String> = v
            .iter()
            .map(|p| format!("    vertex {} {} {}", p[0], p[1], p[2]))
            .collect();
        format!(
            "  facet normal 0 0 0\n   outer loop\n{}\n   endloop\n  endfacet\n",
            p.join("\n")
        )
    };
    let (o, a, b, c) = (
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
    );
    let open = format!(
        "solid open\n{}{}{}endsolid open\n",
        facet([o, b, a]),
        facet([o, a, c]),
        facet([a, b, c])
    );
    std::fs::write(scratch("open-stl").join("open.stl"), open).unwrap();
    std::fs::write(
        scratch("empty-stl").join("empty.stl"),
        "solid empty\nendsolid empty\n",
    )
    .unwrap();
    std::fs::write(
        scratch("line-geojson").join("line.geojson"),
        r#"{"type": "LineString", "coordinates": [[0, 0], [1, 1]]}"#,
    )
    .unwrap();
    let names: Vec<&str> = cases.iter().map(|c| c.0).collect();
    assert_refused(
        cases
            .iter()
            .map(|c| {
                (
                    c.0,
                    c.1.clone(),
                    None,
                    vec!["--out", "out"]
                        .into_iter()
                        .chain(c.3.iter().copied())
                        .collect(),
                    c.4,
                    c.5.clone(),
                )
            })
            .collect(),
    );
    for name in names {
        assert!(!scratch(name).join("out").exists(), "{name}: wrote outputs");
    }
}

#[test]
fn a_shaped_solve_writes_normals_and_boundary_parts() {
    let d = scratch("shaped-out");
    let case = shaped(
        &format!("{DISK}\n[[domain.part]]\nshape = \"disk\"\ncentre = [0.2, 0.0]\nradius = 0.3\nname = \"hole\"\noperation = \"difference\""),
        "[boundary]\nhole = \"neumann\"",
    );
    std::fs::write(d.join("annulus.toml"), case).unwrap();
    let out = anisph(&[
        "solve",
        d.join("annulus.toml").to_str().unwrap(),
        "--no-monotone",
        "--out",
        d.join("out").to_str().unwrap(),
    ]);
    assert_ok(&out);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("boundary: rim dirichlet, hole neumann"),
        "{stdout}"
    );
    let csv = d.join("out/annulus.csv");
    let (x, y) = (csv_column(&csv, "x"), csv_column(&csv, "y"));
    let (nx, ny) = (csv_column(&csv, "normal_x"), csv_column(&csv, "normal_y"));
    let (part, kind) = (csv_column(&csv, "boundary"), csv_column(&csv, "kind"));
    let f = |v: &str| v.parse::<f64>().unwrap();
    let mut seen = [0, 0];
    for i in 0..x.len() {
        let (px, py, n) = (f(&x[i]), f(&y[i]), [f(&nx[i]), f(&ny[i])]);
        let (centre, sign, expected_kind) = match part[i].as_str() {
            "0" => ([0.0, 0.0], 1.0, "1"),
            "1" => ([0.2, 0.0], -1.0, "2"),
            _ => {
                assert_eq!(n, [0.0, 0.0]);
                continue;
            }
        };
        seen[part[i].parse::<usize>().unwrap()] += 1;
        let r = (px - centre[0]).hypot(py - centre[1]);
        let exact = [sign * (px - centre[0]) / r, sign * (py - centre[1]) / r];
        assert!(
            (n[0] - exact[0]).abs() < 1e-8 && (n[1] - exact[1]).abs() < 1e-8,
            "particle {i}: {n:?}"
        );
        assert_eq!(kind[i], expected_kind, "particle {i}");
    }
    // round(2 pi r / dx) on each circle, dx = 2 / 20
    assert_eq!(seen, [63, 19]);
    let vtu =
        String::from_utf8_lossy(&std::fs::read(d.join("out/annulus.vtu")).unwrap()).into_owned();
    assert!(vtu.contains("Name=\"boundary:rim\"") && vtu.contains("Name=\"boundary:hole\""));
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn a_shaped_solve_read_back_with_its_normals_and_parts_solves_the_same_problem() {
    let d = scratch("parts_back");
    let case = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../cases/annulus_2d.toml");
    let first = solve_at_20(&case, &d.join("first"));
    let kinds = csv_column(&d.join("first/annulus_2d.csv"), "kind");
    // the same h as the lattice's (kappa 1.3, dx 0.1), from the file's mean volume
    let volumes: Vec<f64> = csv_column(&d.join("first/annulus_2d.csv"), "volume")
        .iter()
        .map(|v| v.parse().unwrap())
        .collect();
    let dx = (volumes.iter().sum::<f64>() / volumes.len() as f64).sqrt();
    let back = |file: &str, boundary: &str| {
        let text = format!(
            "dimension = 2\n[domain]\nmin = [-1.0, -1.0]\nmax = [1.0, 1.0]\n[particles]\nfile = \"{file}\"\nkappa = {}\n[problem]\nexact = \"sin(2*x)*cosh(y) + x*y^2\"\ntensor = {{ eigenvalues = [1.0, 0.2], angle = 30 }}\n[boundary]\n{boundary}\n[scheme]\nname = \"lv-tensor\"\ngradient = \"quadratic\"\n",
            0.13 / dx
        );
        std::fs::write(d.join("back.toml"), text).unwrap();
        anisph(&[
            "solve",
            d.join("back.toml").to_str().unwrap(),
            "--no-monotone",
            "--out",
            d.join("second").to_str().unwrap(),
        ])
    };
    // the .vtu names its parts; a .csv numbers them
    for (file, boundary) in [
        ("first/annulus_2d.vtu", "hole = \"neumann\""),
        ("first/annulus_2d.csv", "\"1\" = \"neumann\""),
    ] {
        let second = back(file, boundary);
        assert_ok(&second);
        assert_eq!(
            csv_column(&d.join("second/back.csv"), "kind"),
            kinds,
            "{file}"
        );
        let (e1, e2) = (printed_p_error(&first), printed_p_error(&second));
        assert!(
            (e2 / e1 - 1.0).abs() < 1e-3,
            "{file}: p error {e2} against {e1}"
        );
    }
    // what is refused, in one line naming the key or the column
    let refused = |file: &str, boundary: &str, expected: &str| {
        let out = back(file, boundary);
        assert_eq!(out.status.code(), Some(2), "{file} {boundary}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(expected), "{err}");
    };
    refused(
        "first/annulus_2d.vtu",
        "well = \"neumann\"",
        "boundary.well: the point file has no boundary part `well` (its `boundary` column names: outer, hole)",
    );
    refused(
        "first/annulus_2d.vtu",
        "left = \"neumann\"",
        "no boundary part `left`",
    );
    let without = |keep_normals: bool, keep_boundary: bool| {
        let text = std::fs::read_to_string(d.join("first/annulus_2d.csv")).unwrap();
        let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
        let keep: Vec<usize> = (0..header.len())
            .filter(|&k| keep_normals || !header[k].starts_with("normal"))
            .filter(|&k| keep_boundary || header[k] != "boundary")
            .collect();
        let out: String = text
            .lines()
            .map(|l| {
                let v: Vec<&str> = l.split(',').collect();
                keep.iter().map(|&k| v[k]).collect::<Vec<_>>().join(",") + "\n"
            })
            .collect();
        std::fs::write(d.join("edited.csv"), out).unwrap();
        "edited.csv"
    };
    refused(
        without(false, true),
        "\"1\" = \"neumann\"",
        "boundary.1: a neumann part needs the particles' outward normals: add the columns nx, ny",
    );
    refused(
        without(true, false),
        "",
        "normal and area columns need a `boundary` column",
    );
    std::fs::remove_dir_all(d).unwrap();
}

#[path = "cli/media.rs"]
mod media;

#[test]
fn study_monotone_sweeps_the_ratios_angles_and_clouds_asked_for() {
    let d = scratch("strong-sweep");
    let json = d.join("sweep.json");
    let out = anisph(&[
        "study",
        "monotone",
        "--scheme",
        "seibold",
        "--ratios",
        "1000",
        "--angles",
        "30",
        "--jitter",
        "--levels",
        "8,16",
        "--n-check",
        "8",
        "--n-rotated",
        "8",
        "-q",
        "--json",
        json.to_str().unwrap(),
    ]);
    assert_ok(&out);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("ratios 1000, angles 30"), "{stdout}");
    let sweep = read_json(&json)["sweep"].as_array().unwrap().clone();
    assert_eq!(sweep.len(), 2, "one row per cloud");
    let clouds: Vec<&str> = sweep
        .iter()
        .map(|r| r["convergence"]["distribution"].as_str().unwrap())
        .collect();
    assert!(
        clouds[0] == "uniform" && clouds[1].starts_with("jitter"),
        "{clouds:?}"
    );
    for r in &sweep {
        assert_eq!(r["report"]["infeasible_rows"], 0, "{r}");
        assert_eq!(r["report"]["m_matrix_certificate"], true, "{r}");
    }
    for bad in [["--ratios", "0.5"], ["--angles", "nan"]] {
        let out = anisph(&[
            "study", "monotone", "--scheme", "seibold", bad[0], bad[1], "-q",
        ]);
        assert_eq!(out.status.code(), Some(2), "{bad:?}: {out:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        let named = err.contains(&bad[0][2..]) && err.to_lowercase().contains(bad[1]);
        assert!(named, "{err}");
    }
}

/// `--limiter afc` (and `[scheme] limiter`): `solve` reports the Picard steps, `monotone` the
/// flux-corrected checks (monotone where the linear scheme is not), `study monotone` its
/// columns; a bad value and a pure-Neumann case are input errors naming the key.
#[test]
fn the_afc_limiter_is_reported_by_solve_monotone_and_the_sweep() {
    let rotated = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../cases/rotated_aniso_2d.toml"
    );
    let d = scratch("afc");
    let json = d.join("solve.json");
    let out = anisph(&[
        "solve",
        rotated,
        "--n",
        "12",
        "--limiter",
        "afc",
        "--no-output",
        "--no-monotone",
        "-v",
        "--json",
        json.to_str().unwrap(),
    ]);
    assert_ok(&out);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("limiter afc:") && stdout.contains("Picard steps"),
        "{stdout}"
    );
    let level = &read_json(&json)["level"];
    assert!(
        level["limiter"]["picard_iterations"].as_u64().unwrap() >= 2,
        "{level}"
    );
    assert!(
        level["limiter"]["residual"].as_f64().unwrap() <= 1e-10,
        "{level}"
    );
    for (limiter, verdict) in [("none", "NOT monotone"), ("afc", "=> monotone")] {
        let json = d.join(format!("monotone-{limiter}.json"));
        let out = anisph(&[
            "monotone",
            rotated,
            "--n",
            "12",
            "--limiter",
            limiter,
            "--json",
            json.to_str().unwrap(),
        ]);
        assert_ok(&out);
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(stdout.contains(verdict), "{limiter}: {stdout}");
        let limited = &read_json(&json)["limited"];
        match limiter {
            "afc" => assert_eq!(
                limited["source_undershoot"].as_f64(),
                Some(0.0),
                "{limited}"
            ),
            _ => assert!(limited.is_null(), "{limited}"),
        }
    }
    // the case key, and a bad value of it
    let case = d.join("limited.toml");
    let text = std::fs::read_to_string(rotated).unwrap();
    std::fs::write(
        &case,
        text.replace("[scheme]", "[scheme]\nlimiter = \"afc\""),
    )
    .unwrap();
    let out = anisph(&[
        "solve",
        case.to_str().unwrap(),
        "--n",
        "10",
        "--no-output",
        "-v",
    ]);
    assert_ok(&out);
    assert!(String::from_utf8_lossy(&out.stdout).contains("limiter afc:"));
    std::fs::write(
        &case,
        text.replace("[scheme]", "[scheme]\nlimiter = \"bogus\""),
    )
    .unwrap();
    let out = anisph(&["solve", case.to_str().unwrap(), "--no-output"]);
    assert_eq!(out.status.code(), Some(2), "{out:?}");
    assert!(String::from_utf8_lossy(&out.stderr).contains("`bogus`, expected `none` or `afc`"));
    let neumann = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../cases/pure_neumann_2d.toml"
    );
    let out = anisph(&[
        "solve",
        neumann,
        "--n",
        "8",
        "--limiter",
        "afc",
        "--no-output",
    ]);
    assert_eq!(out.status.code(), Some(2), "{out:?}");
    assert!(String::from_utf8_lossy(&out.stderr).contains("scheme.limiter"));
    // the sweep
    let json = d.join("sweep.json");
    let out = anisph(&[
        "study",
        "monotone",
        "--scheme",
        "brookshaw",
        "--ratios",
        "100",
        "--angles",
        "30",
        "--levels",
        "8,16",
        "--n-check",
        "8",
        "--n-rotated",
        "8",
        "--limiter",
        "afc",
        "-q",
        "--json",
        json.to_str().unwrap(),
    ]);
    assert_ok(&out);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("limiter afc") && stdout.contains("afc:"),
        "{stdout}"
    );
    let sweep = &read_json(&json)["sweep"][0]["report"];
    assert!(
        sweep["positive_offdiagonals"].as_u64().unwrap() > 0,
        "{sweep}"
    );
    assert_eq!(
        sweep["limited"]["source_undershoot"].as_f64(),
        Some(0.0),
        "{sweep}"
    );
}
