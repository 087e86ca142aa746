//! The variants of `cases/distributed_{2,3}d.toml` the distributed path is checked on (shared
//! by `tests/parallel.rs` and the MPI tests of `crates/anisph-mpi`).

/// `cases/distributed_{2,3}d.toml` (jittered, mixed faces, lukyanov-vuik) as `scheme`
/// (`lv-tensor` with the quadratic gradient), on the lattice unless `jitter`, with every face
/// Dirichlet unless `mixed`.
pub fn text(dimension: usize, scheme: &str, jitter: bool, mixed: bool) -> String {
    let path = format!(
        "{}/../../cases/distributed_{dimension}d.toml",
        env!("CARGO_MANIFEST_DIR")
    );
    let mut text = std::fs::read_to_string(path).unwrap();
    if !jitter {
        text = text.replace("distribution = \"jitter\"", "distribution = \"uniform\"");
        text = text.replace("amplitude = 0.3\nseed = 3\n", "");
    }
    if !mixed {
        let (head, tail) = text.split_once("[boundary]").unwrap();
        text = format!("{head}[scheme]{}", tail.split_once("[scheme]").unwrap().1);
    }
    if scheme == "lv-tensor" {
        text = text.replace(
            "name = \"lukyanov-vuik\"",
            "name = \"lv-tensor\"\ngradient = \"quadratic\"",
        );
    }
    text
}
