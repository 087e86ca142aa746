//! Particle clouds: positions, volumes, kinds and boundary tags, as a struct of arrays.

mod generate;
mod graded;
mod graded_shaped;
pub mod order;
mod shaped;

pub use generate::{lattice, lattice_subset, Distribution, LatticeNodes};
pub use graded::{graded_fill, Grading};
pub use graded_shaped::graded_shaped_fill;
pub use order::{morton_order, ParticleOrder};
pub use shaped::shaped_lattice;

/// Bytes per particle of a default solve at $\kappa = 1.3$, measured end to end with the full
/// scheme: `anisph solve cases/deck_2d.toml --n N` peaks at 1.71 GB for 10⁶ particles and
/// 15.9 GiB for 10⁷ (deviatoric part factored; 2.3 GB and 21.1 GiB multiplied out, which
/// `--deviatoric assembled` and the direct solver need), `cases/cube_3d.toml --n 99` at 5.6 GB
/// (docs/performance.md); 1D is small beside them. An estimate, not a bound.
const BYTES_PER_PARTICLE: [f64; 3] = [600.0, 1800.0, 6000.0];

/// The memory a run on `particles` particles is estimated to need: the measured bytes per
/// particle of its dimension, times $(\kappa/1.3)^D$ (neighbours grow as $\kappa^D$).
pub fn estimated_bytes<const D: usize>(particles: usize, kappa: f64) -> f64 {
    particles as f64 * BYTES_PER_PARTICLE[D - 1] * (kappa / 1.3).max(1.0).powi(D as i32)
}

/// Refuses a run whose estimated memory ([`estimated_bytes`]) exceeds what the machine has
/// available, before anything is allocated (`anisph --no-memory-check` turns it off).
///
/// # Errors
/// [`crate::Error::InsufficientMemory`] with both numbers.
pub fn check_memory<const D: usize>(particles: usize, kappa: f64) -> crate::Result<()> {
    let needed = estimated_bytes::<D>(particles, kappa);
    match crate::memory::short_of(needed) {
        Some(available) => Err(crate::Error::InsufficientMemory {
            particles,
            needed: needed / 1e9,
            available: available as f64 / 1e9,
        }),
        None => Ok(()),
    }
}

use crate::geometry::{Aabb, Point};

/// The role of a particle in the linear system.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ParticleKind {
    /// Unknown pressure, the PDE holds here.
    Interior,
    /// Pressure prescribed (Dirichlet data).
    Dirichlet,
    /// A boundary particle whose row is a Neumann or Robin condition
    /// $\alpha p + \beta\, n\cdot M\nabla p = \gamma$ (an unknown of the system).
    Flux,
}

impl ParticleKind {
    /// The integer code written to output files: 0 interior, 1 Dirichlet, 2 flux.
    pub fn code(self) -> i64 {
        match self {
            ParticleKind::Interior => 0,
            ParticleKind::Dirichlet => 1,
            ParticleKind::Flux => 2,
        }
    }
}

/// A particle cloud in `D` dimensions.
///
/// Face tags are bit masks: bit `2k` is the face `x_k = min_k`, bit `2k + 1` the face
/// `x_k = max_k` of the domain box; interior particles have tag 0.
#[derive(Clone, Debug)]
pub struct ParticleCloud<const D: usize> {
    /// Positions $r_I$.
    pub positions: Vec<Point<D>>,
    /// Volumes $V_I$.
    pub volumes: Vec<f64>,
    /// Kinds (interior, Dirichlet or flux).
    pub kinds: Vec<ParticleKind>,
    /// Boundary face bit masks.
    pub faces: Vec<u8>,
    /// The domain box.
    pub domain: Aabb<D>,
    /// Mean particle spacing $\Delta x$.
    pub spacing: f64,
    /// Smoothing length $h = \kappa \Delta x$; on a graded cloud the largest of the particles'
    /// own.
    pub smoothing_length: f64,
    /// A graded cloud's smoothing lengths, one per particle ($h_I = \kappa\,\Delta x(r_I)$,
    /// [`graded_fill`]); a pair uses $h_{IJ} = (h_I + h_J)/2$ ([`ParticleCloud::pair_smoothing_length`]).
    /// `None`: every particle has `smoothing_length`.
    pub smoothing_lengths: Option<Vec<f64>>,
    /// The boundary of a domain that is not a box ([`shaped_lattice`]): part names (bit `k` of
    /// a face tag is part `k`), each particle's normal and surface measure. `None`: the face
    /// tags are the box's faces.
    pub surface: Option<Surface<D>>,
}

/// The boundary of a shaped cloud, per particle (zero for interior particles).
#[derive(Clone, Debug, PartialEq)]
pub struct Surface<const D: usize> {
    /// Names of the boundary parts.
    pub names: Vec<String>,
    /// Outward unit normals.
    pub normals: Vec<crate::geometry::Vector<D>>,
    /// Length (2D) or area (3D) each boundary particle stands for.
    pub areas: Vec<f64>,
}

impl<const D: usize> Surface<D> {
    /// The surface of a cloud of `total` particles whose first are the `boundary` samples
    /// of `geometry` (the others interior: zero normals and measures).
    pub(crate) fn of_boundary(
        geometry: &crate::domain::Geometry<D>,
        boundary: &[crate::domain::BoundarySample<D>],
        total: usize,
    ) -> Self {
        let nb = boundary.len();
        Self {
            names: geometry.names().to_vec(),
            normals: (0..total)
                .map(|i| if i < nb { boundary[i].normal } else { [0.0; D] })
                .collect(),
            areas: (0..total)
                .map(|i| if i < nb { boundary[i].area } else { 0.0 })
                .collect(),
        }
    }
}

impl<const D: usize> ParticleCloud<D> {
    /// Number of particles.
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    /// True if there are no particles.
    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    /// True if particle `i` is an unknown of the linear system (interior or flux).
    #[inline]
    pub fn is_unknown(&self, i: usize) -> bool {
        self.kinds[i] != ParticleKind::Dirichlet
    }

    /// Indices of the interior particles (where the PDE holds), ascending.
    pub fn interior(&self) -> Vec<usize> {
        (0..self.len())
            .filter(|&i| self.kinds[i] == ParticleKind::Interior)
            .collect()
    }

    /// Indices of the unknowns of the linear system (interior and flux particles), ascending.
    pub fn unknowns(&self) -> Vec<usize> {
        (0..self.len()).filter(|&i| self.is_unknown(i)).collect()
    }

    /// $\kappa = h / \Delta x$.
    pub fn kappa(&self) -> f64 {
        self.smoothing_length / self.spacing
    }

    /// Particle `i`'s own smoothing length $h_I$.
    #[inline]
    pub fn smoothing_length_of(&self, i: usize) -> f64 {
        match &self.smoothing_lengths {
            Some(h) => h[i],
            None => self.smoothing_length,
        }
    }

    /// Particle `i`'s own spacing $\Delta x_I = h_I / \kappa$.
    #[inline]
    pub fn spacing_of(&self, i: usize) -> f64 {
        match &self.smoothing_lengths {
            Some(h) => h[i] / self.kappa(),
            None => self.spacing,
        }
    }

    /// The smoothing length of the pair $(I, J)$: $h_{IJ} = (h_I + h_J)/2$, symmetric, and
    /// exactly `smoothing_length` on a cloud that is not graded.
    #[inline]
    pub fn pair_smoothing_length(&self, i: usize, j: usize) -> f64 {
        match &self.smoothing_lengths {
            Some(h) => 0.5 * (h[i] + h[j]),
            None => self.smoothing_length,
        }
    }

    /// The neighbour list of the kernel whose support is `support` smoothing lengths: the
    /// pairs closer than `support` $\cdot\, h_{IJ}$.
    pub fn neighbours(&self, support: f64) -> crate::neighbours::NeighbourList {
        let all = crate::neighbours::cell_grid(&self.positions, support * self.smoothing_length);
        match &self.smoothing_lengths {
            None => all,
            Some(_) => all.filtered(|i, j| {
                crate::geometry::norm(&crate::geometry::sub(
                    &self.positions[j],
                    &self.positions[i],
                )) < support * self.pair_smoothing_length(i, j)
            }),
        }
    }
}

/// Names of the faces of a box, in tag-bit order: 2D `left right bottom top`, 3D adds
/// `back front` (z), 1D `left right`.
pub fn face_name(bit: usize) -> &'static str {
    ["left", "right", "bottom", "top", "back", "front"][bit]
}

/// True if `name` is a face of a `dimension`-dimensional box ([`face_name`]).
pub fn is_face_name(dimension: usize, name: &str) -> bool {
    (0..2 * dimension).any(|bit| face_name(bit) == name)
}
