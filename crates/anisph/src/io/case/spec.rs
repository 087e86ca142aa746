//! The case file as serde reads it: one struct per TOML table, checked by `super::sections`.

use crate::kernel::KernelKind;
use crate::scheme::SchemeKind;
use serde::Deserialize;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct CaseFile {
    pub(super) dimension: usize,
    pub(super) domain: DomainSpec,
    pub(super) particles: ParticlesSpec,
    pub(super) problem: ProblemSpec,
    #[serde(default)]
    pub(super) scheme: SchemeSpec,
    #[serde(default)]
    pub(super) solver: SolverSpec,
    #[serde(default)]
    pub(super) output: OutputSpec,
    #[serde(default)]
    pub(super) boundary: BoundarySpec,
}

/// `[boundary]`: a condition per face or part name (checked against the domain's names by
/// `sections::boundary`), and the tolerance of pure Neumann data.
#[derive(Debug, Default, Deserialize)]
pub(super) struct BoundarySpec {
    pub(super) compatibility_tolerance: Option<f64>,
    #[serde(flatten)]
    pub(super) parts: std::collections::BTreeMap<String, FaceSpec>,
}

#[derive(Debug, Deserialize)]
#[serde(
    untagged,
    expecting = "\"dirichlet\", \"neumann\" (data from the exact solution), { dirichlet = \"p\" }, { neumann = \"q\" } or { robin = { alpha = a, beta = b, gamma = \"...\" } }"
)]
pub(super) enum FaceSpec {
    Word(String),
    Table(FaceTable),
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct FaceTable {
    pub(super) dirichlet: Option<String>,
    pub(super) neumann: Option<String>,
    pub(super) robin: Option<RobinSpec>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RobinSpec {
    pub(super) alpha: f64,
    pub(super) beta: f64,
    pub(super) gamma: Option<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct DomainSpec {
    pub(super) min: Option<Vec<f64>>,
    pub(super) max: Option<Vec<f64>>,
    #[serde(default)]
    pub(super) part: Vec<PartSpec>,
    #[serde(default)]
    pub(super) label: Vec<LabelSpec>,
}

/// `[[domain.part]]`: a shape and its keys (`super::domain` checks which it takes).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct PartSpec {
    pub(super) shape: String,
    pub(super) name: Option<String>,
    pub(super) operation: Option<String>,
    pub(super) min: Option<Vec<f64>>,
    pub(super) max: Option<Vec<f64>>,
    pub(super) centre: Option<Vec<f64>>,
    pub(super) radius: Option<f64>,
    pub(super) semi_axes: Option<Vec<f64>>,
    pub(super) from: Option<Vec<f64>>,
    pub(super) to: Option<Vec<f64>>,
    pub(super) point: Option<Vec<f64>>,
    pub(super) normal: Option<Vec<f64>>,
    pub(super) sdf: Option<String>,
    pub(super) vertices: Option<Vec<Vec<f64>>>,
    pub(super) file: Option<String>,
}

/// `[[domain.label]]`: boundary particles where `where` holds get `name`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct LabelSpec {
    pub(super) name: String,
    #[serde(rename = "where")]
    pub(super) condition: String,
}

#[derive(Debug, Deserialize, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub(super) enum DistributionName {
    Uniform,
    Jitter,
    Smooth,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ParticlesSpec {
    pub(super) distribution: Option<DistributionName>,
    pub(super) amplitude: Option<f64>,
    pub(super) seed: Option<u64>,
    #[serde(default = "default_kappa")]
    pub(super) kappa: f64,
    pub(super) levels: Option<Vec<usize>>,
    pub(super) n: Option<usize>,
    pub(super) file: Option<String>,
    pub(super) order: Option<crate::cloud::ParticleOrder>,
    pub(super) incomplete_support: Option<String>,
    pub(super) spacing: Option<Entry>,
}

pub(super) fn default_seed() -> u64 {
    7
}
pub(super) fn default_kappa() -> f64 {
    1.3
}

#[derive(Debug, Deserialize)]
#[serde(untagged)]
pub(super) enum Entry {
    Number(f64),
    Formula(String),
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ProblemSpec {
    pub(super) exact: Option<String>,
    pub(super) source: Option<String>,
    pub(super) dirichlet: Option<String>,
    pub(super) tensor: TensorSpec,
    #[serde(default)]
    pub(super) region: Vec<RegionSpec>,
    pub(super) random: Option<RandomSpec>,
    #[serde(default)]
    pub(super) well: Vec<WellSpec>,
}

/// `[[problem.well]]`: a point (`at`) or line (`from`, `to`) source of a rate.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct WellSpec {
    pub(super) name: Option<String>,
    pub(super) at: Option<Vec<f64>>,
    pub(super) from: Option<Vec<f64>>,
    pub(super) to: Option<Vec<f64>>,
    pub(super) rate: f64,
    pub(super) radius: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RegionSpec {
    #[serde(rename = "where")]
    pub(super) condition: String,
    pub(super) tensor: TensorSpec,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RandomSpec {
    #[serde(default)]
    pub(super) mean: f64,
    pub(super) variance: f64,
    pub(super) correlation_length: CorrelationLength,
    #[serde(default = "default_seed")]
    pub(super) seed: u64,
    #[serde(default = "default_modes")]
    pub(super) modes: usize,
}

pub(super) fn default_modes() -> usize {
    1000
}

#[derive(Debug, Deserialize)]
#[serde(untagged)]
pub(super) enum CorrelationLength {
    One(f64),
    PerAxis(Vec<f64>),
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct SchemeSpec {
    #[serde(default)]
    pub(super) name: SchemeKind,
    #[serde(default)]
    pub(super) kernel: KernelKind,
    #[serde(default)]
    pub(super) gradient: crate::operators::GradientKind,
    #[serde(default)]
    pub(super) limiter: crate::solve::Limiter,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct SolverSpec {
    #[serde(default = "default_solver")]
    pub(super) name: String,
    pub(super) preconditioner: Option<String>,
    pub(super) tolerance: Option<f64>,
    pub(super) max_iterations: Option<usize>,
    pub(super) restart: Option<usize>,
    pub(super) amg_matrix: Option<String>,
    pub(super) deviatoric: Option<String>,
}

impl Default for SolverSpec {
    fn default() -> Self {
        Self {
            name: default_solver(),
            preconditioner: None,
            tolerance: None,
            max_iterations: None,
            restart: None,
            amg_matrix: None,
            deviatoric: None,
        }
    }
}

pub(super) fn default_solver() -> String {
    "auto".into()
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct OutputSpec {
    pub(super) directory: Option<String>,
    #[serde(default)]
    pub(super) vtu: VtuSpec,
    pub(super) compress: Option<bool>,
    pub(super) float: Option<String>,
    pub(super) csv: Option<bool>,
    #[serde(default)]
    pub(super) matrix: bool,
}

/// `[output] vtu`: written or not, or the encoding.
#[derive(Debug, Deserialize)]
#[serde(
    untagged,
    expecting = "true, false, or an encoding: \"binary\", \"base64\" or \"ascii\""
)]
pub(super) enum VtuSpec {
    Written(bool),
    Encoding(String),
}

impl Default for VtuSpec {
    fn default() -> Self {
        Self::Written(true)
    }
}

#[derive(Debug, Deserialize)]
#[serde(
    untagged,
    expecting = "a DxD array of numbers or formulas, a table { eigenvalues = [...], angle = degrees } (2D) / { eigenvalues = [...], angles = [z, y, x] } (3D), \"file\" (columns of the point file), or { grid = \"perm.npy\" | \"perm.vti\", sample = \"cell\" | \"linear\", array, min, max, angle(s) or orientation, orientation_array }"
)]
pub(super) enum TensorSpec {
    Matrix(Vec<Vec<Entry>>),
    Eigen(EigenSpec),
    File(String),
    Grid(GridSpec),
}

/// `tensor = { grid = "perm.npy", ... }`: cell data from a file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct GridSpec {
    pub(super) grid: String,
    /// The `.vti` cell array (default: its only one).
    pub(super) array: Option<String>,
    /// `cell` (default) or `linear`.
    pub(super) sample: Option<String>,
    /// The grid's box for a `.npy` (default: the domain's box).
    pub(super) min: Option<Vec<f64>>,
    pub(super) max: Option<Vec<f64>>,
    /// Every cell's tensor turned, as for `{ eigenvalues, angle(s) }`.
    pub(super) angle: Option<f64>,
    pub(super) angles: Option<Vec<f64>>,
    /// Each cell's tensor turned by its own orientation: a grid of the same cells holding an
    /// angle (2D) or a dip and an azimuth (3D) per cell, in degrees.
    pub(super) orientation: Option<String>,
    /// The `.vti` cell array of `orientation` (default: its only one).
    pub(super) orientation_array: Option<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct EigenSpec {
    pub(super) eigenvalues: Vec<f64>,
    pub(super) angle: Option<f64>,
    pub(super) angles: Option<Vec<f64>>,
}
