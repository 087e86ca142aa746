//! MatrixMarket output of the assembled system (`scipy.io.mmread` reads it), and a raw binary
//! form for large systems.

use super::write_atomic;
use crate::error::Result;
use crate::linalg::CsrMatrix;
use std::fmt::Write as _;
use std::path::Path;

/// The matrix in MatrixMarket coordinate format (1-based, 17 significant digits).
pub fn matrix_to_mtx(a: &CsrMatrix, comment: &str) -> String {
    let mut s = String::with_capacity(40 * a.nnz() + 200);
    s.push_str("%%MatrixMarket matrix coordinate real general\n");
    for line in comment.lines() {
        let _ = writeln!(s, "% {line}");
    }
    let _ = writeln!(s, "{} {} {}", a.nrows(), a.ncols(), a.nnz());
    for (i, j, v) in a.triplets() {
        let _ = writeln!(s, "{} {} {:.17e}", i + 1, j + 1, v);
    }
    s
}

/// A vector in MatrixMarket array format.
pub fn vector_to_mtx(b: &[f64], comment: &str) -> String {
    let mut s = String::with_capacity(26 * b.len() + 100);
    s.push_str("%%MatrixMarket matrix array real general\n");
    for line in comment.lines() {
        let _ = writeln!(s, "% {line}");
    }
    let _ = writeln!(s, "{} 1", b.len());
    for v in b {
        let _ = writeln!(s, "{v:.17e}");
    }
    s
}

/// Writes `A` to `matrix` and `b` to `rhs` (atomically).
///
/// # Errors
/// [`crate::Error::Io`] naming the path.
pub fn write_system(
    matrix: &Path,
    rhs: &Path,
    a: &CsrMatrix,
    b: &[f64],
    comment: &str,
) -> Result<()> {
    write_atomic(matrix, matrix_to_mtx(a, comment).as_bytes())?;
    write_atomic(rhs, vector_to_mtx(b, comment).as_bytes())
}

/// Writes `A` and `b` as raw little-endian arrays, for readers of large systems (numpy:
/// `np.fromfile`): `<stem>.indptr` (u64, n + 1), `<stem>.indices` (u32, column indices),
/// `<stem>.data` (f64) and `<rhs>` (f64), each atomically.
///
/// # Errors
/// [`crate::Error::Io`] naming the path.
pub fn write_system_binary(stem: &Path, rhs: &Path, a: &CsrMatrix, b: &[f64]) -> Result<()> {
    let (row_ptr, cols, vals) = a.parts();
    let with = |ext: &str| {
        let mut p = stem.as_os_str().to_owned();
        p.push(ext);
        std::path::PathBuf::from(p)
    };
    crate::io::write_atomic_with(&with(".indptr"), |w| {
        row_ptr
            .iter()
            .try_for_each(|&v| w.write_all(&(v as u64).to_le_bytes()))
    })?;
    crate::io::write_atomic_with(&with(".indices"), |w| {
        cols.iter().try_for_each(|v| w.write_all(&v.to_le_bytes()))
    })?;
    crate::io::write_atomic_with(&with(".data"), |w| {
        vals.iter().try_for_each(|v| w.write_all(&v.to_le_bytes()))
    })?;
    crate::io::write_atomic_with(rhs, |w| {
        b.iter().try_for_each(|v| w.write_all(&v.to_le_bytes()))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_one_based_coordinates() {
        let a = CsrMatrix::from_parts(2, 2, vec![0, 2, 3], vec![0, 1, 1], vec![4.0, -1.0, 2.5]);
        let s = matrix_to_mtx(&a, "test");
        let lines: Vec<&str> = s.lines().collect();
        assert_eq!(lines[0], "%%MatrixMarket matrix coordinate real general");
        assert_eq!(lines[2], "2 2 3");
        assert!(lines[3].starts_with("1 1 4.0"));
        assert!(lines[5].starts_with("2 2 2.5"));
        assert_eq!(vector_to_mtx(&[1.0, 2.0], "").lines().nth(1), Some("2 1"));
    }

    #[test]
    fn binary_export_round_trips() {
        let a = CsrMatrix::from_parts(2, 2, vec![0, 2, 3], vec![0, 1, 1], vec![4.0, -1.0, 2.5]);
        let d = std::env::temp_dir().join(format!("anisph-bin-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        write_system_binary(&d.join("A"), &d.join("b.f64"), &a, &[1.0, -2.0]).unwrap();
        let bytes = |n: &str| std::fs::read(d.join(n)).unwrap();
        let ptr: Vec<u64> = bytes("A.indptr")
            .chunks(8)
            .map(|c| u64::from_le_bytes(c.try_into().unwrap()))
            .collect();
        let idx: Vec<u32> = bytes("A.indices")
            .chunks(4)
            .map(|c| u32::from_le_bytes(c.try_into().unwrap()))
            .collect();
        let val: Vec<f64> = bytes("A.data")
            .chunks(8)
            .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
            .collect();
        let rhs: Vec<f64> = bytes("b.f64")
            .chunks(8)
            .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
            .collect();
        assert_eq!(ptr, vec![0, 2, 3]);
        assert_eq!(idx, vec![0, 1, 1]);
        assert_eq!(val, vec![4.0, -1.0, 2.5]);
        assert_eq!(rhs, vec![1.0, -2.0]);
        std::fs::remove_dir_all(&d).unwrap();
    }
}
