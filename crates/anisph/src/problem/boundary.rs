//! Boundary conditions per face of the domain box: Dirichlet, Neumann and Robin (docs/method.md §8).
//!
//! Signs: $n$ is the outward unit normal of the face and $u = -M\nabla p$ the flux, so
//! - Dirichlet: $p = p_D$;
//! - Neumann: $-n\cdot M\nabla p = q$ (the outward normal flux $q = u\cdot n$);
//! - Robin: $\alpha p + \beta\, n\cdot M\nabla p = \gamma$.
//!
//! A boundary particle on several faces (an edge or a corner) is Dirichlet if any of its faces
//! is; otherwise its row is the sum of its faces' rows (for data derived from an exact solution
//! that sum holds exactly). Data left out are derived from the exact solution when there is one.

use super::expr::{Compiled, Expr};
use super::ManufacturedSolution;
use crate::cloud::{face_name, ParticleCloud, ParticleKind};
use crate::error::{Error, Result};
use crate::geometry::Vector;

/// The condition on one face.
#[derive(Clone, Debug)]
pub enum FaceCondition {
    /// $p = p_D$: this formula, or (`None`) the problem's Dirichlet data.
    Dirichlet(Option<Expr>),
    /// $-n\cdot M\nabla p = q$: this formula for $q$, or (`None`) derived from the exact solution.
    Neumann(Option<Expr>),
    /// $\alpha p + \beta\, n\cdot M\nabla p = \gamma$; `gamma` `None`: derived from the exact
    /// solution.
    Robin {
        /// $\alpha$.
        alpha: f64,
        /// $\beta$.
        beta: f64,
        /// $\gamma$.
        gamma: Option<Expr>,
    },
}

impl FaceCondition {
    /// `dirichlet`, `neumann` or `robin`.
    pub fn name(&self) -> &'static str {
        match self {
            FaceCondition::Dirichlet(_) => "dirichlet",
            FaceCondition::Neumann(_) => "neumann",
            FaceCondition::Robin { .. } => "robin",
        }
    }
}

/// One condition per boundary part, in face-tag bit order: the faces of a box (`left right
/// bottom top back front`, see [`face_name`]) or the named parts of a shaped domain
/// ([`crate::domain::Geometry::names`]).
#[derive(Clone, Debug)]
pub struct BoundaryConditions {
    faces: Vec<FaceCondition>,
    names: Vec<String>,
}

/// The row of a flux (Neumann or Robin) particle: $\alpha p + b\cdot M\nabla p = \gamma$ with
/// $b = \sum_f \beta_f n_f$ over the particle's faces.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FluxRow<const D: usize> {
    /// The particle.
    pub particle: usize,
    /// $\alpha$ (0 for Neumann).
    pub alpha: f64,
    /// $b = \sum_f \beta_f n_f$.
    pub normal: Vector<D>,
    /// $\gamma$.
    pub gamma: f64,
}

/// The boundary data of one cloud.
#[derive(Clone, Debug, Default)]
pub struct SampledBoundary<const D: usize> {
    /// One row per flux particle, ascending particle order.
    pub rows: Vec<FluxRow<D>>,
    /// The boundary parts, in face-tag bit order.
    pub parts: Vec<SampledPart<D>>,
    /// $\oint |q|\,dS$ over the Neumann parts (the scale of [`SampledBoundary::outflow`]).
    pub outflow_abs: f64,
}

impl<const D: usize> SampledBoundary<D> {
    /// $\oint q\,dS$ over the Neumann parts (surface quadrature on their flux particles).
    pub fn outflow(&self) -> f64 {
        self.parts.iter().filter_map(|p| p.prescribed).sum()
    }
}

/// One boundary part as the particles see it: its surface quadrature, and on a Neumann part
/// the outflow its datum prescribes.
#[derive(Clone, Debug, PartialEq)]
pub struct SampledPart<const D: usize> {
    /// Its name: a face of the box or a part of a shaped domain.
    pub name: String,
    /// Its condition: `dirichlet`, `neumann` or `robin`.
    pub condition: &'static str,
    /// The boundary particles on it (ascending), each with its surface weight and the part's
    /// outward unit normal there ([`face_areas`]).
    pub quadrature: Vec<(usize, f64, Vector<D>)>,
    /// $\oint q\,dS$ over its flux particles on a Neumann part; `None` on the others.
    pub prescribed: Option<f64>,
}

impl<const D: usize> SampledPart<D> {
    /// $\oint u\cdot n\,dS$ of `velocity` (one vector per particle) by the part's quadrature:
    /// the flux out of the domain through this part.
    pub fn outflow(&self, velocity: &[Vector<D>]) -> f64 {
        let un = |&(i, w, n): &(usize, f64, Vector<D>)| {
            w * (0..D).map(|k| n[k] * velocity[i][k]).sum::<f64>()
        };
        self.quadrature.iter().map(un).sum()
    }

    /// The surface weight of particle `i` on this part (0 off it).
    fn weight(&self, i: usize) -> f64 {
        self.quadrature
            .binary_search_by_key(&i, |q| q.0)
            .map_or(0.0, |k| self.quadrature[k].1)
    }
}

impl BoundaryConditions {
    /// Dirichlet on every face of a `dimension`-dimensional box.
    pub fn all_dirichlet(dimension: usize) -> Self {
        Self::new(vec![FaceCondition::Dirichlet(None); 2 * dimension])
    }

    /// One condition per face, in face-tag order.
    ///
    /// # Panics
    /// If `faces` is empty or longer than 6, or of odd length.
    pub fn new(faces: Vec<FaceCondition>) -> Self {
        assert!(
            !faces.is_empty() && faces.len() <= 6 && faces.len().is_multiple_of(2),
            "BoundaryConditions::new: one condition per face"
        );
        let names = (0..faces.len()).map(|b| face_name(b).to_string()).collect();
        Self { faces, names }
    }

    /// One condition per named part of a shaped domain, in the order of its names.
    ///
    /// # Panics
    /// If there are no parts or more than [`crate::domain::MAX_PARTS`].
    pub fn named(parts: Vec<(String, FaceCondition)>) -> Self {
        assert!(
            !parts.is_empty() && parts.len() <= crate::domain::MAX_PARTS,
            "BoundaryConditions::named: one condition per part"
        );
        let (names, faces) = parts.into_iter().unzip();
        Self { faces, names }
    }

    /// The part names, in bit order.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// The condition on face `bit`.
    pub fn face(&self, bit: usize) -> &FaceCondition {
        &self.faces[bit]
    }

    /// True if no face is Dirichlet and no face is Robin with $\alpha \ne 0$: the pressure is
    /// fixed only up to a constant.
    pub fn is_pure_neumann(&self) -> bool {
        self.faces.iter().all(|f| match f {
            FaceCondition::Neumann(_) => true,
            FaceCondition::Robin { alpha, .. } => *alpha == 0.0,
            FaceCondition::Dirichlet(_) => false,
        })
    }

    /// Checks that every datum left out can be derived (an exact solution exists) and that
    /// Robin coefficients are usable.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming the face.
    pub fn validate(&self, has_exact: bool) -> Result<()> {
        for (bit, f) in self.faces.iter().enumerate() {
            let what = format!("boundary.{}", self.names[bit]);
            match f {
                FaceCondition::Neumann(None) if !has_exact => {
                    return Err(Error::parameter(
                        what,
                        "neumann needs the flux q as a formula, e.g. { neumann = \"0\" } (there is no exact solution to derive it from)",
                    ))
                }
                FaceCondition::Robin { alpha, beta, gamma } => {
                    if !(alpha.is_finite() && beta.is_finite()) || *beta == 0.0 {
                        return Err(Error::parameter(
                            what,
                            format!("robin needs finite alpha and a non-zero beta (beta = 0 is Dirichlet), got alpha = {alpha}, beta = {beta}"),
                        ));
                    }
                    if gamma.is_none() && !has_exact {
                        return Err(Error::parameter(
                            what,
                            "robin needs gamma as a formula (there is no exact solution to derive it from)",
                        ));
                    }
                }
                _ => {}
            }
        }
        Ok(())
    }

    /// Sets the kind of every boundary particle of `cloud` that lies on a face of the box:
    /// Dirichlet if any of its faces is Dirichlet, else flux. Interior particles and boundary
    /// particles on no face stay as they are.
    ///
    /// # Panics
    /// If the conditions are not for dimension `D`.
    pub fn apply<const D: usize>(&self, cloud: &mut ParticleCloud<D>) {
        self.check_parts(cloud);
        for i in 0..cloud.len() {
            let tag = cloud.faces[i];
            if cloud.kinds[i] == ParticleKind::Interior {
                continue;
            }
            if let Some(kind) = self.kind_on_faces(tag) {
                cloud.kinds[i] = kind;
            }
        }
    }

    /// The kind of a boundary particle with face tag `tag`: Dirichlet if any of its faces is,
    /// else flux; `None` on no face.
    fn kind_on_faces(&self, tag: u8) -> Option<ParticleKind> {
        let on = |b: &usize| tag & (1 << b) != 0;
        let mut faces = (0..self.faces.len()).filter(on).peekable();
        faces.peek()?;
        match faces.any(|b| matches!(self.faces[b], FaceCondition::Dirichlet(_))) {
            true => Some(ParticleKind::Dirichlet),
            false => Some(ParticleKind::Flux),
        }
    }

    /// Checks the kinds a point file gave against these conditions, where `apply` would
    /// assign them: a particle on a face of the box is Dirichlet if any of its faces is, else
    /// flux, and a flux particle must lie on a face (its condition is that face's).
    ///
    /// # Errors
    /// [`Error::BoundaryKind`] naming the first particle that disagrees and how many do.
    ///
    /// # Panics
    /// If the conditions are not for dimension `D`.
    pub fn check_kinds<const D: usize>(&self, cloud: &ParticleCloud<D>) -> Result<()> {
        self.check_parts(cloud);
        let mut first = None;
        let mut count = 0;
        for i in 0..cloud.len() {
            if let Some(reason) = self.kind_disagreement(cloud.kinds[i], cloud.faces[i]) {
                count += 1;
                first.get_or_insert((i, reason));
            }
        }
        match first {
            None => Ok(()),
            Some((particle, reason)) => Err(Error::BoundaryKind {
                particle,
                position: cloud.positions[particle].to_vec(),
                given: kind_name(cloud.kinds[particle]),
                reason,
                count,
            }),
        }
    }

    /// Why `kind` cannot be the kind of a particle with face tag `tag` ([`Self::kind_on_faces`]
    /// is the one it can be), if it cannot.
    fn kind_disagreement(&self, kind: ParticleKind, tag: u8) -> Option<String> {
        let names = |dirichlet: bool| {
            (0..self.faces.len())
                .filter(|b| tag & (1 << b) != 0)
                .filter(|&b| !dirichlet || matches!(self.faces[b], FaceCondition::Dirichlet(_)))
                .map(|b| format!("`{}`", self.names[b]))
                .collect::<Vec<_>>()
                .join(", ")
        };
        match (kind, self.kind_on_faces(tag)) {
            (ParticleKind::Interior, _) | (ParticleKind::Dirichlet, None) => None,
            (given, Some(expected)) if given == expected => None,
            (ParticleKind::Flux, None) => Some(
                "it lies on no face of the bounding box (nor on a part named in a `boundary` column), and a flux particle takes its condition from its part in [boundary]: mark it 1 (dirichlet), or name its part and its normal in `boundary` and `nx, ny[, nz]` columns".into(),
            ),
            (ParticleKind::Flux, Some(_)) => Some(format!(
                "it lies on {}, which [boundary] makes dirichlet (a particle with a Dirichlet face is Dirichlet): mark it 1 (dirichlet), or give the face a neumann or robin condition",
                names(true)
            )),
            (_, Some(_)) => {
                let first = (0..self.faces.len()).find(|b| tag & (1 << b) != 0);
                Some(format!(
                    "it lies only on {}, whose condition in [boundary] is {}: mark it 2 (flux), or make the face dirichlet",
                    names(false),
                    first.map_or("", |b| self.faces[b].name())
                ))
            }
        }
    }

    /// Overwrites `dirichlet` at Dirichlet particles whose face has its own formula (the first
    /// such face in tag order), and builds the flux rows and the Neumann outflow.
    ///
    /// # Errors
    /// [`Error::NotFinite`] for a datum that evaluates to NaN or infinity, naming the particle.
    pub fn sample<const D: usize>(
        &self,
        cloud: &ParticleCloud<D>,
        exact: Option<&ManufacturedSolution<D>>,
        dirichlet: &mut [f64],
    ) -> Result<SampledBoundary<D>> {
        let data = CompiledData::new(self, exact);
        let mut out = SampledBoundary {
            parts: self.sample_parts(cloud),
            ..SampledBoundary::default()
        };
        for i in 0..cloud.len() {
            let tag = cloud.faces[i];
            let x = &cloud.positions[i];
            let faces = (0..self.faces.len()).filter(|b| tag & (1 << b) != 0);
            match cloud.kinds[i] {
                ParticleKind::Interior => {}
                ParticleKind::Dirichlet => {
                    let own = faces
                        .filter(|&b| matches!(self.faces[b], FaceCondition::Dirichlet(_)))
                        .find_map(|b| data.faces[b].as_ref());
                    if let Some(e) = own {
                        dirichlet[i] = finite(e.eval(x), "Dirichlet data", i, x)?;
                    }
                }
                ParticleKind::Flux => {
                    let mut row = FluxRow {
                        particle: i,
                        alpha: 0.0,
                        normal: [0.0; D],
                        gamma: 0.0,
                    };
                    for b in faces {
                        if let Some(q) = self.add_face_row(cloud, &data, b, i, x, &mut row)? {
                            let part = &mut out.parts[b];
                            let w = part.weight(i);
                            *part.prescribed.get_or_insert(0.0) += w * q;
                            out.outflow_abs += w * q.abs();
                        }
                    }
                    out.rows.push(row);
                }
            }
        }
        Ok(out)
    }

    /// Every part's name, condition and surface quadrature; the Neumann parts' prescribed
    /// outflow starts at 0.
    fn sample_parts<const D: usize>(&self, cloud: &ParticleCloud<D>) -> Vec<SampledPart<D>> {
        (0..self.faces.len())
            .map(|b| SampledPart {
                name: self.names[b].clone(),
                condition: self.faces[b].name(),
                quadrature: face_areas(cloud, b)
                    .into_iter()
                    .map(|(i, w)| (i, w, normal(cloud, b, i)))
                    .collect(),
                prescribed: matches!(self.faces[b], FaceCondition::Neumann(_)).then_some(0.0),
            })
            .collect()
    }

    /// Adds face `b`'s condition at flux particle `i` (at `x`) to its row; returns the
    /// outward flux $q$ of a Neumann face.
    fn add_face_row<const D: usize>(
        &self,
        cloud: &ParticleCloud<D>,
        data: &CompiledData,
        b: usize,
        i: usize,
        x: &[f64; D],
        row: &mut FluxRow<D>,
    ) -> Result<Option<f64>> {
        let n = normal(cloud, b, i);
        // n . M grad p of the exact solution, = -n . u
        let exact_flux = || {
            let u = data.velocity.as_ref().expect("validated: exact solution");
            -(0..D).map(|k| n[k] * u[k].eval(x)).sum::<f64>()
        };
        let own = data.faces[b].as_ref().map(|e| e.eval(x));
        match &self.faces[b] {
            FaceCondition::Dirichlet(_) => unreachable!("flux particle on a Dirichlet face"),
            FaceCondition::Neumann(_) => {
                let q = finite(own.unwrap_or_else(|| -exact_flux()), "Neumann flux", i, x)?;
                for k in 0..D {
                    row.normal[k] += n[k];
                }
                row.gamma -= q;
                Ok(Some(q))
            }
            FaceCondition::Robin { alpha, beta, .. } => {
                let g = own.unwrap_or_else(|| {
                    let p = data.pressure.as_ref().expect("validated: exact solution");
                    alpha * p.eval(x) + beta * exact_flux()
                });
                row.alpha += alpha;
                for k in 0..D {
                    row.normal[k] += beta * n[k];
                }
                row.gamma += finite(g, "Robin data", i, x)?;
                Ok(None)
            }
        }
    }
}

/// The formulas the boundary data need, compiled once per sampling ([`Expr::compile`]).
struct CompiledData {
    /// Per face: its own formula (`p_D`, `q` or `gamma`), if it has one.
    faces: Vec<Option<Compiled>>,
    /// The exact pressure and velocity, if there is an exact solution.
    pressure: Option<Compiled>,
    velocity: Option<Vec<Compiled>>,
}

impl CompiledData {
    fn new<const D: usize>(
        bc: &BoundaryConditions,
        exact: Option<&ManufacturedSolution<D>>,
    ) -> Self {
        let faces = bc
            .faces
            .iter()
            .map(|f| match f {
                FaceCondition::Dirichlet(e) | FaceCondition::Neumann(e) => e.as_ref(),
                FaceCondition::Robin { gamma, .. } => gamma.as_ref(),
            })
            .map(|e| e.map(Expr::compile))
            .collect();
        Self {
            faces,
            pressure: exact.map(|e| e.pressure.compile()),
            velocity: exact.map(|e| e.velocity.iter().map(Expr::compile).collect()),
        }
    }
}

/// A kind as the `kind` column spells it.
fn kind_name(kind: ParticleKind) -> String {
    match kind {
        ParticleKind::Interior => "0 (interior)",
        ParticleKind::Dirichlet => "1 (dirichlet)",
        ParticleKind::Flux => "2 (flux)",
    }
    .into()
}

impl BoundaryConditions {
    /// The conditions are for `cloud`'s parts: its box faces, or its surface's names.
    fn check_parts<const D: usize>(&self, cloud: &ParticleCloud<D>) {
        match &cloud.surface {
            Some(s) => assert_eq!(s.names, self.names, "boundary conditions: part names"),
            None => assert_eq!(self.faces.len(), 2 * D, "boundary conditions: dimension"),
        }
    }
}

/// The outward unit normal of part `b` at particle `i`: the particle's own on a shaped cloud,
/// the face's on a box.
fn normal<const D: usize>(cloud: &ParticleCloud<D>, b: usize, i: usize) -> [f64; D] {
    match &cloud.surface {
        Some(s) => s.normals[i],
        None => {
            let mut n = [0.0; D];
            n[b / 2] = if b.is_multiple_of(2) { -1.0 } else { 1.0 };
            n
        }
    }
}

fn finite<const D: usize>(v: f64, field: &str, particle: usize, x: &[f64; D]) -> Result<f64> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(Error::NotFinite {
            field: field.to_string(),
            particle,
            position: x.to_vec(),
            value: v,
        })
    }
}

/// The particles on part `bit` (ascending) with their surface quadrature weights: on a shaped
/// cloud the measures of its surface samples; on a box, where the face's particles form a
/// tensor grid (lattices, and the smooth map, which leaves the boundary lattice in place) the
/// weights are the product trapezoid rule; otherwise $2V_B/\Delta x$ (exact for half-cell
/// boundary volumes).
pub fn face_areas<const D: usize>(cloud: &ParticleCloud<D>, bit: usize) -> Vec<(usize, f64)> {
    let on: Vec<usize> = (0..cloud.len())
        .filter(|&i| cloud.faces[i] & (1 << bit) != 0)
        .collect();
    if let Some(s) = &cloud.surface {
        return on.into_iter().map(|i| (i, s.areas[i])).collect();
    }
    let axis = bit / 2;
    let tangential: Vec<usize> = (0..D).filter(|&k| k != axis).collect();
    let tol = 1e-9
        * cloud
            .domain
            .lengths()
            .iter()
            .fold(0.0, |a: f64, &b| a.max(b));
    // distinct coordinates along each tangential axis
    let grids: Vec<Vec<f64>> = tangential
        .iter()
        .map(|&k| {
            let mut v: Vec<f64> = on.iter().map(|&i| cloud.positions[i][k]).collect();
            v.sort_by(f64::total_cmp);
            v.dedup_by(|a, b| (*a - *b).abs() <= tol);
            v
        })
        .collect();
    let cells: usize = grids.iter().map(Vec::len).product();
    let grid_ok = cells == on.len() && grids.iter().all(|g| g.len() >= 2);
    let weight = |i: usize| {
        if grid_ok {
            tangential
                .iter()
                .zip(&grids)
                .map(|(&k, g)| trapezoid_weight(g, cloud.positions[i][k], tol))
                .product()
        } else if D == 1 {
            1.0
        } else {
            2.0 * cloud.volumes[i] / cloud.spacing
        }
    };
    on.into_iter().map(|i| (i, weight(i))).collect()
}

fn trapezoid_weight(grid: &[f64], t: f64, tol: f64) -> f64 {
    let j = grid.partition_point(|&g| g < t - tol);
    let left = if j == 0 { grid[0] } else { grid[j - 1] };
    let right = if j + 1 >= grid.len() {
        grid[grid.len() - 1]
    } else {
        grid[j + 1]
    };
    0.5 * (right - left)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cloud::{lattice, Distribution};
    use crate::geometry::Aabb;

    #[test]
    fn face_areas_sum_to_the_face_and_corners_are_flux_or_dirichlet() {
        let c = lattice(&Aabb::<2>::unit(), 10, 1.3, Distribution::Uniform).unwrap();
        for bit in 0..4 {
            let a: f64 = face_areas(&c, bit).iter().map(|q| q.1).sum();
            assert!((a - 1.0).abs() < 1e-12, "face {bit}: {a}");
        }
        let s = lattice(
            &Aabb::<3>::unit(),
            6,
            1.3,
            Distribution::Smooth { amplitude: 0.1 },
        )
        .unwrap();
        let a: f64 = face_areas(&s, 5).iter().map(|q| q.1).sum();
        assert!((a - 1.0).abs() < 1e-12, "3D top face: {a}");

        let bc = BoundaryConditions::new(vec![
            FaceCondition::Dirichlet(None),
            FaceCondition::Neumann(None),
            FaceCondition::Neumann(None),
            FaceCondition::Neumann(None),
        ]);
        let mut c = c;
        bc.apply(&mut c);
        let kind_at = |x: f64, y: f64| {
            let i = c
                .positions
                .iter()
                .position(|p| (p[0] - x).abs() < 1e-12 && (p[1] - y).abs() < 1e-12)
                .unwrap();
            c.kinds[i]
        };
        assert_eq!(kind_at(0.0, 0.0), ParticleKind::Dirichlet);
        assert_eq!(kind_at(1.0, 0.0), ParticleKind::Flux);
        assert_eq!(kind_at(0.5, 1.0), ParticleKind::Flux);
        assert_eq!(kind_at(0.5, 0.5), ParticleKind::Interior);
        assert!(!bc.is_pure_neumann());
    }
}
