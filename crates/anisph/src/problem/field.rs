//! Scalar and tensor fields: constants, per-particle arrays, or formulas in `x, y, z`.

use super::expr::{Compiled, Expr};
use crate::error::{Error, Result};
use crate::geometry::{Matrix, Point, SymTensor};
use rayon::prelude::*;

/// `tensor(i, points[i], scratch)` at every point, in parallel; the error is the one at the
/// first failing point, as a serial loop would report it.
fn tensors_at<const D: usize>(
    points: &[Point<D>],
    tensor: impl Fn(usize, &Point<D>, &mut Vec<f64>) -> Result<SymTensor<D>> + Sync,
) -> Result<Vec<SymTensor<D>>> {
    let all: Result<Vec<_>> = points
        .par_iter()
        .enumerate()
        .map_init(Vec::new, |values, (i, p)| tensor(i, p, values))
        .collect();
    all.or_else(|_| {
        let mut values = Vec::new();
        points
            .iter()
            .enumerate()
            .map(|(i, p)| tensor(i, p, &mut values))
            .collect()
    })
}

/// The `D` outputs of `program` as a vector at every point, in parallel.
fn vectors_at<const D: usize>(program: &Compiled, points: &[Point<D>]) -> Vec<[f64; D]> {
    points
        .par_iter()
        .map_init(Vec::new, |values, p| {
            let mut v = [0.0; D];
            program.eval_all_in(p, values, &mut v);
            v
        })
        .collect()
}

/// A scalar field.
#[derive(Clone, Debug)]
pub enum ScalarField {
    /// The same value everywhere.
    Constant(f64),
    /// A formula in the coordinates.
    Formula(Expr),
    /// One value per particle.
    Values(Vec<f64>),
}

impl ScalarField {
    /// Values at `points`, checked finite.
    ///
    /// # Errors
    /// [`Error::NotFinite`] naming `what` and the particle; [`Error::InvalidParameter`] if a
    /// per-particle array has the wrong length.
    pub fn sample<const D: usize>(&self, points: &[Point<D>], what: &str) -> Result<Vec<f64>> {
        let mut all = sample_scalars(&[(self, Some(what))], points)?;
        Ok(all.remove(0))
    }
}

/// Several scalar fields at `points`, the formulas among them compiled into one program
/// ([`Compiled::joint`]: a subexpression they share is evaluated once per point). A field
/// named `Some(what)` is checked finite, one named `None` is not.
///
/// # Errors
/// As [`ScalarField::sample`], for the first field in `fields` that fails.
pub(crate) fn sample_scalars<const D: usize>(
    fields: &[(&ScalarField, Option<&str>)],
    points: &[Point<D>],
) -> Result<Vec<Vec<f64>>> {
    let formulas: Vec<&Expr> = fields
        .iter()
        .filter_map(|(f, _)| match f {
            ScalarField::Formula(e) => Some(e),
            _ => None,
        })
        .collect();
    let mut columns = Compiled::joint(&formulas).columns_at(points).into_iter();
    fields
        .iter()
        .map(|&(field, what)| {
            let values = match field {
                ScalarField::Constant(c) => vec![*c; points.len()],
                ScalarField::Formula(_) => columns.next().expect("one column per formula"),
                ScalarField::Values(v) if v.len() == points.len() => v.clone(),
                ScalarField::Values(v) => {
                    return Err(Error::parameter(
                        what.unwrap_or("values"),
                        format!("{} values for {} particles", v.len(), points.len()),
                    ))
                }
            };
            match what {
                Some(what) => check_finite(values, points, what),
                None => Ok(values),
            }
        })
        .collect()
}

/// `values`, if every one is finite.
fn check_finite<const D: usize>(
    values: Vec<f64>,
    points: &[Point<D>],
    what: &str,
) -> Result<Vec<f64>> {
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(values),
        Some(i) => Err(Error::NotFinite {
            field: what.to_string(),
            particle: i,
            position: points[i].to_vec(),
            value: values[i],
        }),
    }
}

/// A symmetric positive-definite tensor field $M(r)$.
#[derive(Clone, Debug)]
pub enum TensorField<const D: usize> {
    /// The same tensor everywhere.
    Constant(SymTensor<D>),
    /// Entry formulas (row-major; must be symmetric and SPD at every particle).
    Formula(Box<[[Expr; D]; D]>),
    /// One tensor per particle.
    Values(Vec<SymTensor<D>>),
    /// Data on a grid of cells (a permeability file).
    Grid(std::sync::Arc<super::grid::GridTensor<D>>),
    /// $e^{Y(r)}$ times a base field, $Y$ a seeded Gaussian random field.
    Lognormal {
        /// The base tensor field $T(r)$.
        base: Box<TensorField<D>>,
        /// The random factor.
        factor: Box<super::random::LognormalField<D>>,
    },
}

impl<const D: usize> TensorField<D> {
    /// Tensors at `points`, each validated symmetric positive definite.
    ///
    /// # Errors
    /// [`Error::TensorNotSpd`] / [`Error::TensorNotSymmetric`] naming the particle.
    pub fn sample(&self, points: &[Point<D>]) -> Result<Vec<SymTensor<D>>> {
        match self {
            TensorField::Constant(t) => Ok(vec![*t; points.len()]),
            TensorField::Values(v) => {
                if v.len() != points.len() {
                    return Err(Error::parameter(
                        "tensor",
                        format!("{} tensors for {} particles", v.len(), points.len()),
                    ));
                }
                Ok(v.clone())
            }
            TensorField::Formula(e) => {
                // the D^2 entries in one program, row-major
                let entries: Vec<&Expr> = e.iter().flatten().collect();
                let program = Compiled::joint(&entries);
                tensors_at(points, |i, p, values| {
                    let mut m: Matrix<D> = [[0.0; D]; D];
                    program.eval_all_in(p, values, m.as_flattened_mut());
                    SymTensor::new(m, i, p)
                })
            }
            TensorField::Grid(g) => {
                if let Some(i) = points.iter().position(|p| !g.contains(p)) {
                    return Err(Error::Config {
                        location: g.name().to_string(),
                        message: format!(
                            "particle {i} at {:?} lies outside the grid's box: the grid must cover the domain",
                            points[i]
                        ),
                    });
                }
                tensors_at(points, |i, p, _| SymTensor::new(g.at(p), i, p))
            }
            TensorField::Lognormal { base, factor } => {
                let base = base.sample(points)?;
                tensors_at(points, |i, p, _| {
                    let f = factor.value(p);
                    let t = base[i].matrix();
                    let m: Matrix<D> =
                        std::array::from_fn(|r| std::array::from_fn(|c| f * t[r][c]));
                    SymTensor::new(m, i, p)
                })
            }
        }
    }

    /// $(\nabla\cdot M)_j = \sum_i \partial_i M_{ij}$ at `points`: symbolic for formulas, zero for
    /// constants, `None` for per-particle values (the caller differentiates numerically).
    pub fn divergence(&self, points: &[Point<D>]) -> Option<Vec<[f64; D]>> {
        match self {
            TensorField::Constant(_) => Some(vec![[0.0; D]; points.len()]),
            TensorField::Values(_) | TensorField::Grid(_) | TensorField::Lognormal { .. } => None,
            TensorField::Formula(e) => {
                let div: Vec<Expr> = (0..D)
                    .map(|j| Expr::sum((0..D).map(|i| e[i][j].derivative(i))))
                    .collect();
                let program = Compiled::joint(&div.iter().collect::<Vec<_>>());
                Some(vectors_at(&program, points))
            }
        }
    }

    /// True if the field may jump: a formula with `step` or `sign` (a layered medium), or grid
    /// data read cell by cell.
    pub fn is_discontinuous(&self) -> bool {
        match self {
            TensorField::Grid(g) => g.sampling() == super::grid::GridSampling::Cell,
            TensorField::Formula(e) => e.iter().flatten().any(Expr::is_discontinuous),
            TensorField::Lognormal { base, .. } => base.is_discontinuous(),
            TensorField::Constant(_) | TensorField::Values(_) => false,
        }
    }

    /// True for entry formulas: the smooth fields examined for steep stretches between the
    /// particles. Per-particle values are not known there, and a lognormal field costs its
    /// modes at every evaluation (`cases/lognormal_2d.toml` examined was still running after 2
    /// minutes; its solve takes 0.2–0.7 s) and varies on its correlation length, which its case sets.
    pub fn is_formula(&self) -> bool {
        matches!(self, TensorField::Formula(_))
    }

    /// The spherical part $\operatorname{tr} M(r)/D$ at any point, where the field can be
    /// evaluated off the particles (`None` for per-particle values).
    pub fn spherical_at(&self, r: &Point<D>) -> Option<f64> {
        match self {
            TensorField::Constant(t) => Some(t.spherical()),
            TensorField::Formula(e) => {
                Some((0..D).map(|k| e[k][k].eval(r)).sum::<f64>() / D as f64)
            }
            TensorField::Lognormal { base, factor } => {
                base.spherical_at(r).map(|s| s * factor.value(r))
            }
            TensorField::Grid(g) => {
                let m = g.at(r);
                Some((0..D).map(|k| m[k][k]).sum::<f64>() / D as f64)
            }
            TensorField::Values(_) => None,
        }
    }
}
