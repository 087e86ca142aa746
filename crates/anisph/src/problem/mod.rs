//! The boundary-value problem $-\nabla\cdot(M(r)\nabla p) = g$ in $\Omega$, $p = p_D$ on the
//! Dirichlet particles, and its values sampled at a cloud.

mod boundary;
pub mod expr;
mod field;
pub mod grid;
mod manufactured;
pub mod random;
mod well;

pub use boundary::{
    face_areas, BoundaryConditions, FaceCondition, FluxRow, SampledBoundary, SampledPart,
};
pub use field::{ScalarField, TensorField};
pub use manufactured::ManufacturedSolution;
pub use well::{SampledWell, Well, WellShape};

use crate::cloud::ParticleCloud;
use crate::error::{Error, Result};
use crate::geometry::{SymTensor, Vector};
use expr::Expr;

/// A generalised Laplace problem.
#[derive(Clone, Debug)]
pub struct Problem<const D: usize> {
    /// The mobility $M(r)$.
    pub mobility: TensorField<D>,
    /// The source $g(r)$.
    pub source: ScalarField,
    /// The Dirichlet data $p_D(r)$.
    pub dirichlet: ScalarField,
    /// The exact solution, when known (for errors).
    pub exact: Option<ManufacturedSolution<D>>,
    /// The condition on each face of the domain box (default: Dirichlet everywhere).
    pub boundary: BoundaryConditions,
    /// Largest relative compatibility defect $|\int g - \oint q| / (\int |g| + \oint |q|)$
    /// accepted for a pure-Neumann problem (default $10^{-2}$ (anisph's choice): well above the
    /// quadrature error of compatible data on the coarsest useful lattices).
    pub compatibility_tolerance: f64,
    /// Point and line sources added to $g$.
    pub wells: Vec<Well<D>>,
}

impl<const D: usize> Problem<D> {
    /// A problem without exact solution: $M$, $g$ and $p_D$ given, Dirichlet on every face.
    pub fn new(mobility: TensorField<D>, source: ScalarField, dirichlet: ScalarField) -> Self {
        Self {
            mobility,
            source,
            dirichlet,
            exact: None,
            boundary: BoundaryConditions::all_dirichlet(D),
            compatibility_tolerance: 1e-2,
            wells: Vec::new(),
        }
    }

    /// A manufactured problem: `pressure` and the entries of `mobility` as formulas; the
    /// source, the Dirichlet data and the exact velocity follow from them.
    ///
    /// # Errors
    /// [`Error::Formula`] if a formula does not parse; [`Error::InvalidParameter`] if a formula
    /// uses a coordinate the dimension does not have.
    pub fn manufactured(pressure: &str, mobility: &[[&str; D]; D]) -> Result<Self> {
        let p = parse_in::<D>(pressure, "exact")?;
        let mut m: [[Expr; D]; D] =
            std::array::from_fn(|_| std::array::from_fn(|_| Expr::Num(0.0)));
        for (r, row) in mobility.iter().enumerate() {
            for (c, s) in row.iter().enumerate() {
                m[r][c] = parse_in::<D>(s, &format!("tensor[{r}][{c}]"))?;
            }
        }
        Ok(Self::from_expressions(p, m))
    }

    /// As [`Problem::manufactured`], from parsed expressions.
    pub fn from_expressions(pressure: Expr, mobility: [[Expr; D]; D]) -> Self {
        let exact = ManufacturedSolution::new(pressure.clone(), &mobility);
        let all_constant = mobility.iter().flatten().all(Expr::is_constant);
        let tensor = if all_constant {
            let m = std::array::from_fn(|r| std::array::from_fn(|c| mobility[r][c].eval(&[])));
            // validated when sampled (so the error names a particle)
            match SymTensor::new(m, 0, &[0.0; D]) {
                Ok(t) => TensorField::Constant(t),
                Err(_) => TensorField::Formula(Box::new(mobility)),
            }
        } else {
            TensorField::Formula(Box::new(mobility))
        };
        Self {
            mobility: tensor,
            source: ScalarField::Formula(exact.source.clone()),
            dirichlet: ScalarField::Formula(pressure),
            exact: Some(exact),
            boundary: BoundaryConditions::all_dirichlet(D),
            compatibility_tolerance: 1e-2,
            wells: Vec::new(),
        }
    }

    /// Samples the problem at every particle of `cloud`. The kinds of the boundary particles
    /// should already follow [`Problem::boundary`] ([`BoundaryConditions::apply`]).
    ///
    /// # Errors
    /// Tensor validation errors and non-finite values, naming the particle.
    pub fn sample(&self, cloud: &ParticleCloud<D>) -> Result<SampledProblem<D>> {
        let x = &cloud.positions;
        let mobility = self.mobility.sample(x)?;
        check_mobility_scale(&mobility)?;
        let Scalars {
            mut source,
            mut dirichlet,
            exact_pressure,
            exact_velocity,
        } = self.sample_scalars(x)?;
        let wells = self
            .wells
            .iter()
            .map(|w| {
                // the tensor at the particle nearest the well shapes its spreading
                let a = w.anchor();
                let dist = |p: &[f64; D]| (0..D).map(|k| (p[k] - a[k]).powi(2)).sum::<f64>();
                let nearest = (0..x.len())
                    .min_by(|&i, &j| dist(&x[i]).total_cmp(&dist(&x[j])))
                    .unwrap_or(0);
                w.spread(cloud, &mobility[nearest], &mut source)
            })
            .collect::<Result<Vec<_>>>()?;
        self.boundary.validate(self.exact.is_some())?;
        let boundary = self
            .boundary
            .sample(cloud, self.exact.as_ref(), &mut dirichlet)?;
        Ok(SampledProblem {
            mobility,
            source,
            wells,
            dirichlet,
            boundary,
            exact_pressure,
            exact_velocity,
        })
    }

    /// The scalar fields at the particles, every formula among them (source, Dirichlet data,
    /// the exact pressure and velocity) in one program ([`field::sample_scalars`]).
    fn sample_scalars(&self, x: &[crate::geometry::Point<D>]) -> Result<Scalars<D>> {
        let exact: Vec<ScalarField> = self
            .exact
            .iter()
            .flat_map(|ex| {
                std::iter::once(&ex.pressure)
                    .chain(&ex.velocity)
                    .map(|e| ScalarField::Formula(e.clone()))
            })
            .collect();
        let mut fields = vec![
            (&self.source, Some("source")),
            (&self.dirichlet, Some("Dirichlet data")),
        ];
        let names = std::iter::once(Some("exact pressure")).chain(std::iter::repeat(None));
        fields.extend(exact.iter().zip(names));
        let mut columns = field::sample_scalars(&fields, x)?.into_iter();
        let mut next = || columns.next().expect("one column per field");
        let (source, dirichlet) = (next(), next());
        let (exact_pressure, exact_velocity) = match self.exact {
            None => (None, None),
            Some(_) => {
                let p = next();
                let u: [Vec<f64>; D] = std::array::from_fn(|_| next());
                let u = (0..x.len())
                    .map(|i| std::array::from_fn(|k| u[k][i]))
                    .collect();
                (Some(p), Some(u))
            }
        };
        Ok(Scalars {
            source,
            dirichlet,
            exact_pressure,
            exact_velocity,
        })
    }
}

/// The sizes $\operatorname{tr} M / D$ may have: the schemes multiply two mobilities (the
/// harmonic mean) and the norms square the fluxes, which stay inside double precision here.
pub const MOBILITY_RANGE: std::ops::RangeInclusive<f64> = 1e-60..=1e60;

/// Refuses a mobility whose size leaves [`MOBILITY_RANGE`] (the answer would depend on the
/// units through underflow or overflow).
fn check_mobility_scale<const D: usize>(mobility: &[SymTensor<D>]) -> Result<()> {
    let sizes = mobility.iter().map(|m| m.spherical());
    let (lo, hi) = sizes.fold((f64::INFINITY, 0.0_f64), |(lo, hi), s| {
        (lo.min(s), hi.max(s))
    });
    if mobility.is_empty() || (MOBILITY_RANGE.contains(&lo) && MOBILITY_RANGE.contains(&hi)) {
        return Ok(());
    }
    Err(Error::parameter(
        "problem.tensor",
        format!(
            "tr M / D ranges over [{lo:.1e}, {hi:.1e}] at the particles, outside [1e-60, 1e60]: double precision underflows or overflows in the harmonic means and norms there; express M (and g, and the fluxes) in other units: p is unchanged when M and g are scaled together"
        ),
    ))
}

/// Parses a formula and checks it uses only the first `D` coordinates.
///
/// # Errors
/// [`Error::Formula`] or [`Error::InvalidParameter`] naming `what`.
pub fn parse_in<const D: usize>(src: &str, what: &str) -> Result<Expr> {
    let e = Expr::parse(src)?;
    if e.dimension_used() > D {
        return Err(Error::parameter(
            what,
            format!(
                "formula `{src}` uses `{}` but the case is {D}-dimensional",
                ["x", "y", "z"][e.dimension_used() - 1]
            ),
        ));
    }
    Ok(e)
}

/// The scalar fields of a problem at the particles.
struct Scalars<const D: usize> {
    source: Vec<f64>,
    dirichlet: Vec<f64>,
    exact_pressure: Option<Vec<f64>>,
    exact_velocity: Option<Vec<Vector<D>>>,
}

/// A problem's values at the particles of one cloud.
#[derive(Clone, Debug)]
pub struct SampledProblem<const D: usize> {
    /// $M(r_I)$, validated SPD.
    pub mobility: Vec<SymTensor<D>>,
    /// $g(r_I)$, wells included.
    pub source: Vec<f64>,
    /// The wells, as spread over the particles.
    pub wells: Vec<SampledWell>,
    /// $p_D(r_I)$ (used at Dirichlet particles).
    pub dirichlet: Vec<f64>,
    /// The rows of the flux (Neumann/Robin) particles and the Neumann outflow.
    pub boundary: SampledBoundary<D>,
    /// $p(r_I)$ if the exact solution is known.
    pub exact_pressure: Option<Vec<f64>>,
    /// $u(r_I)$ if the exact solution is known.
    pub exact_velocity: Option<Vec<Vector<D>>>,
}

impl<const D: usize> SampledProblem<D> {
    /// $\int g\,dV$ and $\int |g|\,dV$ by the particle volumes, over every particle (the wells'
    /// share of the first is exactly their total rate).
    pub fn source_integral(&self, volumes: &[f64]) -> (f64, f64) {
        volumes
            .iter()
            .zip(&self.source)
            .fold((0.0, 0.0), |(s, a), (v, g)| (s + v * g, a + v * g.abs()))
    }
}
