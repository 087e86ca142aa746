//! Per-particle data given as arrays ([`ParticleValues`](super::ParticleValues)): checked at the particles they
//! belong to, in the order they were given, then renumbered with the particles.

use super::Case;
use crate::error::{Error, Result};
use crate::geometry::{Point, SymTensor};
use crate::problem::{Problem, ScalarField, TensorField};

/// [`ParticleValues`](super::ParticleValues) checked in dimension `D`.
pub(super) struct Values<const D: usize> {
    tensors: Option<Vec<SymTensor<D>>>,
    source: Option<Vec<f64>>,
    dirichlet: Option<Vec<f64>>,
}

impl Case {
    /// The case's [`ParticleValues`](super::ParticleValues) checked against the positions of
    /// its particles, asked for only if there are values: a point cloud's in its given order
    /// (`given`), else the cloud the case generates at its `n`.
    pub(super) fn particle_values<const D: usize>(
        &self,
        given: bool,
        positions: impl FnOnce() -> Result<Vec<Point<D>>>,
    ) -> Result<Values<D>> {
        let v = &self.values;
        let mut out = Values {
            tensors: None,
            source: v.source.clone(),
            dirichlet: v.dirichlet.clone(),
        };
        if v.tensors.is_none() && v.source.is_none() && v.dirichlet.is_none() {
            return Ok(out);
        }
        let positions = positions()?;
        let n = positions.len();
        let count = |key: &str, len: usize, per: usize| match len == n * per {
            true => Ok(()),
            false => Err(Error::config(
                format!("{}: {key}", self.source),
                format!(
                    "{} values for {n} particles{}",
                    len as f64 / per as f64,
                    if !given {
                        format!(" (n = {})", self.n)
                    } else {
                        String::new()
                    }
                ),
            )),
        };
        if let Some(s) = &v.source {
            count("problem.source", s.len(), 1)?;
        }
        if let Some(s) = &v.dirichlet {
            count("problem.dirichlet", s.len(), 1)?;
        }
        if let Some(t) = &v.tensors {
            count("problem.tensor", t.len(), D * D)?;
            let tensors = positions.iter().enumerate().map(|(i, p)| {
                let m = std::array::from_fn(|r| std::array::from_fn(|c| t[i * D * D + r * D + c]));
                SymTensor::new(m, i, p).map_err(|e| {
                    Error::config(format!("{}: problem.tensor", self.source), e.to_string())
                })
            });
            out.tensors = Some(tensors.collect::<Result<_>>()?);
        }
        Ok(out)
    }
}

impl<const D: usize> Values<D> {
    /// Puts the values into `problem`, renumbered by `order` (particle `k` is the given
    /// particle `order[k]`) where the particles were.
    pub(super) fn apply(self, problem: &mut Problem<D>, order: Option<&[u32]>) {
        fn renumber<T: Clone + Send + Sync>(v: Vec<T>, order: Option<&[u32]>) -> Vec<T> {
            match order {
                Some(o) => crate::cloud::order::permute(&v, o),
                None => v,
            }
        }
        if let Some(t) = self.tensors {
            let values = TensorField::Values(renumber(t, order));
            match &mut problem.mobility {
                TensorField::Lognormal { base, .. } => **base = values,
                m => *m = values,
            }
        }
        if let Some(s) = self.source {
            problem.source = ScalarField::Values(renumber(s, order));
        }
        if let Some(s) = self.dirichlet {
            problem.dirichlet = ScalarField::Values(renumber(s, order));
        }
    }
}
