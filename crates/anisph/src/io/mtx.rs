//! MatrixMarket output of the assembled system (`scipy.io.mmread` reads it).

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
}
