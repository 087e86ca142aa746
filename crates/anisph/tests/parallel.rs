//! Parallel results equal serial results bit for bit; direct solve residuals.

mod common;
#[path = "support/distributed_case.rs"]
mod distributed_case;

use anisph::assembly::assemble;
use anisph::cloud::Distribution;
use anisph::kernel::KernelKind;
use anisph::linalg::{LinearSolver, SolverKind};
use anisph::operators::SphOperators;
use anisph::problem::Problem;
use anisph::scheme::{SchemeContext, SchemeKind};
use common::cloud;

fn system<const D: usize>(
    n: usize,
    tensor: &[[&str; D]; D],
) -> (anisph::linalg::CsrMatrix, Vec<f64>) {
    let (c, nl) = cloud::<D>(
        n,
        Distribution::Jitter {
            amplitude: 0.3,
            seed: 5,
        },
    );
    let problem = Problem::<D>::manufactured("sin(x)*exp(y) + x*y", tensor).unwrap();
    let s = problem.sample(&c).unwrap();
    let ops = SphOperators::new(&c, &nl, &KernelKind::CubicSpline).unwrap();
    let ctx = SchemeContext::new(&ops, &s.mobility).unwrap();
    let sys = assemble(&SchemeKind::LukyanovVuik, &ctx, &c, &s, 0.0).unwrap();
    (sys.matrix, sys.rhs)
}

fn serial<T: Send>(f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(f)
}

#[test]
fn assembly_is_bitwise_independent_of_thread_count() {
    let t2 = [["1 + 0.3*x", "0.2"], ["0.2", "0.5"]];
    let par = rayon::ThreadPoolBuilder::new()
        .num_threads(3)
        .build()
        .unwrap()
        .install(|| system::<2>(30, &t2));
    let ser = serial(|| system::<2>(30, &t2));
    assert_eq!(par, ser);
    let t3 = [
        ["1", "0.1", "0"],
        ["0.1", "0.5", "0"],
        ["0", "0", "0.25 + 0.1*z"],
    ];
    let par = rayon::ThreadPoolBuilder::new()
        .num_threads(3)
        .build()
        .unwrap()
        .install(|| system::<3>(8, &t3));
    let ser = serial(|| system::<3>(8, &t3));
    assert_eq!(par, ser);
}

#[test]
fn direct_solve_reaches_a_small_true_residual() {
    let (a, b) = system::<2>(30, &[["13/16", "3*sqrt(3)/16"], ["3*sqrt(3)/16", "7/16"]]);
    let (x, info) = SolverKind::Direct.solve(&a, &b).unwrap();
    assert!(info.residual < 1e-12, "{}", info.residual);
    let ax = a.mul_vec(&x);
    let err: f64 = ax
        .iter()
        .zip(&b)
        .map(|(p, q)| (p - q).abs())
        .fold(0.0, f64::max);
    let scale: f64 = b.iter().map(|v| v.abs()).fold(0.0, f64::max);
    assert!(err <= 1e-10 * scale);
}

#[test]
fn amg_krylov_solves_are_bitwise_independent_of_thread_count() {
    let (a, b) = system::<2>(60, &[["13/16", "3*sqrt(3)/16"], ["3*sqrt(3)/16", "7/16"]]);
    for name in ["gmres+amg", "bicgstab+ilu0"] {
        let s: SolverKind = name.parse().unwrap();
        let par = rayon::ThreadPoolBuilder::new()
            .num_threads(3)
            .build()
            .unwrap()
            .install(|| s.solve(&a, &b).unwrap().0);
        let ser = serial(|| s.solve(&a, &b).unwrap().0);
        assert_eq!(par, ser, "{name}");
    }
}

#[test]
fn the_factored_full_scheme_is_bitwise_independent_of_thread_count() {
    use anisph::assembly::assemble_factored;
    use anisph::linalg::LinearOperator;
    // right-hand side, products and the GMRES + AMG solution on the factored operator
    let run = || {
        let (c, nl) = cloud::<2>(
            60,
            Distribution::Jitter {
                amplitude: 0.3,
                seed: 5,
            },
        );
        let tensor = [["13/16", "3*sqrt(3)/16"], ["3*sqrt(3)/16", "7/16"]];
        let problem = Problem::<2>::manufactured("sin(x)*exp(y) + x*y", &tensor).unwrap();
        let s = problem.sample(&c).unwrap();
        let ops = SphOperators::new(&c, &nl, &KernelKind::CubicSpline).unwrap();
        let ctx = SchemeContext::new(&ops, &s.mobility).unwrap();
        let f = assemble_factored(SchemeKind::LukyanovVuik, &ctx, &c, &s, 0.0).unwrap();
        let x: Vec<f64> = (0..f.nrows()).map(|k| (0.7 * k as f64).sin()).collect();
        let solver = SolverKind::default();
        let (p, _) = anisph::solve::Prepared::on_operator(solver, &f, f.system.matrix.clone(), "")
            .and_then(|s| s.solve(&f.system.rhs))
            .unwrap();
        (f.system.rhs.clone(), f.apply(&x), p)
    };
    let par = rayon::ThreadPoolBuilder::new()
        .num_threads(3)
        .build()
        .unwrap()
        .install(run);
    assert_eq!(par, serial(run));
}

/// The cloud of a shaped case: positions, volumes, normals, as bits.
fn shaped_cloud(name: &str, n: usize) -> Vec<u64> {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../../cases/{name}.toml"));
    let case = anisph::io::Case::from_path(&path).unwrap();
    let setup = case.setup::<2>().unwrap();
    let g = setup.geometry.as_ref().unwrap();
    let c = anisph::cloud::shaped_lattice(g, n, setup.kappa, setup.distribution).unwrap();
    let s = c.surface.as_ref().unwrap();
    c.positions
        .iter()
        .flatten()
        .chain(&c.volumes)
        .chain(s.normals.iter().flatten())
        .chain(&s.areas)
        .map(|v| v.to_bits())
        .collect()
}

#[test]
fn shaped_clouds_are_bitwise_independent_of_thread_count() {
    for name in ["disk_2d", "annulus_2d"] {
        let par = rayon::ThreadPoolBuilder::new()
            .num_threads(3)
            .build()
            .unwrap()
            .install(|| shaped_cloud(name, 160));
        assert_eq!(par, serial(|| shaped_cloud(name, 160)), "{name}");
    }
}

// ---- distributed ≡ serial: the rows of P ranks, gathered, are the serial system ----

/// The largest difference between the gathered rows of `ranks` ranks and the serial system,
/// relative to each row's largest entry; panics on a different pattern.
fn distributed_difference<const D: usize>(text: &str, ranks: usize) -> f64 {
    use anisph::analysis::distributed::{gather_serial, owned_rows, Partition};
    let case = anisph::io::Case::from_toml(text, "distributed test").unwrap();
    let setup = case.setup::<D>().unwrap();
    let cloud = anisph::analysis::particles(&setup, case.n).unwrap();
    let serial = anisph::analysis::with_discretisation(&setup, case.n, |d| {
        assemble(&d.scheme, d.ctx, d.cloud, d.problem, 0.0)
    })
    .unwrap();
    let partition = Partition::new(&cloud, ranks).unwrap();
    let parts: Vec<_> = (0..ranks)
        .map(|r| owned_rows(&setup, &cloud, &partition, r).unwrap())
        .collect();
    assert!(parts.iter().all(|p| p.ghosts > 0 && p.owned < cloud.len()));
    let (gathered, rhs) = gather_serial(&parts);
    matrix_difference(&serial, &gathered, &rhs)
}

/// The largest difference of `(gathered, rhs)` from the serial system, relative to each row's
/// largest entry; panics on a different pattern.
fn matrix_difference(
    serial: &anisph::assembly::LinearSystem,
    gathered: &anisph::linalg::CsrMatrix,
    rhs: &[f64],
) -> f64 {
    let (worst, same) = anisph::analysis::distributed::difference_from_serial(
        &serial.matrix,
        &serial.rhs,
        gathered,
        rhs,
    );
    assert!(same, "a row's pattern differs from the serial one");
    worst
}

#[test]
fn rows_gathered_from_ranks_equal_the_serial_system() {
    for scheme in ["lukyanov-vuik", "lv-tensor"] {
        for jitter in [false, true] {
            for mixed in [false, true] {
                let what = format!("{scheme}, jitter {jitter}, mixed faces {mixed}");
                for ranks in [2, 3, 4] {
                    let e2 = distributed_difference::<2>(
                        &distributed_case::text(2, scheme, jitter, mixed),
                        ranks,
                    );
                    assert!(e2 <= 1e-14, "2D {what}, P = {ranks}: {e2:e}");
                }
                let e3 = distributed_difference::<3>(
                    &distributed_case::text(3, scheme, jitter, mixed),
                    3,
                );
                assert!(e3 <= 1e-14, "3D {what}, P = 3: {e3:e}");
            }
        }
    }
}

/// Ranks that generate their own part of the lattice: each holds exactly its particles and
/// those within the reach of them (counted against the whole cloud), with the whole cloud's
/// positions bit for bit, and their rows, gathered, are the serial system.
fn generated_parts_check<const D: usize>(text: &str, ranks: usize) -> f64 {
    use anisph::analysis::convergence::{with_cloud_discretisation, SupportCheck};
    use anisph::analysis::distributed::{
        face_probe, gather_serial, generated_local_cloud, owned_rows_of, reach, LatticePartition,
    };
    let case = anisph::io::Case::from_toml(text, "distributed test").unwrap();
    let setup = case.setup::<D>().unwrap();
    let nodes = anisph::cloud::LatticeNodes::new(&setup.domain, case.n).unwrap();
    let probe = face_probe(&setup, &nodes, case.n).unwrap();
    let (reach, step) = reach(&setup, &probe).unwrap();
    let partition = LatticePartition::new(nodes, ranks).unwrap();
    let mut locals: Vec<_> = (0..ranks)
        .map(|r| generated_local_cloud(&setup, case.n, &partition, r, reach).unwrap())
        .collect();
    // the ids, as the ranks agree on them: a prefix sum of the owned unknowns, then each
    // ghost's id from its owner
    let counts: Vec<usize> = locals.iter().map(|l| l.owned_unknown_count()).collect();
    let total: usize = counts.iter().sum();
    let firsts: Vec<usize> = counts
        .iter()
        .scan(0, |a, &c| {
            let f = *a;
            *a += c;
            Some(f)
        })
        .collect();
    for (r, l) in locals.iter_mut().enumerate() {
        l.number_owned(firsts[r], total);
    }
    let answers: Vec<_> = locals.clone();
    for l in locals.iter_mut() {
        l.number_ghosts(|g| answers[partition.owner(g as usize)].owned_id_of(g));
    }
    let whole = anisph::analysis::particles(&setup, case.n).unwrap();
    let mut seen = vec![0usize; whole.len()];
    let mut parts = Vec::new();
    for (r, l) in locals.iter().enumerate() {
        // exactly the owned particles and those within the reach of one of them
        let owned: Vec<usize> = l.owned.iter().map(|&i| l.global[i] as usize).collect();
        for &g in &owned {
            seen[g] += 1;
        }
        let near = |j: usize| {
            owned.iter().any(|&i| {
                let (a, b) = (whole.positions[i], whole.positions[j]);
                (0..D).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>() <= reach * reach
            })
        };
        let expected = (0..whole.len()).filter(|&j| near(j)).count();
        assert_eq!(
            l.cloud.len(),
            expected,
            "rank {r}: holds its range and its halo, nothing else"
        );
        for (k, &g) in l.global.iter().enumerate() {
            assert_eq!(l.cloud.positions[k], whole.positions[g as usize]);
            assert_eq!(l.cloud.kinds[k], whole.kinds[g as usize]);
        }
        assert!(l
            .ids
            .iter()
            .zip(&l.global)
            .all(|(&id, &g)| (id == u32::MAX) != whole.is_unknown(g as usize)));
        parts.push(
            with_cloud_discretisation(&setup, &l.cloud, SupportCheck::Among(&l.owned), |d| {
                owned_rows_of(d, l, step)
            })
            .unwrap(),
        );
    }
    assert!(seen.iter().all(|&s| s == 1), "every particle owned once");
    let serial = anisph::analysis::with_discretisation(&setup, case.n, |d| {
        assemble(&d.scheme, d.ctx, d.cloud, d.problem, 0.0)
    })
    .unwrap();
    let (gathered, rhs) = gather_serial(&parts);
    matrix_difference(&serial, &gathered, &rhs)
}

#[test]
fn ranks_that_generate_their_own_part_hold_only_it_and_its_halo() {
    for (scheme, jitter, mixed) in [
        ("lukyanov-vuik", true, true),
        ("lv-tensor", false, true),
        ("lv-tensor", true, false),
    ] {
        for ranks in [2, 3] {
            let e2 = generated_parts_check::<2>(
                &distributed_case::text(2, scheme, jitter, mixed),
                ranks,
            );
            assert!(
                e2 <= 1e-14,
                "2D {scheme} jitter {jitter} mixed {mixed} P = {ranks}: {e2:e}"
            );
        }
        let e3 = generated_parts_check::<3>(&distributed_case::text(3, scheme, jitter, mixed), 2);
        assert!(
            e3 <= 1e-14,
            "3D {scheme} jitter {jitter} mixed {mixed}: {e3:e}"
        );
    }
}
