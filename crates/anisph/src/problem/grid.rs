//! Tensor fields given as data on a regular grid of cells over a box (permeability from a
//! file: `.npy` or `.vti`, read in [`crate::io::grid`]).
//!
//! Each cell holds a scalar, the $D$ diagonal values, the $D(D+1)/2$ entries of a symmetric
//! tensor or the $D^2$ entries of a full one ([`CellLayout`]). A point takes its cell's tensor
//! ([`GridSampling::Cell`]: cell data read as what it is, piecewise constant, so the field
//! jumps at the faces where neighbouring cells differ) or the multilinear interpolation of the
//! cell-centre tensors ([`GridSampling::Linear`]; constant beyond the outermost centres). Both
//! keep every tensor symmetric positive definite: interpolation weights are non-negative.

use crate::error::{Error, Result};
use crate::geometry::{Matrix, Point, SymTensor};

/// How a cell's numbers make its tensor.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CellLayout {
    /// One value $k$: $M = kI$.
    Scalar,
    /// $D$ values $k_x, k_y[, k_z]$: $M = \operatorname{diag}(k)$ (SPE10's layout).
    Diagonal,
    /// $D(D+1)/2$ values in VTK's order: 2D $xx, yy, xy$; 3D $xx, yy, zz, xy, yz, xz$.
    Symmetric,
    /// $D^2$ values, row-major (checked symmetric).
    Full,
}

impl CellLayout {
    /// The layout of `components` numbers per cell in dimension `d`, if one has that many.
    pub fn from_components(d: usize, components: usize) -> Option<Self> {
        match components {
            1 => Some(Self::Scalar),
            c if d > 1 && c == d => Some(Self::Diagonal),
            c if d > 1 && c == d * (d + 1) / 2 => Some(Self::Symmetric),
            c if d > 1 && c == d * d => Some(Self::Full),
            _ => None,
        }
    }

    /// The name used in messages.
    pub fn name(self) -> &'static str {
        match self {
            Self::Scalar => "scalar",
            Self::Diagonal => "diagonal",
            Self::Symmetric => "symmetric",
            Self::Full => "full",
        }
    }

    /// The matrix of one cell's values `v`.
    fn matrix<const D: usize>(self, v: &[f64]) -> Matrix<D> {
        let mut m = [[0.0; D]; D];
        match self {
            Self::Scalar => (0..D).for_each(|k| m[k][k] = v[0]),
            Self::Diagonal => (0..D).for_each(|k| m[k][k] = v[k]),
            Self::Full => (0..D * D).for_each(|k| m[k / D][k % D] = v[k]),
            Self::Symmetric => {
                (0..D).for_each(|k| m[k][k] = v[k]);
                for (k, &(i, j)) in off_diagonal_pairs(D).iter().enumerate() {
                    m[i][j] = v[D + k];
                    m[j][i] = v[D + k];
                }
            }
        }
        m
    }

    /// The values of `m` in this layout (the inverse of reading them).
    ///
    /// # Errors
    /// The layout cannot hold `m`: off-diagonal entries for `diagonal`, unequal diagonal
    /// entries for `scalar` (beyond a relative $10^{-12}$).
    pub fn values<const D: usize>(self, m: &Matrix<D>) -> std::result::Result<Vec<f64>, String> {
        let scale = m.iter().flatten().fold(0.0_f64, |a, v| a.max(v.abs()));
        let off_zero = (0..D)
            .flat_map(|i| (0..D).filter(move |&j| j != i).map(move |j| (i, j)))
            .all(|(i, j)| m[i][j].abs() <= 1e-12 * scale);
        match self {
            Self::Scalar
                if off_zero && (0..D).all(|k| (m[k][k] - m[0][0]).abs() <= 1e-12 * scale) =>
            {
                Ok(vec![m[0][0]])
            }
            Self::Scalar => Err(format!(
                "{m:?} is not a multiple of the identity: write it as `symmetric`"
            )),
            Self::Diagonal if off_zero => Ok((0..D).map(|k| m[k][k]).collect()),
            Self::Diagonal => Err(format!("{m:?} is not diagonal: write it as `symmetric`")),
            Self::Symmetric => Ok((0..D)
                .map(|k| m[k][k])
                .chain(off_diagonal_pairs(D).iter().map(|&(i, j)| m[i][j]))
                .collect()),
            Self::Full => Ok(m.iter().flatten().copied().collect()),
        }
    }
}

impl std::str::FromStr for CellLayout {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        [Self::Scalar, Self::Diagonal, Self::Symmetric, Self::Full]
            .into_iter()
            .find(|l| l.name() == s)
            .ok_or_else(|| {
                Error::parameter(
                    "layout",
                    format!("unknown layout `{s}` (expected scalar, diagonal, symmetric or full)"),
                )
            })
    }
}

/// The off-diagonal entries a symmetric layout lists after the diagonal, in VTK's order:
/// $xy$ (2D); $xy, yz, xz$ (3D).
fn off_diagonal_pairs(d: usize) -> &'static [(usize, usize)] {
    match d {
        2 => &[(0, 1)],
        3 => &[(0, 1), (1, 2), (0, 2)],
        _ => &[],
    }
}

/// How a point takes its value from the cells.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum GridSampling {
    /// The tensor of the cell that holds the point (the default).
    #[default]
    Cell,
    /// Multilinear interpolation between the cell centres.
    Linear,
}

/// Cell values on a grid, before they become tensors.
#[derive(Clone, Debug)]
pub struct CellValues<const D: usize> {
    /// The file (or other origin) named in errors.
    pub name: String,
    /// Cells per axis.
    pub cells: [usize; D],
    /// The grid's box.
    pub min: Point<D>,
    /// The grid's box.
    pub max: Point<D>,
    /// What each cell's numbers are.
    pub layout: CellLayout,
    /// The numbers, cell by cell with $x$ fastest, then $y$, then $z$.
    pub values: Vec<f64>,
}

/// How the cells' tensors are turned: $M = R\,M_{\text{cell}}\,R^T$.
#[derive(Clone, Debug)]
pub enum CellRotation<const D: usize> {
    /// The same $R$ for every cell (`angle` / `angles`).
    Uniform(Matrix<D>),
    /// One $R$ per cell, in cell order (an orientation grid, see [`orientation`]).
    PerCell(Vec<Matrix<D>>),
}

/// The rotation of a cell from its orientation values: in 2D one angle (degrees,
/// counterclockwise from $x$: the cell's first axis turned by it, as `angle`); in 3D the dip
/// and the azimuth (degrees) of the bedding: $R = [\,s \mid v \mid n\,]$ with the strike
/// $s = (\cos a, -\sin a, 0)$, the down-dip direction $v = (\sin a\cos d, \cos a\cos d,
/// -\sin d)$ and the normal $n = (\sin a \sin d, \cos a \sin d, \cos d)$, the azimuth $a$
/// being the direction the layer descends towards, clockwise from $+y$ (north) to $+x$ (east),
/// and the dip $d$ in $[0°, 90°]$ from the horizontal. So a cell's $(k_x, k_y, k_z)$ are
/// along the strike, down the dip and across the layer; dip 0 is no rotation.
///
/// # Errors
/// A message for the wrong number of values, a value that is not finite or a dip outside
/// $[0°, 90°]$.
pub fn orientation<const D: usize>(values: &[f64]) -> std::result::Result<Matrix<D>, String> {
    if let Some(v) = values.iter().find(|v| !v.is_finite()) {
        return Err(format!(
            "the orientation {values:?} holds {v}: every value must be a finite number"
        ));
    }
    let mut r = [[0.0; D]; D];
    match (D, values) {
        (2, [angle]) => {
            let (s, c) = angle.to_radians().sin_cos();
            r[0] = std::array::from_fn(|j| [c, -s][j]);
            r[1] = std::array::from_fn(|j| [s, c][j]);
        }
        (3, [dip, azimuth]) => {
            if !(0.0..=90.0).contains(dip) {
                return Err(format!("the dip {dip} is outside [0, 90] degrees"));
            }
            let (sd, cd) = dip.to_radians().sin_cos();
            let (sa, ca) = azimuth.to_radians().sin_cos();
            let columns = [
                [ca, -sa, 0.0],
                [sa * cd, ca * cd, -sd],
                [sa * sd, ca * sd, cd],
            ];
            for (i, row) in r.iter_mut().enumerate() {
                *row = std::array::from_fn(|j| columns[j][i]);
            }
        }
        _ => {
            return Err(format!(
                "{} orientation value(s) per cell: {}",
                values.len(),
                match D {
                    2 => "a 2D cell takes 1 (its angle in degrees)",
                    3 => "a 3D cell takes 2 (dip and azimuth in degrees)",
                    _ => "a 1D medium has no orientation",
                }
            ))
        }
    }
    Ok(r)
}

/// A tensor field on a grid of cells.
#[derive(Clone, Debug)]
pub struct GridTensor<const D: usize> {
    name: String,
    cells: [usize; D],
    min: Point<D>,
    width: [f64; D],
    sampling: GridSampling,
    layout: CellLayout,
    tensors: Vec<Matrix<D>>,
}

impl<const D: usize> GridTensor<D> {
    /// The field of `data`, each cell's tensor turned by `rotation` ($R M R^T$) if given.
    ///
    /// # Errors
    /// [`Error::Config`] naming the file and the cell: a value that is not finite, a tensor
    /// that is not symmetric or not positive definite; the wrong number of values.
    pub fn new(
        data: CellValues<D>,
        sampling: GridSampling,
        rotation: Option<CellRotation<D>>,
    ) -> Result<Self> {
        let bad = |m: String| Error::Config {
            location: data.name.clone(),
            message: m,
        };
        let count: usize = data.cells.iter().product();
        let per = data.values.len() / count.max(1);
        if count == 0 || data.values.len() != count * per {
            return Err(bad(format!(
                "{} values for {count} cells",
                data.values.len()
            )));
        }
        if let Some(CellRotation::PerCell(r)) = &rotation {
            if r.len() != count {
                return Err(bad(format!(
                    "{} cell orientations for {count} cells",
                    r.len()
                )));
            }
        }
        let mut tensors = Vec::with_capacity(count);
        for (c, v) in data.values.chunks_exact(per).enumerate() {
            let index = cell_index(c, &data.cells);
            if let Some(k) = v.iter().position(|x| !x.is_finite()) {
                return Err(bad(format!(
                    "cell {index:?}: value {k} is {} (every value must be a finite number)",
                    v[k]
                )));
            }
            let mut m = data.layout.matrix::<D>(v);
            match &rotation {
                Some(CellRotation::Uniform(r)) => m = rotated(r, &m),
                Some(CellRotation::PerCell(r)) => m = rotated(&r[c], &m),
                None => {}
            }
            SymTensor::new(m, c, &[0.0; D]).map_err(|e| {
                let e = e.to_string();
                let why = e.split_once(" is ").map_or(e.as_str(), |(_, w)| w);
                bad(format!(
                    "cell {index:?} ({} values {v:?}): the tensor is {why}",
                    data.layout.name()
                ))
            })?;
            tensors.push(m);
        }
        Ok(Self {
            width: std::array::from_fn(|k| (data.max[k] - data.min[k]) / data.cells[k] as f64),
            name: data.name,
            cells: data.cells,
            min: data.min,
            sampling,
            layout: data.layout,
            tensors,
        })
    }

    /// The file the field came from.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Cells per axis.
    pub fn cells(&self) -> [usize; D] {
        self.cells
    }

    /// What each cell's numbers were.
    pub fn layout(&self) -> CellLayout {
        self.layout
    }

    /// How points take their values.
    pub fn sampling(&self) -> GridSampling {
        self.sampling
    }

    /// Whether `p` lies in the grid's box (to a relative $10^{-9}$ of a cell).
    pub fn contains(&self, p: &Point<D>) -> bool {
        (0..D).all(|k| {
            let s = (p[k] - self.min[k]) / self.width[k];
            (-1e-9..=self.cells[k] as f64 + 1e-9).contains(&s)
        })
    }

    /// The tensor at `p` (clamped into the box).
    pub fn at(&self, p: &Point<D>) -> Matrix<D> {
        match self.sampling {
            GridSampling::Cell => {
                let c: [usize; D] = std::array::from_fn(|k| {
                    let s = (p[k] - self.min[k]) / self.width[k];
                    (s.max(0.0) as usize).min(self.cells[k] - 1)
                });
                self.tensors[self.flat(&c)]
            }
            GridSampling::Linear => self.interpolated(p),
        }
    }

    /// Multilinear interpolation between the $2^D$ cell centres around `p`.
    fn interpolated(&self, p: &Point<D>) -> Matrix<D> {
        // the lower centre's index and the weight of the upper one, per axis
        let mut lower = [0usize; D];
        let mut t = [0.0; D];
        for k in 0..D {
            let s =
                ((p[k] - self.min[k]) / self.width[k] - 0.5).clamp(0.0, (self.cells[k] - 1) as f64);
            lower[k] = (s as usize).min(self.cells[k].saturating_sub(2));
            t[k] = s - lower[k] as f64;
        }
        let mut m = [[0.0; D]; D];
        for corner in 0..1usize << D {
            let mut w = 1.0;
            let c: [usize; D] = std::array::from_fn(|k| {
                let up = corner >> k & 1 == 1;
                w *= if up { t[k] } else { 1.0 - t[k] };
                (lower[k] + usize::from(up)).min(self.cells[k] - 1)
            });
            if w == 0.0 {
                continue;
            }
            let cell = &self.tensors[self.flat(&c)];
            for (row, cr) in m.iter_mut().zip(cell) {
                for (v, x) in row.iter_mut().zip(cr) {
                    *v += w * x;
                }
            }
        }
        m
    }

    fn flat(&self, c: &[usize; D]) -> usize {
        (0..D).rev().fold(0, |acc, k| acc * self.cells[k] + c[k])
    }
}

/// The per-axis index of cell number `c` of a grid of `cells` ($x$ fastest).
pub fn cell_index<const D: usize>(mut c: usize, cells: &[usize; D]) -> [usize; D] {
    std::array::from_fn(|k| {
        let i = c % cells[k];
        c /= cells[k];
        i
    })
}

/// $R M R^T$.
fn rotated<const D: usize>(r: &Matrix<D>, m: &Matrix<D>) -> Matrix<D> {
    std::array::from_fn(|i| {
        std::array::from_fn(|j| {
            (0..D)
                .map(|a| (0..D).map(|b| r[i][a] * m[a][b] * r[j][b]).sum::<f64>())
                .sum()
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(sampling: GridSampling, values: Vec<f64>, layout: CellLayout) -> Result<GridTensor<2>> {
        GridTensor::new(
            CellValues {
                name: "perm.npy".into(),
                cells: [2, 2],
                min: [0.0, 0.0],
                max: [2.0, 1.0],
                layout,
                values,
            },
            sampling,
            None,
        )
    }

    #[test]
    fn cells_are_found_x_fastest_and_interpolation_is_exact_for_linear_data() {
        // k = 1 + x + 2y at the centres (0.5, 0.25), (1.5, 0.25), (0.5, 0.75), (1.5, 0.75)
        let k = |x: f64, y: f64| 1.0 + x + 2.0 * y;
        let v = vec![k(0.5, 0.25), k(1.5, 0.25), k(0.5, 0.75), k(1.5, 0.75)];
        let g = grid(GridSampling::Cell, v.clone(), CellLayout::Scalar).unwrap();
        assert_eq!(g.at(&[1.9, 0.1])[0][0], k(1.5, 0.25));
        assert_eq!(g.at(&[0.1, 0.9])[1][1], k(0.5, 0.75));
        assert_eq!(
            g.at(&[2.0, 1.0])[0][0],
            k(1.5, 0.75),
            "the far faces belong to the last cells"
        );
        let g = grid(GridSampling::Linear, v, CellLayout::Scalar).unwrap();
        for p in [[0.5, 0.25], [1.0, 0.5], [1.3, 0.6], [1.5, 0.75]] {
            assert!((g.at(&p)[0][0] - k(p[0], p[1])).abs() < 1e-14, "{p:?}");
        }
        // constant beyond the outermost centres
        assert!((g.at(&[0.0, 0.0])[0][0] - k(0.5, 0.25)).abs() < 1e-14);
        assert!(g.contains(&[2.0, 1.0]) && !g.contains(&[2.01, 0.5]));
    }

    /// Dip 0 is no rotation; a layer dipping 30° towards the east (azimuth 90°) has its normal
    /// turned 30° from the vertical towards +x and its strike along -y; a cell's
    /// $(k_x, k_y, k_z)$ end up along the strike, down the dip and across the layer.
    #[test]
    fn dip_and_azimuth_turn_a_cell_into_its_bedding() {
        let flat = orientation::<3>(&[0.0, 123.0]).unwrap();
        let (s, c) = 123f64.to_radians().sin_cos();
        // dip 0 with an azimuth only turns the horizontal axes: k_z stays vertical
        assert!((flat[2][2] - 1.0).abs() < 1e-15 && flat[0][2] == 0.0 && flat[2][0] == 0.0);
        assert!((flat[0][0] - c).abs() < 1e-15 && (flat[0][1] - s).abs() < 1e-15);
        let r = orientation::<3>(&[30.0, 90.0]).unwrap();
        let column = |j: usize| [r[0][j], r[1][j], r[2][j]];
        let close = |a: [f64; 3], b: [f64; 3]| (0..3).all(|k| (a[k] - b[k]).abs() < 1e-15);
        let (s30, c30) = 30f64.to_radians().sin_cos();
        assert!(close(column(0), [0.0, -1.0, 0.0]), "strike {:?}", column(0));
        assert!(
            close(column(1), [c30, 0.0, -s30]),
            "down-dip {:?}",
            column(1)
        );
        assert!(close(column(2), [s30, 0.0, c30]), "normal {:?}", column(2));
        // orthonormal and right-handed
        let m = rotated(&r, &[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]);
        assert!(close(m[0], [1.0, 0.0, 0.0]) && close(m[1], [0.0, 1.0, 0.0]));
        let (a, b, n) = (column(0), column(1), column(2));
        let det = n[0] * (a[1] * b[2] - a[2] * b[1])
            + n[1] * (a[2] * b[0] - a[0] * b[2])
            + n[2] * (a[0] * b[1] - a[1] * b[0]);
        assert!((det - 1.0).abs() < 1e-14, "det {det}");
        // k_z = 0.1 across the layer: the smallest eigenvector is the normal
        let k = rotated(&r, &[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.1]]);
        let (values, vectors) = crate::geometry::symmetric_eigen(&k);
        assert!((values[0] - 0.1).abs() < 1e-14);
        let n = vectors[0];
        assert!((n[0] * s30 + n[2] * c30).abs() > 1.0 - 1e-12, "{n:?}");
        for bad in [&[95.0, 0.0][..], &[-1.0, 0.0], &[f64::NAN, 0.0], &[10.0]] {
            assert!(orientation::<3>(bad).is_err(), "{bad:?}");
        }
        assert!(orientation::<2>(&[30.0, 0.0]).is_err());
    }

    #[test]
    fn layouts_and_bad_cells() {
        assert_eq!(
            CellLayout::from_components(2, 3),
            Some(CellLayout::Symmetric)
        );
        assert_eq!(
            CellLayout::from_components(3, 6),
            Some(CellLayout::Symmetric)
        );
        assert_eq!(CellLayout::from_components(3, 9), Some(CellLayout::Full));
        assert_eq!(CellLayout::from_components(3, 4), None);
        let sym = grid(
            GridSampling::Cell,
            [2.0, 1.0, 0.5].repeat(4),
            CellLayout::Symmetric,
        )
        .unwrap();
        assert_eq!(sym.at(&[0.5, 0.5]), [[2.0, 0.5], [0.5, 1.0]]);
        let e = grid(
            GridSampling::Cell,
            vec![1.0, 1.0, 0.0, 1.0],
            CellLayout::Scalar,
        )
        .unwrap_err();
        assert!(e.to_string().contains("perm.npy: cell [0, 1]"), "{e}");
        assert!(e.to_string().contains("not positive definite"), "{e}");
        let e = grid(
            GridSampling::Cell,
            vec![1.0, f64::NAN, 1.0, 1.0],
            CellLayout::Scalar,
        )
        .unwrap_err();
        assert!(e.to_string().contains("cell [1, 0]: value 0 is NaN"), "{e}");
        let e = grid(GridSampling::Cell, vec![1.0; 5], CellLayout::Scalar).unwrap_err();
        assert!(e.to_string().contains("5 values for 4 cells"), "{e}");
    }
}
