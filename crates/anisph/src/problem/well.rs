//! Wells: point sources (2D, 3D) and line sources (3D segments) of a given rate, spread over
//! the particles near them so that the discrete total is the rate exactly.
//!
//! A well at $a$ with rate $Q$ adds $g_I = Q\,w_I / \sum_J V_J w_J$ at the interior and flux
//! particles (sums over them: the volume quadrature of the bump, boundary half-cells included,
//! so that $g_I$ is the value of the spread density at $r_I$ also where the bump meets a no-flow
//! face; normalising over the interior particles alone inflates it there by $O(\Delta x / r_w)$), with $w_I = (1 - s_I^2)^3$ for $s_I < 1$ (a smooth bump, anisph's choice)
//! and $s_I$ the distance from $a$ (or from the segment) measured in the metric of the well's
//! tensor $M_a$: $s = \sqrt{\lambda_{max}(M_a)\; d^T M_a^{-1} d}\,/\,r_w$, an ellipse along
//! $M_a$'s axes whose longest semi-axis is $r_w$. In the coordinates $M_a^{-1/2} r$, where the
//! operator is the Laplacian, the bump is radial, so outside it the pressure of a homogeneous
//! medium is the point source's own: in 2D
//! $p = -\frac{Q}{2\pi\sqrt{\det M}} \log \lVert M^{-1/2} r\rVert$ + const. Positive rates
//! inject, negative ones produce.

use crate::cloud::{ParticleCloud, ParticleKind};
use crate::error::{Error, Result};
use crate::geometry::{Point, SymTensor};

/// Where a well is.
#[derive(Clone, Debug, PartialEq)]
pub enum WellShape<const D: usize> {
    /// A point source.
    Point(Point<D>),
    /// A line source along the segment between two points.
    Segment(Point<D>, Point<D>),
}

/// A well.
#[derive(Clone, Debug, PartialEq)]
pub struct Well<const D: usize> {
    /// Its name in messages and reports.
    pub name: String,
    /// Where it is.
    pub shape: WellShape<D>,
    /// The injected rate (negative: produced).
    pub rate: f64,
    /// The radius $r_w$ it is spread over.
    pub radius: f64,
}

/// A well as the particles see it.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct SampledWell {
    /// Its name.
    pub name: String,
    /// Its rate.
    pub rate: f64,
    /// The particles it is spread over (interior and flux), with their weights
    /// $w_I / \sum_J V_J w_J$.
    #[serde(skip)]
    pub particles: Vec<(usize, f64)>,
}

impl SampledWell {
    /// The well's pressure: the mean of `p` over its particles, weighted as its source.
    pub fn pressure(&self, p: &[f64], volumes: &[f64]) -> f64 {
        self.particles
            .iter()
            .map(|&(i, w)| w * volumes[i] * p[i])
            .sum()
    }
}

impl<const D: usize> Well<D> {
    /// The point nearest to `r` on the well.
    fn nearest(&self, r: &Point<D>) -> Point<D> {
        match &self.shape {
            WellShape::Point(a) => *a,
            WellShape::Segment(a, b) => {
                let ab: [f64; D] = std::array::from_fn(|k| b[k] - a[k]);
                let len2: f64 = ab.iter().map(|v| v * v).sum();
                let t = (0..D).map(|k| (r[k] - a[k]) * ab[k]).sum::<f64>() / len2;
                let t = t.clamp(0.0, 1.0);
                std::array::from_fn(|k| a[k] + t * ab[k])
            }
        }
    }

    /// A point of the well (its location in messages, its tensor's place).
    pub fn anchor(&self) -> Point<D> {
        match &self.shape {
            WellShape::Point(a) => *a,
            WellShape::Segment(a, b) => std::array::from_fn(|k| 0.5 * (a[k] + b[k])),
        }
    }

    /// Adds the well's source to `source`; `metric` is the tensor at the well.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming the well: no interior particle within $r_w$, or a
    /// Dirichlet particle within it (the rate would be lost to the boundary).
    pub fn spread(
        &self,
        cloud: &ParticleCloud<D>,
        metric: &SymTensor<D>,
        source: &mut [f64],
    ) -> Result<SampledWell> {
        let inverse =
            crate::geometry::inverse(metric.matrix()).expect("an SPD tensor is invertible");
        let scale = metric.eigenvalues()[D - 1] / (self.radius * self.radius);
        let key = format!("problem.well `{}`", self.name);
        let a = self.anchor();
        let ends = match &self.shape {
            WellShape::Point(p) => vec![*p],
            WellShape::Segment(p, q) => vec![*p, *q],
        };
        if let Some(out) = ends
            .iter()
            .find(|p| (0..D).any(|k| !(cloud.domain.min[k]..=cloud.domain.max[k]).contains(&p[k])))
        {
            return Err(Error::parameter(
                &key,
                format!(
                    "{out:?} lies outside the domain {:?} to {:?}",
                    cloud.domain.min, cloud.domain.max
                ),
            ));
        }
        let mut weights = Vec::new();
        for (i, r) in cloud.positions.iter().enumerate() {
            let q = self.nearest(r);
            let d: [f64; D] = std::array::from_fn(|k| r[k] - q[k]);
            let s2 = scale * quadratic_form(&inverse, &d);
            if s2 >= 1.0 {
                continue;
            }
            match cloud.kinds[i] {
                ParticleKind::Interior | ParticleKind::Flux => {
                    weights.push((i, (1.0 - s2).powi(3)));
                }
                ParticleKind::Dirichlet => {
                    return Err(Error::parameter(&key, format!(
                        "at {:?}: Dirichlet particle {i} at {r:?} lies within its radius {}: move the well or shrink the radius (a rate spread onto a Dirichlet boundary is lost)",
                        a, self.radius
                    )))
                }
            }
        }
        let total: f64 = weights.iter().map(|&(i, w)| cloud.volumes[i] * w).sum();
        let interior = |&(i, _): &(usize, f64)| cloud.kinds[i] == ParticleKind::Interior;
        if !weights.iter().any(interior) || total <= 0.0 {
            return Err(Error::parameter(&key, format!(
                "at {:?}: no interior particle within its radius {} (the spacing is {:.3e}): give a larger radius or more particles",
                a, self.radius, cloud.spacing
            )));
        }
        let on_interior: f64 = weights
            .iter()
            .filter(|p| interior(p))
            .map(|&(i, w)| cloud.volumes[i] * w)
            .sum();
        if on_interior < MIN_INTERIOR_SHARE * total {
            let nearest = weights
                .iter()
                .max_by(|a, b| a.1.total_cmp(&b.1))
                .map_or(0, |w| w.0);
            return Err(Error::parameter(&key, format!(
                "at {:?}: only {:.1} % of its spread source falls on interior particles, the rest on boundary particles (whose rows are the boundary condition), so the equations would see a fraction of its rate: give a radius of several spacings (it is {}, the spacing there {:.3e}) or more particles",
                a, 100.0 * on_interior / total, self.radius, cloud.spacing_of(nearest)
            )));
        }
        for (i, w) in &mut weights {
            *w /= total;
            source[*i] += self.rate * *w;
        }
        Ok(SampledWell {
            name: self.name.clone(),
            rate: self.rate,
            particles: weights,
        })
    }
}

/// The least share of a well's spread source (its volume-weighted bump) that interior particles
/// must carry: below it the bump is resolved by boundary particles alone and the discrete
/// equations, whose boundary rows are the boundary condition, see a fraction of the rate (a
/// line well of radius 0.05 along a no-flow edge at spacing 1/30 put 0.3 % on interior particles
/// and gave well pressures 150 times too small, with a balance of 1e-16). A resolved well at a
/// no-flow corner or edge carries 1 − O(Δx/r_w): on a lattice, computed from the bump and the
/// boundary half-cells, 0.16, 0.37, 0.50, 0.65 at a 2D corner for r_w = 2, 3, 4, 6 Δx (0.14,
/// 0.32, 0.44, 0.58 along a 3D edge with 9 cells in z), so the limit refuses r_w below about
/// 2.5 Δx at a corner.
const MIN_INTERIOR_SHARE: f64 = 0.25;

/// $d^T A d$.
fn quadratic_form<const D: usize>(a: &[[f64; D]; D], d: &[f64; D]) -> f64 {
    (0..D)
        .map(|i| (0..D).map(|j| d[i] * a[i][j] * d[j]).sum::<f64>())
        .sum()
}
