//! The truncation error: the residual the exact solution leaves in each discrete equation,
//! split by part of the operator and by where the row sits (docs/method.md §9).
//!
//! At an interior row $I$ the truncation error is $\tau_I = -(\mathcal{L}p)_I - g(r_I)$ with
//! $p$ the exact solution; its spherical part compares the spherical rows with
//! $-\nabla\cdot(m_S\nabla p)$ and its deviatoric part the rest with $-\nabla\cdot(M_D\nabla p)$.
//! At a flux row it is $\alpha p_I + b\cdot M_I G_I p - \gamma_I$. A scheme is consistent where
//! $\tau \to 0$ with $h$; the orders per class of rows show which rows limit the convergence
//! (an $O(1)$ defect within $2h$ of a Dirichlet face still gives a second-order solution, next
//! to a flux face or in the interior it does not).

use crate::analysis::{with_discretisation, Discretisation, Setup};
use crate::assembly::{operator_rows, system_rows};
use crate::cloud::ParticleKind;
use crate::error::{Error, Result};
use crate::problem::expr::Expr;
use crate::problem::{ManufacturedSolution, ScalarField, TensorField};
use crate::scheme::SphericalPart;

/// Where a row sits, by the kinds of the particles in its kernel support.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum RowClass {
    /// No boundary particle in its support.
    Interior,
    /// A Dirichlet particle, and no flux particle, in its support.
    NearDirichlet,
    /// A flux (Neumann or Robin) particle in its support.
    NearFlux,
    /// The row of a flux particle (its boundary condition).
    Flux,
}

impl RowClass {
    /// All classes, in report order.
    pub const ALL: [RowClass; 4] = [
        RowClass::Interior,
        RowClass::NearDirichlet,
        RowClass::NearFlux,
        RowClass::Flux,
    ];

    /// A short label.
    pub fn name(self) -> &'static str {
        match self {
            RowClass::Interior => "interior",
            RowClass::NearDirichlet => "near-dirichlet",
            RowClass::NearFlux => "near-flux",
            RowClass::Flux => "flux",
        }
    }
}

/// The largest and the root-mean-square value of a set of residuals.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Size {
    /// $\max_I |\tau_I|$.
    pub max: f64,
    /// $(\frac1n\sum_I \tau_I^2)^{1/2}$.
    pub rms: f64,
    /// The particle where the largest value is.
    pub worst: usize,
}

impl Size {
    /// Of the values at `rows` (particle, value).
    fn of(values: impl Iterator<Item = (usize, f64)>) -> Self {
        let (mut max, mut sum, mut n, mut worst) = (0.0_f64, 0.0, 0usize, 0);
        for (i, v) in values {
            if v.abs() > max {
                (max, worst) = (v.abs(), i);
            }
            sum += v * v;
            n += 1;
        }
        let rms = if n > 0 { (sum / n as f64).sqrt() } else { 0.0 };
        Size { max, rms, worst }
    }
}

/// The truncation error of one class of rows.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct ClassTruncation {
    /// The class.
    pub class: RowClass,
    /// Rows in it.
    pub rows: usize,
    /// The whole row.
    pub total: Size,
    /// The spherical part (`None` for flux rows, and where the split is not known: the tensor
    /// is not a formula).
    pub spherical: Option<Size>,
    /// The rest: the deviatoric part.
    pub deviatoric: Option<Size>,
}

/// The truncation error at one level.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct TruncationLevel {
    /// Cells per side.
    pub n: usize,
    /// Smoothing length.
    pub h: f64,
    /// One entry per class that has rows.
    pub classes: Vec<ClassTruncation>,
    /// The error of the gradient the scheme uses (`gradient`: of the deviatoric part and the
    /// velocity), $|G_I p - \nabla p(r_I)|$, at the particles away from the boundary, at the
    /// particles with a boundary particle in their support, and at the boundary particles.
    pub gradient: [Size; 3],
    /// The particle positions (to place [`Size::worst`]).
    #[serde(skip)]
    pub positions: Vec<Vec<f64>>,
}

/// $-\nabla\cdot(m_S\nabla p)$ for the exact solution, where $M$ is given by formulas (or is
/// constant): the source of the spherical part alone.
fn spherical_source<const D: usize>(setup: &Setup<D>) -> Option<ScalarField> {
    let exact = setup.problem.exact.as_ref()?;
    let diagonal: Vec<Expr> = match &setup.problem.mobility {
        TensorField::Constant(t) => (0..D).map(|k| Expr::Num(t.matrix()[k][k])).collect(),
        TensorField::Formula(e) => (0..D).map(|k| e[k][k].clone()).collect(),
        TensorField::Values(_) | TensorField::Grid(_) | TensorField::Lognormal { .. } => {
            return None
        }
    };
    let ms = Expr::product(Expr::sum(diagonal), Expr::Num(1.0 / D as f64));
    let m: [[Expr; D]; D] = std::array::from_fn(|r| {
        std::array::from_fn(|c| if r == c { ms.clone() } else { Expr::Num(0.0) })
    });
    let s = ManufacturedSolution::new(exact.pressure.clone(), &m);
    Some(ScalarField::Formula(s.source))
}

/// The class of every row particle, from the kinds in its support.
fn classes<const D: usize>(d: &Discretisation<'_, D>, rows: &[usize]) -> Vec<RowClass> {
    let (kinds, nl) = (&d.cloud.kinds, d.ctx.ops.neighbours);
    rows.iter()
        .map(|&i| {
            if kinds[i] == ParticleKind::Flux {
                return RowClass::Flux;
            }
            let near = |k| nl.row(i).iter().any(|&j| kinds[j as usize] == k);
            if near(ParticleKind::Flux) {
                RowClass::NearFlux
            } else if near(ParticleKind::Dirichlet) {
                RowClass::NearDirichlet
            } else {
                RowClass::Interior
            }
        })
        .collect()
}

/// The truncation error of `setup` at `n` cells per side, per class of rows.
///
/// # Errors
/// [`Error::InvalidParameter`] without an exact solution; any error of the discretisation.
pub fn truncation<const D: usize>(setup: &Setup<D>, n: usize) -> Result<TruncationLevel> {
    if setup.problem.exact.is_none() {
        return Err(Error::parameter(
            "problem.exact",
            "the truncation error needs an exact solution",
        ));
    }
    let g_s = spherical_source(setup);
    with_discretisation(setup, n, |d| {
        let pe = d.problem.exact_pressure.as_deref().expect("exact solution");
        let rows = d.cloud.unknowns();
        let class = classes(d, &rows);
        // A = -rows: interior rows are L, flux rows -(alpha p + b.M G p)/h
        let full = system_rows(
            &d.scheme,
            d.ctx,
            d.cloud,
            &d.problem.mobility,
            &d.problem.boundary.rows,
        )
        .mul_vec(pe);
        let h = d.cloud.smoothing_length;
        let mut gamma = vec![0.0; d.cloud.len()];
        for r in &d.problem.boundary.rows {
            gamma[r.particle] = r.gamma;
        }
        let total: Vec<f64> = rows
            .iter()
            .zip(&full)
            .zip(&class)
            .map(|((&i, &l), &c)| match c {
                RowClass::Flux => -h * l - gamma[i],
                _ => -l - d.problem.source[i],
            })
            .collect();
        let spherical = match &g_s {
            Some(f) => {
                let gs = f.sample(&d.cloud.positions, "spherical source")?;
                let ls = operator_rows(&SphericalPart(d.scheme), d.ctx, &rows).mul_vec(pe);
                Some(
                    rows.iter()
                        .zip(ls)
                        .map(|(&i, l)| -l - gs[i])
                        .collect::<Vec<f64>>(),
                )
            }
            None => None,
        };
        let classes = RowClass::ALL
            .into_iter()
            .filter_map(|c| {
                let at: Vec<usize> = (0..rows.len()).filter(|&k| class[k] == c).collect();
                if at.is_empty() {
                    return None;
                }
                let split = spherical.as_ref().filter(|_| c != RowClass::Flux);
                Some(ClassTruncation {
                    class: c,
                    rows: at.len(),
                    total: Size::of(at.iter().map(|&k| (rows[k], total[k]))),
                    spherical: split.map(|s| Size::of(at.iter().map(|&k| (rows[k], s[k])))),
                    deviatoric: split
                        .map(|s| Size::of(at.iter().map(|&k| (rows[k], total[k] - s[k])))),
                })
            })
            .collect();
        Ok(TruncationLevel {
            n,
            h: d.cloud.smoothing_length,
            classes,
            gradient: gradient_error(d, pe),
            positions: d.cloud.positions.iter().map(|x| x.to_vec()).collect(),
        })
    })
}

/// [`TruncationLevel::gradient`].
fn gradient_error<const D: usize>(d: &Discretisation<'_, D>, pe: &[f64]) -> [Size; 3] {
    let ue = d.problem.exact_velocity.as_deref().expect("exact velocity");
    let g = d.ctx.gradient_of(pe);
    let (kinds, nl) = (&d.cloud.kinds, d.ctx.ops.neighbours);
    let error: Vec<f64> = (0..d.cloud.len())
        .map(|i| {
            let minv = crate::geometry::inverse(d.problem.mobility[i].matrix()).expect("SPD");
            let grad = crate::geometry::mat_vec(&minv, &ue[i]);
            // u = -M grad p
            (0..D)
                .map(|k| (g[i][k] + grad[k]).powi(2))
                .sum::<f64>()
                .sqrt()
        })
        .collect();
    let class = |i: usize| {
        if kinds[i] != ParticleKind::Interior {
            2
        } else if nl
            .row(i)
            .iter()
            .any(|&j| kinds[j as usize] != ParticleKind::Interior)
        {
            1
        } else {
            0
        }
    };
    std::array::from_fn(|c| {
        Size::of(
            (0..d.cloud.len())
                .filter(|&i| class(i) == c)
                .map(|i| (i, error[i])),
        )
    })
}
