//! Discretisation schemes for $\nabla\cdot(M\nabla p)$: the trait [`Scheme`], the
//! configuration enum [`SchemeKind`], and the shared per-particle data [`SchemeContext`].
//!
//! A scheme produces, for a row particle $I$, the coefficients $\mathcal{L}_{IJ}$ of
//! $(\mathcal{L}p)_I \approx \nabla\cdot(M\nabla p)(r_I)$ over all particles $J$ (unknown or
//! Dirichlet). Assembly then forms $A = -\mathcal{L}$ on the unknowns.
//!
//! Following the deck, $M = m_S I + M_D$ with $m_S = \operatorname{tr}M/D$. Every scheme
//! discretises the spherical part its own way; all but `lv-spherical` add the deck's two-step
//! deviatoric part $\mathrm{Div}\cdot M_D\cdot\mathrm{Grad}$ when $M$ is anisotropic.

mod context;
pub use context::{InterfaceGradient, InterfaceReport, PairScreen, MIN_SIDE_SHARE, STEEP_CHANGE};
pub mod mfd;
pub mod sph;

pub use crate::linalg::StencilRow;

use crate::error::{Error, Result};
use crate::geometry::{Matrix, Vector};

/// What the schemes read: the operators, the mobility split $M = m_S I + M_D$, and
/// Schwaiger's corrected moments $F^*_{IJ}$, $N^*_I$, $\tau_I$ (docs/method.md §3).
#[derive(Debug)]
pub struct SchemeContext<'a, const D: usize> {
    /// Kernel weights and corrected gradients.
    pub ops: &'a crate::operators::SphOperators<'a, D>,
    /// $m_S(r_I) = \operatorname{tr} M / D$.
    pub spherical: Vec<f64>,
    /// $M_D(r_I) = M - m_S I$.
    pub deviatoric: Vec<Matrix<D>>,
    /// $N^*_I$.
    pub boundary_vector: Vec<Vector<D>>,
    /// $\tau_I = \operatorname{tr}(\Gamma^{*-1}_I)/D$.
    pub normalisation: Vec<f64>,
    /// Seibold's stencils, when the scheme is `seibold` (see [`SchemeContext::prepare`]).
    pub seibold: Option<mfd::Seibold>,
    /// The tensor normalisation of `lv-tensor` (see [`SchemeContext::prepare`]).
    pub tensor_normalisation: Option<sph::TensorNormalisation<D>>,
    /// The gradient of the deviatoric part's first step (default: corrected).
    pub gradient: crate::operators::GradientKind,
    /// For media that jump: per pair (aligned with the pairs), the effective spherical
    /// mobility and the mobility of the first-moment term (see
    /// [`SchemeContext::with_line_harmonic_mobility`]).
    pub pair_spherical: Option<Vec<(f64, f64)>>,
    /// For media that jump: the one-sided gradient rows next to the jumps (see
    /// [`SchemeContext::with_line_harmonic_mobility`]).
    pub interface_gradient: Option<InterfaceGradient<D>>,
    anisotropic: bool,
}

impl<const D: usize> SchemeContext<'_, D> {
    /// Builds what `kind` needs beyond the SPH moments (Seibold's stencils, from the mobility
    /// and its divergence $\nabla\cdot M$ per particle).
    ///
    /// # Errors
    /// As [`mfd::Seibold::new`].
    pub fn prepare(
        &mut self,
        kind: SchemeKind,
        mobility: &[crate::geometry::SymTensor<D>],
        divergence: &[crate::geometry::Vector<D>],
        params: mfd::SeiboldParams,
    ) -> Result<()> {
        if kind == SchemeKind::Seibold && self.seibold.is_none() {
            self.seibold = Some(mfd::Seibold::new(self.ops, mobility, divergence, params)?);
        }
        if kind == SchemeKind::LvTensor && self.tensor_normalisation.is_none() {
            self.tensor_normalisation = Some(sph::TensorNormalisation::new(self));
        }
        Ok(())
    }
}

/// A discretisation of $\nabla\cdot(M\nabla p)$, one row at a time.
pub trait Scheme<const D: usize>: Sync {
    /// Adds the coefficients of row `i` of $\mathcal{L}$ to `row` (columns are particle
    /// indices). Must be deterministic: the same inputs give the same bits.
    fn add_row(&self, ctx: &SchemeContext<'_, D>, i: usize, row: &mut StencilRow);
}

/// The schemes anisph offers, by their names in case files and on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SchemeKind {
    /// Brookshaw (1985): uncorrected, arithmetic mean (docs/method.md §4.1) + two-step deviatoric part.
    Brookshaw,
    /// Cleary & Monaghan (1999): uncorrected, harmonic mean (docs/method.md §4.2) + deviatoric part.
    ClearyMonaghan,
    /// Schwaiger (2008): corrected, arithmetic mean, boundary term (docs/method.md §4.3) + deviatoric.
    Schwaiger,
    /// Lukyanov–Vuik spherical part alone (docs/method.md §4.4): exact operator only for isotropic $M$.
    LvSpherical,
    /// The deck's full scheme: `lv-spherical` + two-step deviatoric part (docs/method.md §7.1).
    #[default]
    LukyanovVuik,
    /// Seibold's monotone meshless finite differences: positive stencils by LP (docs/method.md §8.5).
    Seibold,
    /// Tensor-normalised spherical part, exact for quadratics on any cloud (docs/method.md §5), +
    /// two-step deviatoric part.
    LvTensor,
}

impl SchemeKind {
    /// All schemes, in listing order.
    pub const ALL: [SchemeKind; 7] = [
        SchemeKind::Brookshaw,
        SchemeKind::ClearyMonaghan,
        SchemeKind::Schwaiger,
        SchemeKind::LvSpherical,
        SchemeKind::LukyanovVuik,
        SchemeKind::Seibold,
        SchemeKind::LvTensor,
    ];

    /// The name used in case files.
    pub fn name(self) -> &'static str {
        match self {
            SchemeKind::Brookshaw => "brookshaw",
            SchemeKind::ClearyMonaghan => "cleary-monaghan",
            SchemeKind::Schwaiger => "schwaiger",
            SchemeKind::LvSpherical => "lv-spherical",
            SchemeKind::LukyanovVuik => "lukyanov-vuik",
            SchemeKind::Seibold => "seibold",
            SchemeKind::LvTensor => "lv-tensor",
        }
    }

    /// One line describing the scheme.
    pub fn summary(self) -> &'static str {
        match self {
            SchemeKind::Brookshaw => "Brookshaw 1985: uncorrected kernel, arithmetic mean of m_S, + two-step deviatoric; M-matrix spherical part, inconsistent at boundaries (docs/method.md 4.1)",
            SchemeKind::ClearyMonaghan => "Cleary-Monaghan 1999: uncorrected kernel, harmonic mean of m_S, + two-step deviatoric; M-matrix spherical part (docs/method.md 4.2)",
            SchemeKind::Schwaiger => "Schwaiger 2008: corrected gradient, arithmetic mean, boundary term N*, tr(G^-1)/D normalisation, + two-step deviatoric (docs/method.md 4.3)",
            SchemeKind::LvSpherical => "Lukyanov-Vuik spherical part only: corrected, harmonic M_S^eff, boundary term; ignores M_D, so exact only for isotropic M (docs/method.md 4.4)",
            SchemeKind::LukyanovVuik => "Lukyanov-Vuik full scheme (default): lv-spherical + two-step deviatoric Div(M_D Grad p) with corrected gradients (docs/method.md 7.1)",
            SchemeKind::Seibold => "Seibold 2008 monotone meshless FD: positive stencils by LP on the moments of 2M, widened or least-squares (flagged) where infeasible (docs/method.md 11)",
            SchemeKind::LvTensor => "spherical part normalised by a per-particle tensor C_I, exact for quadratics on any cloud (docs/method.md 5, not in the deck), + two-step deviatoric",
        }
    }

    /// True if the scheme adds the two-step deviatoric part (where $M_D \ne 0$).
    pub fn has_deviatoric(self) -> bool {
        !matches!(self, SchemeKind::LvSpherical | SchemeKind::Seibold)
    }

    /// True if this scheme's rows on `ctx` have a deviatoric part: the scheme adds one and
    /// $M_D \ne 0$ somewhere. The one test of it (assembly, the factored operator, the solve
    /// stage and the monotonicity analysis all ask here).
    pub fn has_deviatoric_part<const D: usize>(self, ctx: &SchemeContext<'_, D>) -> bool {
        self.has_deviatoric() && ctx.is_anisotropic()
    }
}

impl std::fmt::Display for SchemeKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for SchemeKind {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        Self::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| {
                let names: Vec<&str> = Self::ALL.iter().map(|k| k.name()).collect();
                Error::parameter(
                    "scheme",
                    format!(
                        "unknown scheme `{s}` (expected one of {})",
                        names.join(", ")
                    ),
                )
            })
    }
}

/// Only the spherical (two-point) part of a scheme: $A_S$ of the monotonicity analysis.
#[derive(Clone, Copy, Debug)]
pub struct SphericalPart(pub SchemeKind);

impl<const D: usize> Scheme<D> for SphericalPart {
    fn add_row(&self, ctx: &SchemeContext<'_, D>, i: usize, row: &mut StencilRow) {
        match self.0 {
            SchemeKind::Brookshaw => sph::Brookshaw.add_row(ctx, i, row),
            SchemeKind::ClearyMonaghan => sph::ClearyMonaghan.add_row(ctx, i, row),
            SchemeKind::Schwaiger => sph::Schwaiger.add_row(ctx, i, row),
            SchemeKind::LvSpherical | SchemeKind::LukyanovVuik => {
                sph::LvSpherical.add_row(ctx, i, row)
            }
            SchemeKind::LvTensor => sph::LvTensor.add_row(ctx, i, row),
            SchemeKind::Seibold => ctx
                .seibold
                .as_ref()
                .expect("seibold stencils missing: prepare the context with SchemeContext::prepare")
                .add_row(ctx, i, row),
        }
    }
}

/// # Panics
/// For [`SchemeKind::Seibold`] if the context was not prepared for it
/// ([`SchemeContext::prepare`]).
impl<const D: usize> Scheme<D> for SchemeKind {
    fn add_row(&self, ctx: &SchemeContext<'_, D>, i: usize, row: &mut StencilRow) {
        SphericalPart(*self).add_row(ctx, i, row);
        if self.has_deviatoric_part(ctx) {
            sph::TwoStepDeviatoric.add_row(ctx, i, row);
        }
    }
}
