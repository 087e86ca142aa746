//! The deck's convergence study (docs/method.md §10): unit square, all-Dirichlet,
//! $p = \sin(\pi x)\cosh(y) + xy^2$, tensors D = diag(1, 1/4) and
//! N = R(30°) D R(30°)ᵀ, uniform / weakly (jitter ε = 0.1) / highly (jitter ε = 0.3)
//! distorted particles.
//!
//! The deck does not state its distortion model, amplitudes, κ or norm: the values here are
//! reproduction set-up chosen here (docs/method.md §10), and the study prints them.

use super::Setup;
use crate::cloud::Distribution;
use crate::error::Result;
use crate::kernel::KernelKind;
use crate::linalg::SolverKind;
use crate::problem::Problem;
use crate::scheme::SchemeKind;

/// The exact solution of the deck study.
pub const EXACT: &str = "sin(pi*x)*cosh(y) + x*y^2";

/// One row of the deck's table ("Full scheme", Dirichlet problem).
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct DeckRow {
    /// `D` or `N`.
    pub tensor: &'static str,
    /// `uniform`, `weakly distorted` or `highly distorted`.
    pub distribution: &'static str,
    /// $C_p$.
    pub c_p: f64,
    /// $\alpha_p$.
    pub alpha_p: f64,
    /// $C_u$.
    pub c_u: f64,
    /// $\alpha_u$.
    pub alpha_u: f64,
}

/// The deck's table, as printed on its "Results — For Full Scheme" slide.
pub const DECK_TABLE: [DeckRow; 6] = [
    DeckRow {
        tensor: "D",
        distribution: "uniform",
        c_p: 0.348,
        alpha_p: 1.991,
        c_u: 0.325,
        alpha_u: 1.891,
    },
    DeckRow {
        tensor: "D",
        distribution: "weakly distorted",
        c_p: 0.231,
        alpha_p: 1.923,
        c_u: 0.247,
        alpha_u: 1.873,
    },
    DeckRow {
        tensor: "D",
        distribution: "highly distorted",
        c_p: 0.257,
        alpha_p: 1.732,
        c_u: 0.257,
        alpha_u: 1.638,
    },
    DeckRow {
        tensor: "N",
        distribution: "uniform",
        c_p: 0.391,
        alpha_p: 1.990,
        c_u: 0.301,
        alpha_u: 1.872,
    },
    DeckRow {
        tensor: "N",
        distribution: "weakly distorted",
        c_p: 0.272,
        alpha_p: 1.919,
        c_u: 0.216,
        alpha_u: 1.803,
    },
    DeckRow {
        tensor: "N",
        distribution: "highly distorted",
        c_p: 0.293,
        alpha_p: 1.727,
        c_u: 0.225,
        alpha_u: 1.612,
    },
];

/// Parameters of the deck study that the deck leaves open.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct DeckParams {
    /// $\kappa = h/\Delta x$ (default 1.3).
    pub kappa: f64,
    /// Jitter amplitude of "weakly distorted" (default 0.1).
    pub weak: f64,
    /// Jitter amplitude of "highly distorted" (default 0.3).
    pub high: f64,
    /// Seed of the jitter (default 7).
    pub seed: u64,
    /// Scheme (default `lukyanov-vuik`).
    pub scheme: SchemeKind,
    /// Kernel (default cubic spline).
    pub kernel: KernelKind,
    /// Gradient of the velocity and the deviatoric part (default corrected).
    pub gradient: crate::operators::GradientKind,
    /// Linear solver (default `auto`).
    #[serde(skip)]
    pub solver: SolverKind,
}

impl Default for DeckParams {
    fn default() -> Self {
        Self {
            kappa: 1.3,
            weak: 0.1,
            high: 0.3,
            seed: 7,
            scheme: SchemeKind::LukyanovVuik,
            kernel: KernelKind::CubicSpline,
            gradient: Default::default(),
            solver: SolverKind::default(),
        }
    }
}

/// The deck tensors as formula strings: D = diag(1, 1/4), N = R(30°) D R(30°)ᵀ.
pub fn tensor(name: &str) -> [[&'static str; 2]; 2] {
    match name {
        "D" => [["1", "0"], ["0", "1/4"]],
        _ => [["13/16", "3*sqrt(3)/16"], ["3*sqrt(3)/16", "7/16"]],
    }
}

/// The six set-ups of the deck table, in its order, each with its reference row.
///
/// # Errors
/// Only if the built-in formulas failed to parse (a bug).
pub fn setups(params: &DeckParams) -> Result<Vec<(DeckRow, Setup<2>)>> {
    DECK_TABLE
        .iter()
        .map(|row| {
            let distribution = match row.distribution {
                "uniform" => Distribution::Uniform,
                "weakly distorted" => Distribution::Jitter {
                    amplitude: params.weak,
                    seed: params.seed,
                },
                _ => Distribution::Jitter {
                    amplitude: params.high,
                    seed: params.seed,
                },
            };
            let problem = Problem::manufactured(EXACT, &tensor(row.tensor))?;
            Ok((
                *row,
                Setup {
                    distribution,
                    kappa: params.kappa,
                    kernel: params.kernel,
                    scheme: params.scheme,
                    solver: params.solver,
                    gradient: params.gradient,
                    ..Setup::new(problem)
                },
            ))
        })
        .collect()
}

/// The exact solution of the 3D deck study.
pub const EXACT_3D: &str = "sin(pi*x)*cosh(y) + x*y^2 + z^2";

/// The rotation of the 3D N tensor: $R = R_z(30°)\,R_x(30°)$ (two axes) (anisph's choice).
fn rotation_3d() -> [[f64; 3]; 3] {
    let (s, c) = 30f64.to_radians().sin_cos();
    let rz = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]];
    let rx = [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]];
    std::array::from_fn(|i| std::array::from_fn(|j| (0..3).map(|k| rz[i][k] * rx[k][j]).sum()))
}

/// The 3D deck tensors: D = diag(1, 1/2, 1/4), N = R D Rᵀ with $R = R_z(30°)R_x(30°)$.
pub fn tensor_3d(name: &str) -> [[f64; 3]; 3] {
    let d = [1.0, 0.5, 0.25];
    match name {
        "D" => std::array::from_fn(|i| std::array::from_fn(|j| if i == j { d[i] } else { 0.0 })),
        _ => {
            let r = rotation_3d();
            std::array::from_fn(|i| {
                std::array::from_fn(|j| (0..3).map(|k| r[i][k] * d[k] * r[j][k]).sum())
            })
        }
    }
}

/// The deck's six rows on the unit cube (`study deck --dim 3`): tensors D and N of
/// [`tensor_3d`], uniform / weakly / highly distorted, $p$ = [`EXACT_3D`]. The deck has no 3D
/// table, so the rows carry labels only.
///
/// # Errors
/// Only if the built-in formulas failed to parse (a bug).
pub fn setups_3d(params: &DeckParams) -> Result<Vec<(&'static str, &'static str, Setup<3>)>> {
    let mut out = Vec::new();
    for t in ["D", "N"] {
        let m = tensor_3d(t);
        let text: Vec<Vec<String>> = m
            .iter()
            .map(|r| r.iter().map(|v| format!("{v:.17e}")).collect())
            .collect();
        let entries: [[&str; 3]; 3] =
            std::array::from_fn(|i| std::array::from_fn(|j| text[i][j].as_str()));
        for (label, distribution) in [
            ("uniform", Distribution::Uniform),
            (
                "weakly distorted",
                Distribution::Jitter {
                    amplitude: params.weak,
                    seed: params.seed,
                },
            ),
            (
                "highly distorted",
                Distribution::Jitter {
                    amplitude: params.high,
                    seed: params.seed,
                },
            ),
        ] {
            let problem = Problem::manufactured(EXACT_3D, &entries)?;
            out.push((
                t,
                label,
                Setup {
                    distribution,
                    kappa: params.kappa,
                    kernel: params.kernel,
                    scheme: params.scheme,
                    gradient: params.gradient,
                    solver: params.solver,
                    ..Setup::new(problem)
                },
            ));
        }
    }
    Ok(out)
}
