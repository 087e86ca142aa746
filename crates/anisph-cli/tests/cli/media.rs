//! Media from data: tensor grids (`.npy`, `.vti`) written by `anisph grid` and read by a case.

use super::*;

/// A NumPy `.npy` (version 1.0, little-endian `f8`, C order) of `shape` holding `values`.
fn npy(shape: &[usize], values: &[f64]) -> Vec<u8> {
    let dims: Vec<String> = shape.iter().map(ToString::to_string).collect();
    let tuple = match dims.len() {
        1 => format!("({},)", dims[0]),
        _ => format!("({})", dims.join(", ")),
    };
    let mut header = format!("{{'descr': '<f8', 'fortran_order': False, 'shape': {tuple}, }}");
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    for v in values {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out
}

/// A 2D case on the unit square, `n = 41` (no particle on a quarter line), with `tensor`.
fn medium_case(tensor: &str) -> String {
    format!(
        r#"dimension = 2
[domain]
min = [0.0, 0.0]
max = [1.0, 1.0]
[particles]
n = 41
[problem]
source = "1"
dirichlet = "x*y"
tensor = {tensor}
[scheme]
name = "lv-tensor"
gradient = "quadratic"
"#
    )
}

/// The largest |a_i - b_i|.
fn max_difference(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .fold(0.0_f64, |m, (x, y)| m.max((x - y).abs()))
}

/// `anisph solve CASE --no-monotone --out OUT`, which must succeed; its standard output.
fn solve_into(case: &str, out: &str) -> String {
    let run = anisph(&["solve", case, "--no-monotone", "--out", out]);
    assert_ok(&run);
    String::from_utf8_lossy(&run.stdout).into_owned()
}

/// The pressure column of a solve's CSV.
fn pressure(csv: &std::path::Path) -> Vec<f64> {
    xyp(&std::fs::read_to_string(csv).unwrap())
        .iter()
        .map(|r| r[2])
        .collect()
}

#[test]
fn a_grid_written_from_a_formula_solves_as_the_formula_and_npy_equals_vti() {
    let d = scratch("grid-formula");
    // rotated anisotropy (ratio ~9) times a factor constant on each of 4 x 4 cells
    let f = "(1 + 9*step(x - 0.5) + 3*step(y - 0.25) + 20*step(x - 0.75)*step(y - 0.5))";
    let formula = medium_case(&format!(
        "[[\"{f}*0.9\", \"{f}*0.3\"], [\"{f}*0.3\", \"{f}*0.2\"]]"
    ));
    std::fs::write(d.join("formula.toml"), &formula).unwrap();
    let case = |name: &str| d.join(name).to_str().unwrap().to_string();
    for grid in ["perm.npy", "perm.vti"] {
        let out = anisph(&[
            "grid",
            &case("formula.toml"),
            "--cells",
            "4",
            "--out",
            &case(grid),
        ]);
        assert_ok(&out);
        let name = grid.replace('.', "_");
        std::fs::write(
            d.join(format!("{name}.toml")),
            medium_case(&format!("{{ grid = \"{grid}\" }}")),
        )
        .unwrap();
    }
    for name in ["formula", "perm_npy", "perm_vti"] {
        let text = solve_into(&case(&format!("{name}.toml")), &case("out"));
        if name == "perm_npy" {
            assert!(
                text.contains("4 x 4 cells, symmetric, cell values"),
                "{text}"
            );
            assert!(
                text.contains("medium at the particles: log10(tr M/D)"),
                "{text}"
            );
        }
    }
    let p = |name: &str| pressure(&d.join("out").join(format!("{name}.csv")));
    let (formula, npy, vti) = (p("formula"), p("perm_npy"), p("perm_vti"));
    let scale = formula.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
    let diff = max_difference(&formula, &npy);
    assert!(
        diff <= 1e-12 * scale,
        "grid against formula: {diff:e} of {scale:e}"
    );
    assert_eq!(npy, vti, "the .npy and the .vti of the same data");
    // the field really varies: a constant tensor would give another answer
    let constant = medium_case("[[\"0.9\", \"0.3\"], [\"0.3\", \"0.2\"]]");
    std::fs::write(d.join("constant.toml"), constant).unwrap();
    solve_into(&case("constant.toml"), &case("out"));
    let c = p("constant");
    assert!(c
        .iter()
        .zip(&npy)
        .any(|(x, y)| (x - y).abs() > 1e-3 * scale));
}

/// A 4 x 4 grid of diagonal cells (k, k/10) with an orientation grid turning the left half
/// by 30° and the right half by -45° solves as the formula of the same turned tensors (to
/// 1e-12), and the summary says so; without the orientation the answer differs.
#[test]
fn an_orientation_grid_turns_each_cell_as_the_formula_does() {
    let d = scratch("grid-orientation");
    let angle = |ix: usize| if ix < 2 { 30.0f64 } else { -45.0 };
    let factor = |ix: usize, iy: usize| 1.0 + 9.0 * f64::from(ix >= 2) + 3.0 * f64::from(iy >= 1);
    let (mut perm, mut turn) = (Vec::new(), Vec::new());
    // a .npy's axes are x, y (C order: y fastest), then the values of a cell
    for ix in 0..4 {
        for iy in 0..4 {
            perm.extend([factor(ix, iy), 0.1 * factor(ix, iy)]);
            turn.push(angle(ix));
        }
    }
    std::fs::write(d.join("k.npy"), npy(&[4, 4, 2], &perm)).unwrap();
    std::fs::write(d.join("turn.npy"), npy(&[4, 4], &turn)).unwrap();
    // the turned tensor R diag(1, 0.1) R^T of each half, entry by entry
    let entry = |theta: f64, (r, c): (usize, usize)| {
        let (s, co) = theta.to_radians().sin_cos();
        let (e, l) = ([co, s], [-s, co]);
        e[r] * e[c] + 0.1 * l[r] * l[c]
    };
    let f = "(1 + 9*step(x - 0.5) + 3*step(y - 0.25))";
    let m = |rc: (usize, usize)| {
        let (a, b) = (entry(30.0, rc), entry(-45.0, rc));
        format!("{f}*({a:.17e} + ({:.17e})*step(x - 0.5))", b - a)
    };
    let cases = [
        (
            "formula",
            format!(
                "[[\"{}\", \"{}\"], [\"{}\", \"{}\"]]",
                m((0, 0)),
                m((0, 1)),
                m((1, 0)),
                m((1, 1))
            ),
        ),
        (
            "oriented",
            "{ grid = \"k.npy\", orientation = \"turn.npy\" }".to_string(),
        ),
        ("unturned", "{ grid = \"k.npy\" }".to_string()),
    ];
    let case = |name: &str| d.join(name).to_str().unwrap().to_string();
    for (name, tensor) in &cases {
        std::fs::write(d.join(format!("{name}.toml")), medium_case(tensor)).unwrap();
        let text = solve_into(&case(&format!("{name}.toml")), &case("out"));
        if *name == "oriented" {
            assert!(
                text.contains("diagonal, cell values, oriented per cell"),
                "{text}"
            );
        }
    }
    let p = |name: &str| pressure(&d.join("out").join(format!("{name}.csv")));
    let (formula, oriented, unturned) = (p("formula"), p("oriented"), p("unturned"));
    let scale = formula.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
    assert!(
        max_difference(&formula, &oriented) <= 1e-12 * scale,
        "oriented grid against formula: {:e} of {scale:e}",
        max_difference(&formula, &oriented)
    );
    assert!(
        max_difference(&unturned, &oriented) > 1e-3 * scale,
        "the orientation turns the cells"
    );
}

/// The same in 3D with dips and azimuths: a 2 x 2 x 2 grid of diagonal cells (k, k, k/10)
/// dipping 30° towards azimuth 60° for x < 1/2 and 10° towards 200° beyond solves as the
/// formula of the turned tensors R diag R^T (R = [strike | down-dip | normal]) to 1e-12.
#[test]
fn a_dip_and_azimuth_grid_turns_each_3d_cell_as_the_formula_does() {
    let d = scratch("grid-dip-azimuth");
    let bedding = |ix: usize| {
        if ix == 0 {
            (30.0f64, 60.0f64)
        } else {
            (10.0, 200.0)
        }
    };
    let (mut perm, mut turn) = (Vec::new(), Vec::new());
    for ix in 0..2 {
        for _iy in 0..2 {
            for _iz in 0..2 {
                perm.extend([1.0, 1.0, 0.1]);
                let (dip, azimuth) = bedding(ix);
                turn.extend([dip, azimuth]);
            }
        }
    }
    std::fs::write(d.join("k.npy"), npy(&[2, 2, 2, 3], &perm)).unwrap();
    std::fs::write(d.join("bedding.npy"), npy(&[2, 2, 2, 2], &turn)).unwrap();
    let entry = |(dip, azimuth): (f64, f64), (r, c): (usize, usize)| {
        let (sd, cd) = dip.to_radians().sin_cos();
        let (sa, ca) = azimuth.to_radians().sin_cos();
        let axes = [
            [ca, -sa, 0.0],
            [sa * cd, ca * cd, -sd],
            [sa * sd, ca * sd, cd],
        ];
        let k = [1.0, 1.0, 0.1];
        (0..3).map(|a| axes[a][r] * k[a] * axes[a][c]).sum::<f64>()
    };
    let m = |rc: (usize, usize)| {
        let (a, b) = (entry(bedding(0), rc), entry(bedding(1), rc));
        format!("\"{a:.17e} + ({:.17e})*step(x - 0.5)\"", b - a)
    };
    let rows: Vec<String> = (0..3)
        .map(|r| {
            format!(
                "[{}]",
                (0..3).map(|c| m((r, c))).collect::<Vec<_>>().join(", ")
            )
        })
        .collect();
    let case = |tensor: &str| {
        format!(
            "dimension = 3\n[domain]\nmin = [0.0, 0.0, 0.0]\nmax = [1.0, 1.0, 1.0]\n[particles]\nn = 13\n[problem]\nsource = \"1\"\ndirichlet = \"x*y + z\"\ntensor = {tensor}\n[scheme]\nname = \"lv-tensor\"\ngradient = \"quadratic\"\n"
        )
    };
    let path = |name: &str| d.join(name).to_str().unwrap().to_string();
    for (name, tensor) in [
        ("formula", format!("[{}]", rows.join(", "))),
        (
            "oriented",
            "{ grid = \"k.npy\", orientation = \"bedding.npy\" }".to_string(),
        ),
    ] {
        std::fs::write(d.join(format!("{name}.toml")), case(&tensor)).unwrap();
        solve_into(&path(&format!("{name}.toml")), &path("out"));
    }
    let p = |name: &str| pressure(&d.join("out").join(format!("{name}.csv")));
    let (formula, oriented) = (p("formula"), p("oriented"));
    let scale = formula.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
    let diff = max_difference(&formula, &oriented);
    assert!(
        diff <= 1e-12 * scale,
        "oriented 3D grid against formula: {diff:e} of {scale:e}"
    );
}

#[test]
fn bad_grid_data_is_refused_naming_the_file_and_the_cell() {
    let grid = |name: &str, file: &str, bytes: &[u8]| {
        std::fs::write(scratch(name).join(file), bytes).unwrap();
    };
    // cell [i, j] at C-order index 2 i + j
    let scalar = |v: &[f64]| npy(&[2, 2], v);
    grid("grid-shape", "k.npy", &npy(&[2, 2, 5], &[1.0; 20]));
    grid("grid-nan", "k.npy", &scalar(&[1.0, 1.0, f64::NAN, 1.0]));
    grid("grid-negative", "k.npy", &scalar(&[1.0, -2.0, 1.0, 1.0]));
    grid("grid-zero", "k.npy", &scalar(&[1.0, 1.0, 1.0, 0.0]));
    grid("grid-short", "k.npy", &scalar(&[1.0; 4]));
    grid("grid-format", "k.txt", b"1 2 3 4");
    grid("grid-missing", "other.npy", &scalar(&[1.0; 4]));
    grid("grid-array", "k.npy", &scalar(&[1.0; 4]));
    let case = |tensor: &str| medium_case(tensor);
    let cases: Vec<BadInput> = vec![
        ("grid-shape", case("{ grid = \"k.npy\" }"), None, vec![], 2,
         vec!["k.npy", "5 values per cell", "1 (scalar), 2 (diagonal), 3 (symmetric) or 4 (full)"]),
        ("grid-nan", case("{ grid = \"k.npy\" }"), None, vec![], 2,
         vec!["k.npy: cell [1, 0]: value 0 is NaN"]),
        ("grid-negative", case("{ grid = \"k.npy\" }"), None, vec![], 2,
         vec!["k.npy: cell [0, 1]", "not positive definite"]),
        ("grid-zero", case("{ grid = \"k.npy\" }"), None, vec![], 2,
         vec!["k.npy: cell [1, 1]", "not positive definite"]),
        ("grid-short", case("{ grid = \"k.npy\", min = [0.0, 0.0], max = [1.0, 0.5] }"), None, vec![], 2,
         vec!["k.npy: the grid spans y in [0, 0.5], the domain [0, 1]: the grid must cover the domain"]),
        ("grid-format", case("{ grid = \"k.txt\" }"), None, vec![], 2,
         vec!["k.txt: a grid is read from .npy or .vti"]),
        ("grid-missing", case("{ grid = \"k.npy\" }"), None, vec![], 2, vec!["k.npy"]),
        ("grid-array", case("{ grid = \"k.npy\", array = \"perm\" }"), None, vec![], 2,
         vec!["k.npy: `array` names a .vti cell array"]),
        ("grid-sample", case("{ grid = \"k.npy\", sample = \"cubic\" }"), None, vec![], 2,
         vec!["sample", "cubic"]),
        ("grid-orient-scalar", case("{ grid = \"k.npy\", orientation = \"k.npy\" }"), None, vec![], 2,
         vec!["problem.tensor.orientation", "a scalar permeability is the same in every direction"]),
        ("grid-orient-angle", case("{ grid = \"kd.npy\", orientation = \"o.npy\", angle = 30 }"), None, vec![], 2,
         vec!["give one of them"]),
        ("grid-orient-cells", case("{ grid = \"kd.npy\", orientation = \"o3.npy\" }"), None, vec![], 2,
         vec!["o3.npy: [3, 2] cells, the tensor grid", "kd.npy has [2, 2]"]),
        ("grid-orient-values", case("{ grid = \"kd.npy\", orientation = \"kd.npy\" }"), None, vec![], 2,
         vec!["kd.npy: 2 values per cell: a 2D orientation holds 1 (the angle in degrees)"]),
        ("grid-orient-nan", case("{ grid = \"kd.npy\", orientation = \"o.npy\" }"), None, vec![], 2,
         vec!["o.npy: cell [0, 1]", "NaN"]),
    ];
    for name in [
        "grid-orient-scalar",
        "grid-orient-angle",
        "grid-orient-cells",
        "grid-orient-values",
        "grid-orient-nan",
    ] {
        grid(name, "k.npy", &scalar(&[1.0; 4]));
        grid(
            name,
            "kd.npy",
            &npy(&[2, 2, 2], &[1.0, 0.5, 1.0, 0.5, 1.0, 0.5, 1.0, 0.5]),
        );
        grid(name, "o3.npy", &npy(&[3, 2], &[0.0; 6]));
        grid(name, "o.npy", &scalar(&[0.0, f64::NAN, 10.0, 20.0]));
    }
    assert_refused(cases);
    // a .vti over a smaller box than the domain
    let d = scratch("grid-vti-small");
    let small = medium_case("[[\"1\", \"0\"], [\"0\", \"1\"]]")
        .replace("max = [1.0, 1.0]", "max = [0.5, 1.0]");
    std::fs::write(d.join("small.toml"), small).unwrap();
    let out = anisph(&[
        "grid",
        d.join("small.toml").to_str().unwrap(),
        "--cells",
        "2,4",
        "--out",
        d.join("k.vti").to_str().unwrap(),
    ]);
    assert_ok(&out);
    let (code, err) = solve_case("grid-vti-small", &case("{ grid = \"k.vti\" }"), None, &[]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("k.vti: the grid spans x in [0, 0.5], the domain [0, 1]"),
        "{err}"
    );
    // anisph grid's own bad input
    let out = anisph(&[
        "grid",
        d.join("small.toml").to_str().unwrap(),
        "--cells",
        "2,3,4",
        "--out",
        d.join("k.npy").to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--cells"));
}

#[test]
fn bad_wells_are_refused_naming_the_well() {
    let well = |w: &str| {
        medium_case("[[\"1\", \"0\"], [\"0\", \"1\"]]") + &format!("[[problem.well]]\n{w}\n")
    };
    let cases: Vec<BadInput> = vec![
        (
            "well-outside",
            well("name = \"inj\"\nat = [1.5, 0.5]\nrate = 1.0\nradius = 0.1"),
            None,
            vec![],
            2,
            vec!["problem.well `inj`", "[1.5, 0.5] lies outside the domain"],
        ),
        (
            "well-dirichlet",
            well("at = [0.02, 0.5]\nrate = 1.0\nradius = 0.1"),
            None,
            vec![],
            2,
            vec![
                "problem.well `well1`",
                "Dirichlet particle",
                "within its radius 0.1",
            ],
        ),
        (
            "well-empty",
            well("at = [0.5, 0.5]\nrate = 1.0\nradius = 0.001"),
            None,
            vec![],
            2,
            vec![
                "problem.well `well1`",
                "no interior particle within its radius 0.001",
            ],
        ),
        (
            // at a no-flow corner with a radius under two spacings, the bump lies on the
            // boundary particles: 1 % on interior ones (the equations would see 1 % of it)
            "well-on-the-boundary",
            well("at = [0.0, 0.0]\nrate = 1.0\nradius = 0.04")
                + "[boundary]\nleft = { neumann = \"0\" }\nbottom = { neumann = \"0\" }\n",
            None,
            vec![],
            2,
            vec![
                "problem.well `well1`",
                "of its spread source falls on interior particles",
                "radius of several spacings",
            ],
        ),
        (
            "well-both",
            well("at = [0.5, 0.5]\nfrom = [0.5, 0.4]\nto = [0.5, 0.6]\nrate = 1.0\nradius = 0.1"),
            None,
            vec![],
            2,
            vec!["problem.well[0]", "not both"],
        ),
        (
            "well-radius",
            well("at = [0.5, 0.5]\nrate = 1.0\nradius = 0.0"),
            None,
            vec![],
            2,
            vec!["problem.well[0].radius", "must be positive"],
        ),
        (
            "well-dimension",
            well("at = [0.5, 0.5, 0.5]\nrate = 1.0\nradius = 0.1"),
            None,
            vec![],
            2,
            vec!["problem.well[0]", "not a point of the 2D domain"],
        ),
    ];
    assert_refused(cases);
}

/// An injector and a producer of equal rates: the discrete rates balance, the injector's
/// pressure is above the producer's, and `solve` prints both.
#[test]
fn a_well_pair_reports_its_pressures() {
    let case = medium_case("{ eigenvalues = [4.0, 1.0], angle = 30.0 }").replace("source = \"1\"\ndirichlet = \"x*y\"", "source = \"0\"\ndirichlet = \"0\"")
        + "[[problem.well]]\nname = \"injector\"\nat = [0.3, 0.3]\nrate = 1.0\nradius = 0.1\n"
        + "[[problem.well]]\nname = \"producer\"\nfrom = [0.7, 0.6]\nto = [0.7, 0.8]\nrate = -1.0\nradius = 0.1\n";
    let d = scratch("well-pair");
    std::fs::write(d.join("case.toml"), case).unwrap();
    let out = anisph(&[
        "solve",
        d.join("case.toml").to_str().unwrap(),
        "--no-monotone",
        "--no-output",
    ]);
    assert_ok(&out);
    let text = String::from_utf8_lossy(&out.stdout);
    let pressure = |name: &str| -> f64 {
        let line = text
            .lines()
            .find(|l| l.contains(&format!("well {name}:")))
            .unwrap_or_else(|| panic!("{text}"));
        line.split("pressure ")
            .nth(1)
            .unwrap()
            .split_whitespace()
            .next()
            .unwrap()
            .parse()
            .unwrap()
    };
    assert!(
        pressure("injector") > 0.0 && pressure("producer") < 0.0,
        "{text}"
    );
}

/// The outflow through boundary part `name` in a solve's JSON level.
fn outflow(level: &serde_json::Value, name: &str) -> f64 {
    let parts = level["boundary_flow"].as_array().unwrap();
    let p = parts.iter().find(|p| p["name"] == name).unwrap();
    p["outflow"].as_f64().unwrap()
}

/// The quarter five-spot as shipped: the producer (a Dirichlet hole) takes what the injector
/// injects, nothing leaves through the no-flow sides, and the mass balance falls as h falls
/// over the case's three levels (measured 6.7e-2, 4.1e-2, 1.1e-2 at n = 80, 160, 320; only the
/// last resolves the medium's cells, see docs/method.md §5.3).
#[test]
fn the_five_spot_reports_its_fluxes_and_a_balance_that_falls_with_h() {
    let case = concat!(env!("CARGO_MANIFEST_DIR"), "/../../cases/five_spot_2d.toml");
    let d = scratch("five-spot");
    let mut balance = Vec::new();
    for n in [80, 160, 320] {
        let json = d.join(format!("n{n}.json"));
        let n = n.to_string();
        let out = anisph(&[
            "solve",
            case,
            "--n",
            &n,
            "--no-output",
            "--no-monotone",
            "--json",
            json.to_str().unwrap(),
        ]);
        assert_ok(&out);
        let text = String::from_utf8_lossy(&out.stdout);
        for needle in [
            "well injector: rate 1.000000e0",
            "producer",
            "balance: sources",
        ] {
            assert!(text.contains(needle), "{needle}: {text}");
        }
        let level = &read_json(&json)["level"];
        let flux = |part: &str| outflow(level, part);
        assert!(flux("sides").abs() < 1e-8, "leak {}", flux("sides"));
        assert!(
            (flux("producer") - 1.0).abs() < 0.1,
            "producer {}",
            flux("producer")
        );
        assert_eq!(level["wells"][0]["rate"].as_f64(), Some(1.0));
        balance.push(level["balance"]["relative"].as_f64().unwrap());
        // cells of 1.25 and 2.5 spacings are not resolved (gradients straddle), of 5 they are
        let one_sided = level["interfaces"]["one_sided"].as_bool().unwrap();
        assert_eq!(one_sided, n == "320", "n = {n}: {}", level["interfaces"]);
    }
    assert!(
        balance[1] < balance[0] && balance[2] < balance[1],
        "balance {balance:?}"
    );
}

/// The 3D quarter five-spot in layered cell data as shipped: the particles next to the layers
/// take one-sided gradients, nothing leaks through the no-flow faces and the producer takes
/// what the injector injects to the balance measured (1.3e-1 at n = 40; injector 4.65).
#[test]
fn the_3d_five_spot_in_layered_cell_data_solves_with_one_sided_gradients() {
    let case = concat!(env!("CARGO_MANIFEST_DIR"), "/../../cases/five_spot_3d.toml");
    let d = scratch("five-spot-3d");
    let json = d.join("n40.json");
    let out = anisph(&[
        "solve",
        case,
        "--no-output",
        "--no-monotone",
        "--json",
        json.to_str().unwrap(),
    ]);
    assert_ok(&out);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("gradients fitted on their own side"),
        "{text}"
    );
    let level = &read_json(&json)["level"];
    let flux = |part: &str| outflow(level, part);
    assert!(flux("sides").abs() < 1e-8, "leak {}", flux("sides"));
    assert!((flux("producer") - 1.0).abs() < 0.2, "{}", flux("producer"));
    let injector = level["wells"][0]["pressure"].as_f64().unwrap();
    assert!((4.0..6.0).contains(&injector), "injector {injector}");
}

/// The shipped graded case runs, says it is graded and writes graded particles (their spacing
/// varies 4:1 over the box); `--seed` moves them; the keys it cannot take are exit 2.
#[test]
fn a_graded_case_solves_on_a_graded_cloud_and_refuses_what_it_cannot_take() {
    let case = concat!(env!("CARGO_MANIFEST_DIR"), "/../../cases/graded_2d.toml");
    let d = scratch("graded");
    let mut first_rows = Vec::new();
    for (seed, dir) in [("7", "a"), ("8", "b")] {
        let out_dir = d.join(dir);
        let out = anisph(&[
            "solve",
            case,
            "--n",
            "24",
            "--no-monotone",
            "--seed",
            seed,
            "--out",
            out_dir.to_str().unwrap(),
        ]);
        assert_ok(&out);
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(
            text.contains("particles graded(spacing = 1 - 0.75*exp"),
            "{text}"
        );
        let csv = std::fs::read_to_string(out_dir.join("graded_2d.csv")).unwrap();
        let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
        let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
        let (x, y, v) = (col("x"), col("y"), col("volume"));
        // volumes of interior particles near the bump and far from it: about (1/4)^2 apart
        let (mut near, mut far) = (f64::INFINITY, 0.0f64);
        for line in csv.lines().skip(1) {
            let f: Vec<f64> = line
                .split(',')
                .map(|s| s.parse().unwrap_or(f64::NAN))
                .collect();
            let r = ((f[x] - 0.3).powi(2) + (f[y] - 0.3).powi(2)).sqrt();
            if f[x] > 0.0 && f[x] < 1.0 && f[y] > 0.0 && f[y] < 1.0 {
                if r < 0.05 {
                    near = near.min(f[v]);
                } else if r > 0.6 {
                    far = far.max(f[v]);
                }
            }
        }
        assert!(far / near > 10.0, "volumes near {near}, far {far}");
        first_rows.push(csv.lines().nth(1).unwrap().to_string());
    }
    assert_ne!(first_rows[0], first_rows[1], "--seed moves the particles");
    let text = std::fs::read_to_string(case).unwrap();
    for (change, needle) in [
        (
            text.replace("seed = 7", "distribution = \"jitter\"\namplitude = 0.1"),
            "is irregular itself",
        ),
        (
            text.replace("spacing = \"1 - 0.75", "spacing = \"0.5 - 0.75"),
            "must be positive and finite over the whole domain",
        ),
        (
            text.replace("seed = 7", "file = \"points.csv\"")
                .replace("levels = [24, 48, 96]", ""),
            "particles.spacing",
        ),
    ] {
        let path = d.join("bad.toml");
        std::fs::write(&path, change).unwrap();
        let out = anisph(&["solve", path.to_str().unwrap(), "--n", "12", "--no-output"]);
        assert_eq!(out.status.code(), Some(2), "{needle}: {out:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(needle), "{needle}: {err}");
    }
}

/// The 3D line wells on their graded cloud: the injector's pressure settles (measured 7.35 at
/// n = 30, 7.34 at n = 40, 7.36 at n = 60), and on the uniform lattice at n = 30, where each
/// well lies on the no-flow faces' particles, the solve is refused instead of giving
/// pressures 150 times too small.
#[test]
fn line_wells_on_a_graded_cloud_settle_and_an_unresolved_well_is_refused() {
    let case = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../cases/line_wells_3d.toml"
    );
    let d = scratch("line-wells");
    let mut injector = Vec::new();
    for n in ["30", "40"] {
        let json = d.join(format!("n{n}.json"));
        let out = anisph(&[
            "solve",
            case,
            "--n",
            n,
            "--no-output",
            "--no-monotone",
            "--json",
            json.to_str().unwrap(),
        ]);
        assert_ok(&out);
        let level: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        let wells = level["level"]["wells"].as_array().unwrap();
        let p = |name: &str| {
            wells.iter().find(|w| w["name"] == name).unwrap()["pressure"]
                .as_f64()
                .unwrap()
        };
        // the medium and the wells are symmetric: p(injector) = -p(producer) to the fill's noise
        assert!((p("injector") + p("producer")).abs() < 0.05 * p("injector"));
        injector.push(p("injector"));
    }
    assert!(
        (injector[0] - injector[1]).abs() < 0.05 * injector[1] && injector[1] > 7.0,
        "{injector:?}"
    );
    let text = std::fs::read_to_string(case).unwrap();
    let uniform = d.join("uniform.toml");
    std::fs::write(&uniform, text.replace("spacing = ", "# spacing = ")).unwrap();
    let out = anisph(&[
        "solve",
        uniform.to_str().unwrap(),
        "--n",
        "30",
        "--no-output",
    ]);
    assert_eq!(out.status.code(), Some(2), "{out:?}");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("problem.well `injector`") && err.contains("% of its spread source"),
        "{err}"
    );
}

/// A smooth tensor steeper than the cloud resolves (a tanh layer of width 0.003, spacing
/// 0.0125) is warned about on stderr, with -q too; one the cloud resolves (width 0.03) is not.
#[test]
fn a_steep_smooth_tensor_is_warned_about() {
    let case = |w: f64| {
        let u = format!("((y-0.1)/{w})");
        let k = format!("(5.5 + 4.5*tanh{u})");
        format!(
            "dimension = 2\n[domain]\nmin = [0.0, 0.0]\nmax = [1.0, 0.3]\n[particles]\nn = 80\n[problem]\nsource = \"0\"\ndirichlet = \"y\"\ntensor = [[\"{k}\", \"0\"], [\"0\", \"0.1*{k}\"]]\n"
        )
    };
    for (w, warned) in [(0.003, true), (0.03, false)] {
        let (code, err) = solve_case(&format!("steep_{w}"), &case(w), None, &[]);
        assert_eq!(code, 0, "{err}");
        assert_eq!(
            err.contains("warning: the tensor, a smooth formula, changes by more than 25 %"),
            warned,
            "width {w}: {err}"
        );
    }
}
