//! Per-particle data given as arrays ([`ParticleValues`](super::ParticleValues)): checked at the particles they
//! belong to, in the order they were given, then renumbered with the particles.

use super::Case;
use crate::cloud::ParticleCloud;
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
    /// The case's [`ParticleValues`](super::ParticleValues) checked against its particles: `given` (a point
    /// cloud, in its given order) or the cloud the case generates at its `n`.
    pub(super) fn particle_values<const D: usize>(
        &self,
        given: Option<&ParticleCloud<D>>,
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
        let generated;
        let positions: &[Point<D>] = match given {
            Some(c) => &c.positions,
            None => {
                generated = self.generated_cloud::<D>()?;
                &generated.positions
            }
        };
        let n = positions.len();
        let count = |key: &str, len: usize, per: usize| match len == n * per {
            true => Ok(()),
            false => Err(Error::config(
                format!("{}: {key}", self.source),
                format!(
                    "{} values for {n} particles{}",
                    len as f64 / per as f64,
                    if given.is_none() {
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

    /// The cloud the case generates at its `n` (a lattice in its box or shaped domain).
    fn generated_cloud<const D: usize>(&self) -> Result<ParticleCloud<D>> {
        match &self.shaped {
            Some(g) => crate::cloud::shaped_lattice(
                &g.geometry::<D>()?,
                self.n,
                self.kappa,
                self.distribution,
            ),
            None => {
                let min: [f64; D] = std::array::from_fn(|k| self.min[k]);
                let max: [f64; D] = std::array::from_fn(|k| self.max[k]);
                let domain = crate::geometry::Aabb::new(min, max)?;
                crate::cloud::lattice(&domain, self.n, self.kappa, self.distribution)
            }
        }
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
