//! Input and output: case files (TOML), point files and per-particle output (CSV), VTK XML
//! (`.vtu`, and `.vti` grids), NumPy `.npy` grids, MatrixMarket, and atomic file writes.

pub mod case;
pub mod csv;
pub mod fields;
pub mod grid;
pub mod mtx;
pub mod output;
pub mod vtk;

pub use case::{Case, InDimension, ParticleValues};

mod files;
pub use files::{remove_pending_outputs, write_atomic, write_atomic_with, OutputSet};

#[cfg(test)]
mod tests {
    #[test]
    fn atomic_write_replaces_and_fails_cleanly() {
        let dir = std::env::temp_dir().join(format!("anisph-io-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("a.json");
        super::write_atomic(&p, b"one").unwrap();
        super::write_atomic(&p, b"two").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"two");
        let bad = dir.join("missing-dir").join("b.json");
        let e = super::write_atomic(&bad, b"x").unwrap_err();
        assert!(e.to_string().contains("missing-dir"));
        assert_eq!(
            std::fs::read_dir(&dir).unwrap().count(),
            1,
            "no temporary left behind"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
