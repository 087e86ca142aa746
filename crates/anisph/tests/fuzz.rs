//! A stable-toolchain fuzzer for the input readers: byte-level mutations of a corpus of valid
//! inputs (the shipped cases, point files in CSV and VTU, formulas, geometry files) fed to the
//! case reader, the formula parser, evaluator and differentiator, the point readers and the
//! polygon (CSV, GeoJSON) and STL (ASCII, binary) readers; every input must give a
//! value or an error, never a panic. Valid mutated cases are also discretised and solved on a
//! small cloud now and then.
//!
//! `cargo test --release -p anisph --test fuzz` runs 10⁵ executions (`.ci/run`);
//! `ANISPH_FUZZ_EXECUTIONS=10000000 ANISPH_FUZZ_SEED=2 cargo test --release -p anisph --test
//! fuzz -- --nocapture` runs longer. A crash prints the input that caused it: add it to
//! `crashes` below as a regression test.

use anisph::analysis::{run_level, Setup};
use anisph::io::{csv::read_points_str, vtk::vtu_points_as_csv, Case, InDimension};
use anisph::problem::expr::Expr;
use rand::{Rng, SeedableRng};
use std::panic::{catch_unwind, AssertUnwindSafe};

const CASES: [&str; 15] = [
    include_str!("../../../cases/deck_2d.toml"),
    include_str!("../../../cases/cube_3d.toml"),
    include_str!("../../../cases/rotated_aniso_2d.toml"),
    include_str!("../../../cases/neumann_2d.toml"),
    include_str!("../../../cases/neumann_3d.toml"),
    include_str!("../../../cases/pure_neumann_2d.toml"),
    include_str!("../../../cases/two_layer_2d.toml"),
    include_str!("../../../cases/lognormal_2d.toml"),
    include_str!("../../../cases/heterogeneous_2d.toml"),
    include_str!("../../../cases/disk_2d.toml"),
    include_str!("../../../cases/annulus_2d.toml"),
    include_str!("../../../cases/l_shape_2d.toml"),
    include_str!("../../../cases/plate_holes_2d.toml"),
    include_str!("../../../cases/ball_3d.toml"),
    include_str!("../../../cases/cube_bore_3d.toml"),
];

/// Geometry files: the shipped GeoJSON plate, a CSV polygon with a hole, an ASCII STL
/// tetrahedron, and the shipped binary STL.
const GEOJSON: &str = include_str!("../../../cases/geometry/plate_holes.geojson");
const POLYGON_CSV: &str = "x,y\n0,0\n2,0\n2,1\n0,1\n\n0.5,0.4\n0.7,0.5\n0.5,0.6\n";
const STL_ASCII: &str = "solid t\n facet normal 0 0 -1\n  outer loop\n   vertex 0 0 0\n   vertex 0 1 0\n   vertex 1 0 0\n  endloop\n endfacet\n facet normal 0 -1 0\n  outer loop\n   vertex 0 0 0\n   vertex 1 0 0\n   vertex 0 0 1\n  endloop\n endfacet\n facet normal 1 1 1\n  outer loop\n   vertex 1 0 0\n   vertex 0 1 0\n   vertex 0 0 1\n  endloop\n endfacet\n facet normal -1 0 0\n  outer loop\n   vertex 0 0 0\n   vertex 0 0 1\n   vertex 0 1 0\n  endloop\n endfacet\nendsolid t\n";
const STL_BINARY: &[u8] = include_bytes!("../../../cases/geometry/bore.stl");

const FORMULAS: [&str; 8] = [
    "sin(pi*x)*cosh(y) + x*y^2",
    "1 + 9*step(x-0.525) - 1.05*step(x-0.51)*step(0.52-x)",
    "exp(-((x-0.5)^2 + (y-0.5)^2)/0.01) / sqrt(2*pi)",
    "x^y + log(abs(y) + 1e-3) - tanh(z)/3",
    "((1 + x)*(2 - y))^(1/3) + sign(x - y)",
    "-(-x) + +y - 1e308*1e10 + 1e-320",
    "cos(2*x)*exp(y) + x*y",
    "3*sqrt(3)/16 + tan(x)/cosh(y)^2",
];

/// Tokens the mutator inserts: the grammar's pieces and the values that break numerics.
const TOKENS: [&str; 24] = [
    "[",
    "]",
    "=",
    "\"",
    ",",
    "\n",
    "(",
    ")",
    "^",
    "-",
    "x",
    "step(",
    "nan",
    "inf",
    "1e308",
    "1e-320",
    "0",
    "-1",
    "[[problem.region]]\nwhere = \"x > 0.5\"\ntensor = [[1, 0], [0, 1]]\n",
    "kind",
    "volume",
    "m_xx",
    "4294967295",
    "levels = [2]",
];

fn csv_seed() -> String {
    let mut s = String::from("x,y,volume,kind,m_xx,m_xy,m_yy,boundary,nx,ny\n");
    let side = |i: i32| f64::from(i32::from(i == 6) - i32::from(i == 0));
    for j in 0..=6 {
        for i in 0..=6 {
            let b = i == 0 || j == 0 || i == 6 || j == 6;
            s.push_str(&format!(
                "{},{},{},{},1,0.1,0.5,{},{},{}\n",
                f64::from(i) / 6.0,
                f64::from(j) / 6.0,
                1.0 / 36.0,
                u8::from(b),
                if b { "wall" } else { "-1" },
                side(i),
                side(j)
            ));
        }
    }
    s
}

fn vtu_seed() -> String {
    let (mut points, mut volume, mut kind) = (String::new(), String::new(), String::new());
    for j in 0..=4 {
        for i in 0..=4 {
            points.push_str(&format!("{} {} 0 ", i as f64 / 4.0, j as f64 / 4.0));
            volume.push_str("0.0625 ");
            kind.push_str(if i == 0 || j == 0 || i == 4 || j == 4 {
                "1 "
            } else {
                "0 "
            });
        }
    }
    format!(
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n  <UnstructuredGrid>\n    <Piece NumberOfPoints=\"25\" NumberOfCells=\"0\">\n      <PointData>\n        <DataArray type=\"Float64\" Name=\"volume\" NumberOfComponents=\"1\" format=\"ascii\">\n{volume}\n        </DataArray>\n        <DataArray type=\"Int64\" Name=\"kind\" NumberOfComponents=\"1\" format=\"ascii\">\n{kind}\n        </DataArray>\n      </PointData>\n      <Points>\n        <DataArray type=\"Float64\" NumberOfComponents=\"3\" format=\"ascii\">\n{points}\n        </DataArray>\n      </Points>\n    </Piece>\n  </UnstructuredGrid>\n</VTKFile>\n"
    )
}

/// One to four mutations of `seed`: a byte replaced, a range deleted or repeated, a token
/// inserted, or a piece of `other` spliced in.
fn mutate(rng: &mut impl Rng, seed: &str, other: &str) -> String {
    let mut b = seed.as_bytes().to_vec();
    for _ in 0..rng.random_range(1..=4) {
        let at = rng.random_range(0..=b.len());
        match rng.random_range(0..5) {
            0 if at < b.len() => b[at] = rng.random_range(0..=255u8),
            1 if at < b.len() => {
                let end = (at + rng.random_range(1..16)).min(b.len());
                b.drain(at..end);
            }
            2 if at < b.len() => {
                let end = (at + rng.random_range(1..32)).min(b.len());
                let piece: Vec<u8> = b[at..end].to_vec();
                let times = rng.random_range(1..50);
                for _ in 0..times {
                    b.splice(at..at, piece.iter().copied());
                }
            }
            3 => {
                let t = TOKENS[rng.random_range(0..TOKENS.len())];
                b.splice(at..at, t.bytes());
            }
            _ => {
                let o = other.as_bytes();
                let from = rng.random_range(0..o.len());
                let end = (from + rng.random_range(1..64)).min(o.len());
                b.splice(at..at, o[from..end].iter().copied());
            }
        }
    }
    String::from_utf8_lossy(&b).into_owned()
}

/// Solves one small level of a valid case (the pipeline behind the reader).
struct SmallSolve;

impl InDimension for SmallSolve {
    type Output = anisph::Result<()>;
    fn run<const D: usize>(self, setup: Setup<D>) -> Self::Output {
        let n = if D == 3 { 4 } else { 8 };
        run_level(&setup, n).map(|_| ())
    }
}

fn case_target(text: &str, solve: bool) {
    if let Ok(case) = Case::from_toml(text, "fuzz.toml") {
        if solve && case.points.is_none() {
            let _ = case.in_dimension(SmallSolve);
        }
    }
}

fn formula_target(text: &str) {
    if let Ok(e) = Expr::parse(text) {
        for p in [[0.3, 0.7, 0.1], [0.0, 0.0, 0.0], [1e300, -1e-300, 2.0]] {
            let _ = e.eval(&p);
        }
        let d = e.derivative(0);
        let _ = d.derivative(1).eval(&[0.5, 0.5, 0.5]);
        let _ = e.to_string();
    }
}

fn points_target(text: &str) {
    let _ = read_points_str::<2>(text, "fuzz.csv", 1.3);
    let _ = read_points_str::<3>(text, "fuzz.csv", 1.3);
}

fn geometry_target(kind: &str, bytes: &[u8]) {
    use anisph::domain::files::{polygon_from_csv, polygon_from_geojson, surface_from_stl};
    let name = std::path::Path::new("fuzz");
    let text = String::from_utf8_lossy(bytes);
    let polygon = match kind {
        "geojson" => polygon_from_geojson(&text, name).ok(),
        "polygon" => polygon_from_csv(&text, name).ok(),
        _ => None,
    };
    if let Some(p) = polygon {
        let _ = p.distance([0.5, 0.5]);
        // a spacing from the size, as a domain's is (50 cells along the longest side)
        let (lo, hi) = p.bounds();
        let dx = (hi[0] - lo[0]).max(hi[1] - lo[1]) / 50.0;
        if dx.is_finite() && dx > 0.0 {
            let _ = p.samples(dx);
        }
    }
    if kind == "stl" {
        if let Ok(s) = surface_from_stl(bytes, name) {
            let _ = s.distance([0.5, 0.5, 0.5]);
        }
    }
}

/// The ASCII seed re-written in appended raw binary (uncompressed and zlib-compressed) and
/// base64 compressed.
fn binary_vtu_seeds(ascii: &str) -> Vec<Vec<u8>> {
    use anisph::io::fields::PointData;
    use anisph::io::vtk::{to_vtu, Encoding, Vtu, VtuFormat};
    let vtu = Vtu::parse(ascii.as_bytes(), "seed.vtu").expect("the seed is valid");
    let p = vtu.points().expect("the seed is valid");
    let points: Vec<[f64; 2]> = p.chunks(3).map(|c| [c[0], c[1]]).collect();
    let mut d = PointData::new(&points);
    for name in ["volume", "kind"] {
        let a = vtu.point_data(name).expect("in the seed").expect("valid");
        match a.integer {
            true => d.integer(name, a.values.iter().map(|&v| v as i64)),
            false => d.scalar(name, a.values),
        };
    }
    [
        (Encoding::Binary, false),
        (Encoding::Binary, true),
        (Encoding::Base64, true),
    ]
    .map(|(encoding, compress)| {
        to_vtu(
            &d,
            VtuFormat {
                encoding,
                compress,
                float32: false,
            },
        )
    })
    .to_vec()
}

/// `seed` with a few bytes changed, and now and then cut short (a binary file's mutations).
fn flip_bytes(rng: &mut impl Rng, seed: &[u8]) -> Vec<u8> {
    let mut b = seed.to_vec();
    for _ in 0..rng.random_range(1..8) {
        let i = rng.random_range(0..b.len());
        b[i] = rng.random();
    }
    if rng.random_bool(0.1) {
        b.truncate(rng.random_range(0..b.len()));
    }
    b
}

fn vtu_target(bytes: &[u8]) {
    if let Ok(csv) = vtu_points_as_csv(bytes, "fuzz.vtu", 2) {
        let _ = read_points_str::<2>(&csv, "fuzz.vtu", 1.3);
    }
}

/// Runs `executions` mutated inputs; returns the ones that panicked.
fn fuzz(executions: usize, seed: u64) -> Vec<(String, String)> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let (csv, vtu) = (csv_seed(), vtu_seed());
    let binary_vtus = binary_vtu_seeds(&vtu);
    let mut crashes = Vec::new();
    let quiet = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    for k in 0..executions {
        if k % 5 == 4 {
            let (kind, bytes) = match (k / 5) % 7 {
                4..=6 => {
                    let seed = &binary_vtus[(k / 5) % 7 - 4];
                    let bytes = flip_bytes(&mut rng, seed);
                    if catch_unwind(AssertUnwindSafe(|| vtu_target(&bytes))).is_err() {
                        let shown = String::from_utf8_lossy(&bytes[..bytes.len().min(2000)]);
                        crashes.push(("binary vtu".to_string(), shown.into_owned()));
                    }
                    continue;
                }
                0 => (
                    "geojson",
                    mutate(&mut rng, GEOJSON, POLYGON_CSV).into_bytes(),
                ),
                1 => (
                    "polygon",
                    mutate(&mut rng, POLYGON_CSV, POLYGON_CSV).into_bytes(),
                ),
                2 => ("stl", mutate(&mut rng, STL_ASCII, STL_ASCII).into_bytes()),
                _ => ("stl", flip_bytes(&mut rng, STL_BINARY)),
            };
            if catch_unwind(AssertUnwindSafe(|| geometry_target(kind, &bytes))).is_err() {
                let shown = String::from_utf8_lossy(&bytes[..bytes.len().min(2000)]).into_owned();
                crashes.push((kind.to_string(), shown));
            }
            continue;
        }
        let (target, input): (&str, String) = match k % 5 {
            0 => {
                let s = CASES[rng.random_range(0..CASES.len())];
                let o = CASES[rng.random_range(0..CASES.len())];
                ("case", mutate(&mut rng, s, o))
            }
            1 => {
                let s = FORMULAS[rng.random_range(0..FORMULAS.len())];
                let o = FORMULAS[rng.random_range(0..FORMULAS.len())];
                ("formula", mutate(&mut rng, s, o))
            }
            2 => ("csv", mutate(&mut rng, &csv, &csv)),
            _ => ("vtu", mutate(&mut rng, &vtu, &csv)),
        };
        let solve = k % 400 == 0;
        let ran = catch_unwind(AssertUnwindSafe(|| match target {
            "case" => case_target(&input, solve),
            "formula" => formula_target(&input),
            "csv" => points_target(&input),
            _ => vtu_target(input.as_bytes()),
        }));
        if ran.is_err() {
            crashes.push((target.to_string(), input));
        }
    }
    std::panic::set_hook(quiet);
    crashes
}

fn env(name: &str, default: u64) -> u64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

#[test]
fn mutated_inputs_give_errors_never_panics() {
    let executions = env("ANISPH_FUZZ_EXECUTIONS", 100_000) as usize;
    let seed = env("ANISPH_FUZZ_SEED", 1);
    let t = std::time::Instant::now();
    let crashes = fuzz(executions, seed);
    eprintln!(
        "fuzz: {executions} executions (seed {seed}) in {:.1} s, {} crashes",
        t.elapsed().as_secs_f64(),
        crashes.len()
    );
    for (target, input) in crashes.iter().take(5) {
        eprintln!("--- {target} input that panicked:\n{input:?}");
    }
    assert!(crashes.is_empty(), "{} inputs panicked", crashes.len());
}

// ---- properties: what must hold for any input of a family ------------------------------

use anisph::cloud::{lattice, order::random_order, Distribution};
use anisph::geometry::Aabb;
use anisph::linalg::SolverKind;
use anisph::operators::GradientKind;
use anisph::problem::Problem;
use anisph::scheme::SchemeKind;
use proptest::prelude::*;

const N_TENSOR: [[&str; 2]; 2] = [["13/16", "3*sqrt(3)/16"], ["3*sqrt(3)/16", "7/16"]];

fn lv_tensor(problem: Problem<2>) -> Setup<2> {
    Setup {
        scheme: SchemeKind::LvTensor,
        gradient: GradientKind::Quadratic,
        solver: SolverKind::Direct,
        ..Setup::new(problem)
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(6))]

    /// The particles' numbering does not change the answer: a cloud and any permutation of it
    /// give the same p at every particle (to the rounding of a differently ordered LU).
    #[test]
    fn a_permuted_cloud_gives_the_same_pressure_per_particle(jitter_seed in 0u64..1000, order_seed in 0u64..1000) {
        let dist = Distribution::Jitter { amplitude: 0.3, seed: jitter_seed };
        let cloud = lattice(&Aabb::<2>::unit(), 12, 1.3, dist).unwrap();
        let problem = Problem::<2>::manufactured("sin(pi*x)*cosh(y) + x*y^2", &N_TENSOR).unwrap();
        let solve = |c: anisph::cloud::ParticleCloud<2>| {
            let setup = Setup { cloud: Some(std::sync::Arc::new(c)), ..lv_tensor(problem.clone()) };
            run_level(&setup, 12).unwrap().1.pressure
        };
        let order = random_order(cloud.len(), order_seed);
        let p = solve(cloud.clone());
        let q = solve(cloud.permuted(&order));
        let scale = p.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        for (k, &i) in order.iter().enumerate() {
            prop_assert!((q[k] - p[i as usize]).abs() <= 1e-10 * scale, "particle {i}: {} vs {}", q[k], p[i as usize]);
        }
    }

    /// The units do not change the answer: lengths times L and M times s give the same
    /// relative errors (the schemes scale with h, the system with s / L²).
    #[test]
    fn scaled_units_give_the_same_relative_errors(k in -3i32..=3, m in -4i32..=4) {
        let (l, s) = (10f64.powi(k), 10f64.powi(m));
        let run = |l: f64, s: f64| {
            let exact = format!("sin(pi*x/{l:e})*cosh(y/{l:e}) + (x/{l:e})*(y/{l:e})^2");
            let t: Vec<Vec<String>> = N_TENSOR.iter().map(|r| r.iter().map(|e| format!("({e})*{s:e}")).collect()).collect();
            let tensor = [[t[0][0].as_str(), t[0][1].as_str()], [t[1][0].as_str(), t[1][1].as_str()]];
            let problem = Problem::<2>::manufactured(&exact, &tensor).unwrap();
            let setup = Setup { domain: Aabb::new([0.0; 2], [l; 2]).unwrap(), ..lv_tensor(problem) };
            let level = run_level(&setup, 16).unwrap().0;
            (level.err_p, level.err_u)
        };
        let (base, scaled) = (run(1.0, 1.0), run(l, s));
        prop_assert!((base.0 - scaled.0).abs() <= 1e-6 * base.0, "e_p {} vs {}", base.0, scaled.0);
        prop_assert!((base.1 - scaled.1).abs() <= 1e-6 * base.1, "e_u {} vs {}", base.1, scaled.1);
    }
}

/// Random formulas from the grammar (variables, constants, + - * /, powers, functions).
fn formula() -> impl Strategy<Value = String> {
    let leaf = prop_oneof![
        Just("x".to_string()),
        Just("y".to_string()),
        (0.1f64..3.0).prop_map(|c| format!("{c:.3}")),
    ];
    leaf.prop_recursive(4, 24, 2, |inner| {
        prop_oneof![
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("({a}) + ({b})")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("({a}) - ({b})")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("({a}) * ({b})")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("({a}) / (2 + ({b})^2)")),
            (inner.clone(), 1u32..4).prop_map(|(a, n)| format!("({a})^{n}")),
            (
                inner.clone(),
                prop::sample::select(vec!["sin", "cos", "exp", "tanh", "cosh"])
            )
                .prop_map(|(a, f)| format!("{f}(({a})/4)")),
            inner.prop_map(|a| format!("sqrt(1 + ({a})^2)")),
        ]
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Every symbolic derivative agrees with a central finite difference.
    #[test]
    fn derivatives_agree_with_finite_differences(src in formula(), x in -1.0f64..1.0, y in -1.0f64..1.0) {
        let e = Expr::parse(&src).unwrap();
        for k in 0..2 {
            let d = e.derivative(k).eval(&[x, y]);
            let h = 1e-5;
            let mut a = [x, y];
            let mut b = [x, y];
            a[k] += h;
            b[k] -= h;
            let fd = (e.eval(&a) - e.eval(&b)) / (2.0 * h);
            if d.is_finite() && fd.is_finite() && d.abs() < 1e6 {
                prop_assert!((d - fd).abs() <= 1e-5 * (1.0 + d.abs()), "{src}: d/dx{k} = {d}, finite difference {fd}");
            }
        }
    }
}
