//! Points, vectors, small dense matrices and the validated mobility tensor [`SymTensor`].
//!
//! Dimension is a const generic `D` (1, 2 or 3). Small matrices are plain row-major arrays
//! `[[f64; D]; D]`; the handful of operations the schemes need are written out here.

use crate::error::{Error, Result};

/// A point (or displacement) in $\mathbb{R}^D$.
pub type Point<const D: usize> = [f64; D];

/// A vector in $\mathbb{R}^D$.
pub type Vector<const D: usize> = [f64; D];

/// A dense row-major $D \times D$ matrix.
pub type Matrix<const D: usize> = [[f64; D]; D];

/// Dot product.
#[inline]
pub fn dot<const D: usize>(a: &Vector<D>, b: &Vector<D>) -> f64 {
    let mut s = 0.0;
    for k in 0..D {
        s += a[k] * b[k];
    }
    s
}

/// Difference `b - a` (the vector from `a` to `b`).
#[inline]
pub fn sub<const D: usize>(b: &Point<D>, a: &Point<D>) -> Vector<D> {
    std::array::from_fn(|k| b[k] - a[k])
}

/// Cross product (3D).
#[inline]
pub fn cross(u: &[f64; 3], v: &[f64; 3]) -> [f64; 3] {
    [
        u[1] * v[2] - u[2] * v[1],
        u[2] * v[0] - u[0] * v[2],
        u[0] * v[1] - u[1] * v[0],
    ]
}

/// The multi-index of node `idx` of a lattice with `counts[k]` nodes along axis `k`, axis 0
/// fastest.
#[inline]
pub fn lattice_index<const D: usize>(idx: usize, counts: &[usize; D]) -> [usize; D] {
    let mut rest = idx;
    std::array::from_fn(|k| {
        let i = rest % counts[k];
        rest /= counts[k];
        i
    })
}

/// Euclidean norm.
#[inline]
pub fn norm<const D: usize>(a: &Vector<D>) -> f64 {
    dot(a, a).sqrt()
}

/// Matrix–vector product $M v$.
#[inline]
pub fn mat_vec<const D: usize>(m: &Matrix<D>, v: &Vector<D>) -> Vector<D> {
    std::array::from_fn(|i| dot(&m[i], v))
}

/// The zero matrix.
#[inline]
pub fn zeros<const D: usize>() -> Matrix<D> {
    [[0.0; D]; D]
}

/// The identity matrix.
#[inline]
pub fn identity<const D: usize>() -> Matrix<D> {
    std::array::from_fn(|i| std::array::from_fn(|j| if i == j { 1.0 } else { 0.0 }))
}

/// Trace.
#[inline]
pub fn trace<const D: usize>(m: &Matrix<D>) -> f64 {
    (0..D).map(|k| m[k][k]).sum()
}

/// Inverse by Gauss–Jordan elimination with partial pivoting; `None` if a pivot is below
/// `1e-14` times the largest entry (numerically singular).
pub fn inverse<const D: usize>(m: &Matrix<D>) -> Option<Matrix<D>> {
    let scale = m
        .iter()
        .flat_map(|r| r.iter())
        .fold(0.0_f64, |a, &b| a.max(b.abs()));
    if scale == 0.0 || !scale.is_finite() {
        return None;
    }
    let mut a = *m;
    let mut inv = identity::<D>();
    for col in 0..D {
        let piv = (col..D)
            .max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))
            .unwrap_or(col);
        if a[piv][col].abs() <= 1e-14 * scale {
            return None;
        }
        a.swap(col, piv);
        inv.swap(col, piv);
        let d = a[col][col];
        for k in 0..D {
            a[col][k] /= d;
            inv[col][k] /= d;
        }
        for row in 0..D {
            if row != col {
                let f = a[row][col];
                if f != 0.0 {
                    for k in 0..D {
                        a[row][k] -= f * a[col][k];
                        inv[row][k] -= f * inv[col][k];
                    }
                }
            }
        }
    }
    Some(inv)
}

/// Eigenvalues of a symmetric matrix, ascending (cyclic Jacobi rotations).
pub fn symmetric_eigenvalues<const D: usize>(m: &Matrix<D>) -> [f64; D] {
    symmetric_eigen(m).0
}

/// Eigenvalues (ascending) and unit eigenvectors (`vectors[k]` belongs to `values[k]`) of a
/// symmetric matrix, by cyclic Jacobi rotations.
pub fn symmetric_eigen<const D: usize>(m: &Matrix<D>) -> ([f64; D], [Vector<D>; D]) {
    let mut a = *m;
    let mut v = identity::<D>(); // columns are eigenvectors
    for _sweep in 0..64 {
        let off: f64 = (0..D)
            .flat_map(|i| (0..D).filter(move |&j| j != i).map(move |j| (i, j)))
            .map(|(i, j)| a[i][j] * a[i][j])
            .sum();
        let diag: f64 = (0..D).map(|i| a[i][i] * a[i][i]).sum();
        if off <= 1e-30 * diag.max(f64::MIN_POSITIVE) {
            break;
        }
        for p in 0..D {
            for q in (p + 1)..D {
                if a[p][q] == 0.0 {
                    continue;
                }
                let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
                let t = if theta == 0.0 {
                    1.0
                } else {
                    theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt())
                };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..D {
                    let (akp, akq) = (a[k][p], a[k][q]);
                    a[k][p] = c * akp - s * akq;
                    a[k][q] = s * akp + c * akq;
                }
                for k in 0..D {
                    let (apk, aqk) = (a[p][k], a[q][k]);
                    a[p][k] = c * apk - s * aqk;
                    a[q][k] = s * apk + c * aqk;
                }
                for k in 0..D {
                    let (vkp, vkq) = (v[k][p], v[k][q]);
                    v[k][p] = c * vkp - s * vkq;
                    v[k][q] = s * vkp + c * vkq;
                }
            }
        }
    }
    let mut order: [usize; D] = std::array::from_fn(|i| i);
    order.sort_by(|&i, &j| a[i][i].total_cmp(&a[j][j]));
    let values = std::array::from_fn(|k| a[order[k]][order[k]]);
    let vectors = std::array::from_fn(|k| std::array::from_fn(|r| v[r][order[k]]));
    (values, vectors)
}

/// A symmetric positive-definite $D \times D$ tensor (the mobility $M$), validated on
/// construction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SymTensor<const D: usize> {
    m: Matrix<D>,
}

impl<const D: usize> SymTensor<D> {
    /// Validates `m` as symmetric (to `1e-12` relative) and positive definite.
    ///
    /// `particle` and `position` only name the place in the error message.
    ///
    /// # Errors
    /// [`Error::TensorNotSymmetric`] or [`Error::TensorNotSpd`] (with the eigenvalues), naming
    /// the particle and its position.
    pub fn new(m: Matrix<D>, particle: usize, position: &Point<D>) -> Result<Self> {
        let scale = m
            .iter()
            .flat_map(|r| r.iter())
            .fold(0.0_f64, |a, &b| a.max(b.abs()));
        if !m.iter().flat_map(|r| r.iter()).all(|v| v.is_finite()) {
            return Err(Error::TensorNotSpd {
                particle,
                position: position.to_vec(),
                eigenvalues: vec![f64::NAN; D],
            });
        }
        for i in 0..D {
            for j in (i + 1)..D {
                if (m[i][j] - m[j][i]).abs() > 1e-12 * scale {
                    return Err(Error::TensorNotSymmetric {
                        particle,
                        position: position.to_vec(),
                        row: i,
                        col: j,
                        upper: m[i][j],
                        lower: m[j][i],
                    });
                }
            }
        }
        let sym: Matrix<D> =
            std::array::from_fn(|i| std::array::from_fn(|j| 0.5 * (m[i][j] + m[j][i])));
        let ev = symmetric_eigenvalues(&sym);
        if ev[0] <= 1e-14 * scale || scale == 0.0 {
            return Err(Error::TensorNotSpd {
                particle,
                position: position.to_vec(),
                eigenvalues: ev.to_vec(),
            });
        }
        Ok(Self { m: sym })
    }

    /// The isotropic tensor $s I$ (`s > 0` is the caller's responsibility).
    pub fn isotropic(s: f64) -> Self {
        let mut m = identity::<D>();
        for (k, row) in m.iter_mut().enumerate() {
            row[k] = s;
        }
        Self { m }
    }

    /// The entries.
    #[inline]
    pub fn matrix(&self) -> &Matrix<D> {
        &self.m
    }

    /// The spherical mobility $m_S = \operatorname{tr} M / D$ (deck eq. 7).
    #[inline]
    pub fn spherical(&self) -> f64 {
        trace(&self.m) / D as f64
    }

    /// The deviatoric part $M_D = M - m_S I$ (traceless, sign-indefinite).
    pub fn deviatoric(&self) -> Matrix<D> {
        let s = self.spherical();
        let mut d = self.m;
        for (k, row) in d.iter_mut().enumerate() {
            row[k] -= s;
        }
        d
    }

    /// $M v$.
    #[inline]
    pub fn apply(&self, v: &Vector<D>) -> Vector<D> {
        mat_vec(&self.m, v)
    }

    /// Eigenvalues, ascending.
    pub fn eigenvalues(&self) -> [f64; D] {
        symmetric_eigenvalues(&self.m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inverse_of_3x3_is_exact() {
        let m = [[4.0, 1.0, 0.5], [1.0, 3.0, 0.2], [0.5, 0.2, 2.0]];
        let inv = inverse(&m).unwrap();
        for i in 0..3 {
            for j in 0..3 {
                let p: f64 = (0..3).map(|k| m[i][k] * inv[k][j]).sum();
                assert!((p - if i == j { 1.0 } else { 0.0 }).abs() < 1e-14);
            }
        }
        assert!(inverse(&[[1.0, 2.0], [2.0, 4.0]]).is_none());
    }

    #[test]
    fn eigenvalues_of_rotated_diagonal() {
        let (c, s) = (30f64.to_radians().cos(), 30f64.to_radians().sin());
        // R diag(1, 1/4) R^T
        let m = [
            [c * c + 0.25 * s * s, 0.75 * c * s],
            [0.75 * c * s, s * s + 0.25 * c * c],
        ];
        let ev = symmetric_eigenvalues(&m);
        assert!((ev[0] - 0.25).abs() < 1e-14 && (ev[1] - 1.0).abs() < 1e-14);
        assert!((m[0][0] - 13.0 / 16.0).abs() < 1e-15);
        assert!((m[0][1] - 3f64.sqrt() * 3.0 / 16.0).abs() < 1e-15);
        let (_, vecs) = symmetric_eigen(&m);
        // principal direction of the largest eigenvalue is (cos 30, sin 30) up to sign
        assert!((vecs[1][0].abs() - c).abs() < 1e-14 && (vecs[1][1].abs() - s).abs() < 1e-14);
        assert!(vecs[1][0] * vecs[1][1] > 0.0);
    }

    #[test]
    fn spd_validation_names_the_problem() {
        let p = [0.5, 0.5];
        assert!(SymTensor::new([[1.0, 0.0], [0.0, 0.25]], 0, &p).is_ok());
        let e = SymTensor::new([[1.0, 2.0], [2.0, 1.0]], 7, &p).unwrap_err();
        assert!(e.to_string().contains("particle 7"), "{e}");
        assert!(e.to_string().contains("-1"), "{e}");
        let e = SymTensor::new([[1.0, 0.1], [0.2, 1.0]], 3, &p).unwrap_err();
        assert!(e.to_string().contains("not symmetric"), "{e}");
    }

    #[test]
    fn spherical_deviatoric_split() {
        let t = SymTensor::new([[1.0, 0.3], [0.3, 0.25]], 0, &[0.0, 0.0]).unwrap();
        assert!((t.spherical() - 0.625).abs() < 1e-15);
        let d = t.deviatoric();
        assert!((trace(&d)).abs() < 1e-15);
        assert_eq!(d[0][1], 0.3);
    }
}

/// The per-axis minimum and maximum of `points` (infinite for no points).
pub fn bounds<const D: usize>(points: &[Point<D>]) -> (Point<D>, Point<D>) {
    let mut lo = [f64::INFINITY; D];
    let mut hi = [f64::NEG_INFINITY; D];
    for p in points {
        for k in 0..D {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    (lo, hi)
}

/// An axis-aligned box $[\text{min}, \text{max}]$.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb<const D: usize> {
    /// Lower corner.
    pub min: Point<D>,
    /// Upper corner.
    pub max: Point<D>,
}

/// Lengths a domain may have (its longest side) and the largest coordinate: the kernel
/// gradient scales as $h^{-(D+1)}$ and the norms square their values, which stay inside double
/// precision for lengths in this range.
pub const LENGTH_RANGE: std::ops::RangeInclusive<f64> = 1e-30..=1e30;

impl<const D: usize> Aabb<D> {
    /// A box from its corners.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] unless `min[k] < max[k]` (finite) on every axis, and the
    /// coordinates and the longest side lie in [`LENGTH_RANGE`].
    pub fn new(min: Point<D>, max: Point<D>) -> Result<Self> {
        for k in 0..D {
            if !(min[k].is_finite() && max[k].is_finite() && min[k] < max[k]) {
                return Err(Error::parameter(
                    "domain",
                    format!("min[{k}] = {} must be below max[{k}] = {}", min[k], max[k]),
                ));
            }
        }
        let longest = (0..D).map(|k| max[k] - min[k]).fold(0.0, f64::max);
        let farthest = (0..D)
            .map(|k| min[k].abs().max(max[k].abs()))
            .fold(0.0, f64::max);
        if !LENGTH_RANGE.contains(&longest) || farthest > *LENGTH_RANGE.end() {
            return Err(Error::parameter(
                "domain",
                format!(
                    "a box of side {longest:.1e} at coordinates up to {farthest:.1e}: anisph needs lengths and coordinates in [1e-30, 1e30] (the kernel's h^-(D+1) and the squares in its norms overflow or underflow beyond); express the coordinates in other units"
                ),
            ));
        }
        Ok(Self { min, max })
    }

    /// The unit box $\[0,1\]^D$.
    pub fn unit() -> Self {
        Self {
            min: [0.0; D],
            max: [1.0; D],
        }
    }

    /// Edge lengths.
    pub fn lengths(&self) -> Vector<D> {
        sub(&self.max, &self.min)
    }

    /// Distance from `p` to the nearest face (negative outside).
    pub fn distance_to_boundary(&self, p: &Point<D>) -> f64 {
        (0..D)
            .map(|k| (p[k] - self.min[k]).min(self.max[k] - p[k]))
            .fold(f64::INFINITY, f64::min)
    }
}
