//! `mpirun -n P anisph-mpi` against the serial run: the gathered matrix, the solution and the
//! errors, on P = 1..4 ranks (oversubscribed on a 2-core machine, one thread per rank).

#[path = "../../anisph/tests/support/distributed_case.rs"]
mod distributed_case;

use serde_json::Value;
use std::path::Path;
use std::process::Command;

/// `mpirun` with the settings Open MPI needs in a container, as root and with more ranks than
/// cores; `None` (and a printed line) where there is no `mpirun`.
fn mpirun(ranks: usize) -> Option<Command> {
    if Command::new("mpirun").arg("--version").output().is_err() {
        println!("SKIPPED: no mpirun on PATH (install libopenmpi-dev / openmpi-bin)");
        return None;
    }
    let mut c = Command::new("mpirun");
    c.args(["--oversubscribe", "-n", &ranks.to_string()])
        .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
        .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
        .env("OMPI_MCA_rmaps_base_oversubscribe", "1")
        .env("RAYON_NUM_THREADS", "1")
        .arg(env!("CARGO_BIN_EXE_anisph-mpi"));
    Some(c)
}

/// Runs `case` on `ranks` ranks with the serial check; the summary.
fn run(case: &Path, ranks: usize, out: &Path) -> Option<Value> {
    let mut c = mpirun(ranks)?;
    let o = c
        .args([
            "solve",
            case.to_str().unwrap(),
            "--tol",
            "1e-12",
            "--check-serial",
            "--out",
        ])
        .arg(out)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{}: {}",
        case.display(),
        String::from_utf8_lossy(&o.stderr)
    );
    let text = std::fs::read_to_string(out.join("summary.json")).unwrap();
    Some(serde_json::from_str(&text).unwrap())
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap()
}

/// The rows of a rank's CSV piece, each with a finite pressure.
fn csv_particles(path: &Path) -> u64 {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let p = header.iter().position(|&c| c == "pressure");
    let p = p.unwrap_or_else(|| panic!("{}: no pressure column in {header:?}", path.display()));
    let mut rows = 0;
    for line in lines {
        let value: f64 = line
            .split(',')
            .nth(p)
            .and_then(|v| v.parse().ok())
            .unwrap_or(f64::NAN);
        assert!(value.is_finite(), "{}: row {rows}: {line}", path.display());
        rows += 1;
    }
    rows
}

/// The summary's serial check: the same pattern, the matrix to 1e-14, the solution to 1e-9
/// and the four errors to three digits.
fn matches_serial(s: &Value, what: &str) {
    let serial = &s["serial"];
    assert_eq!(serial["same_pattern"], Value::Bool(true), "{what}");
    assert!(f(&serial["matrix_difference"]) <= 1e-14, "{what}: {serial}");
    assert!(
        f(&serial["solution_difference"]) <= 1e-9,
        "{what}: {serial}"
    );
    for k in 0..4 {
        let (e, es) = (f(&s["errors"][k]), f(&serial["serial_errors"][k]));
        assert!(
            (e - es).abs() <= 1e-3 * es,
            "{what}: error {k} {e} vs serial {es}"
        );
    }
}

#[test]
fn every_rank_count_gives_the_serial_matrix_solution_and_errors() {
    let dir = std::env::temp_dir().join(format!("anisph-mpi-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for dimension in [2, 3] {
        for scheme in ["lukyanov-vuik", "lv-tensor"] {
            for jitter in [false, true] {
                for mixed in [false, true] {
                    let name = format!("{dimension}d-{scheme}-{jitter}-{mixed}");
                    let case = dir.join(format!("{name}.toml"));
                    let text = distributed_case::text(dimension, scheme, jitter, mixed);
                    std::fs::write(&case, text).unwrap();
                    let mut iterations = Vec::new();
                    for ranks in 1..=4 {
                        let out = dir.join(format!("{name}-{ranks}"));
                        let Some(s) = run(&case, ranks, &out) else {
                            return;
                        };
                        let what = format!("{name}, P = {ranks}");
                        matches_serial(&s, &what);
                        assert_eq!(s["converged"], Value::Bool(true), "{what}");
                        let owned: u64 = (0..ranks)
                            .map(|r| s["rank"][r]["owned"].as_u64().unwrap())
                            .sum();
                        assert_eq!(
                            owned,
                            s["particles"].as_u64().unwrap(),
                            "{what}: every particle owned once"
                        );
                        if ranks > 1 {
                            assert!(
                                (0..ranks).all(|r| s["rank"][r]["ghosts"].as_u64().unwrap() > 0),
                                "{what}"
                            );
                        }
                        let mut csv_rows = 0;
                        for r in 0..ranks {
                            assert!(
                                out.join(format!("solution_{r:04}.vtu")).exists(),
                                "{what}: piece {r}"
                            );
                            csv_rows += csv_particles(&out.join(format!("solution_{r:04}.csv")));
                        }
                        assert_eq!(
                            csv_rows,
                            s["particles"].as_u64().unwrap(),
                            "{what}: the CSV pieces hold every particle once"
                        );
                        assert!(out.join("solution.pvtu").exists(), "{what}");
                        assert_eq!(s["generation"], "per rank", "{what}");
                        iterations.push(s["iterations"].as_u64().unwrap() as f64);
                    }
                    println!(
                        "{name}: hypre GMRES + BoomerAMG iterations at P = 1..4: {iterations:?}"
                    );
                    assert!(
                        iterations[3] <= 1.5 * iterations[0],
                        "{name}: iterations {iterations:?}"
                    );
                }
            }
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn what_is_not_distributed_is_refused_with_exit_code_2() {
    let case = |name: &str| format!("{}/../../cases/{name}", env!("CARGO_MANIFEST_DIR"));
    let refused: [(String, &[&str], &str); 3] = [
        (
            case("deck_2d.toml"),
            &["--scheme", "seibold"],
            "seibold is not distributed",
        ),
        (case("pure_neumann_2d.toml"), &[], "pure-Neumann"),
        // a case asking for the flux limiter, which the distributed solve does not have
        (case("rotated_aniso_3d.toml"), &[], "scheme.limiter"),
    ];
    for (file, args, expected) in refused {
        let Some(mut c) = mpirun(2) else { return };
        let o = c
            .args(["solve", &file, "--n", "8"])
            .args(args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{file} {args:?}: {err}");
        assert!(err.contains(expected), "{err}");
    }
}

#[test]
fn shaped_and_graded_clouds_are_cut_from_the_whole_cloud_and_agree_with_the_serial_run() {
    let dir = std::env::temp_dir().join(format!("anisph-mpi-shaped-{}", std::process::id()));
    for (case, n) in [("annulus_heterogeneous_2d", 40), ("graded_2d", 48)] {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../../cases/{case}.toml"));
        for ranks in [2, 3] {
            let out = dir.join(format!("{case}-{ranks}"));
            let Some(mut c) = mpirun(ranks) else { return };
            let o = c
                .args(["solve", path.to_str().unwrap(), "--n", &n.to_string()])
                .args(["--tol", "1e-12", "--check-serial", "--out"])
                .arg(&out)
                .output()
                .unwrap();
            assert!(
                o.status.success(),
                "{case}: {}",
                String::from_utf8_lossy(&o.stderr)
            );
            let s: Value =
                serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                    .unwrap();
            let what = format!("{case}, P = {ranks}");
            assert_eq!(s["generation"], "replicated", "{what}");
            matches_serial(&s, &what);
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}
