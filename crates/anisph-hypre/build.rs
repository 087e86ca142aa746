//! Generates the FFI declarations with bindgen and links libHYPRE and MPI.
//!
//! Debian: `apt-get install libhypre-dev libopenmpi-dev libclang-dev`. Elsewhere set
//! `HYPRE_INCLUDE_DIR` and `HYPRE_LIB_DIR`; OpenMPI is found with pkg-config (`ompi-c`).

use std::env;
use std::path::PathBuf;

fn main() {
    println!("cargo:rerun-if-changed=wrapper.h");
    println!("cargo:rerun-if-env-changed=HYPRE_INCLUDE_DIR");
    println!("cargo:rerun-if-env-changed=HYPRE_LIB_DIR");
    let hypre_include =
        env::var("HYPRE_INCLUDE_DIR").unwrap_or_else(|_| "/usr/include/hypre".into());
    if !PathBuf::from(&hypre_include).join("HYPRE.h").exists() {
        panic!(
            "anisph-hypre: HYPRE.h not found in {hypre_include}. Install hypre \
             (Debian: apt-get install libhypre-dev libopenmpi-dev libclang-dev) or set HYPRE_INCLUDE_DIR"
        );
    }
    if let Ok(dir) = env::var("HYPRE_LIB_DIR") {
        println!("cargo:rustc-link-search=native={dir}");
    }
    println!("cargo:rustc-link-lib=HYPRE");
    // OpenMPI only: its MPI_COMM_WORLD is the address of a symbol, which Rust can take.
    let mpi = pkg_config::Config::new()
        .probe("ompi-c")
        .expect("anisph-hypre: OpenMPI not found by pkg-config (ompi-c); install libopenmpi-dev");
    let mut builder = bindgen::Builder::default()
        .header("wrapper.h")
        .clang_arg(format!("-I{hypre_include}"))
        .allowlist_function("HYPRE_.*")
        .allowlist_function("MPI_(Init_thread|Initialized|Finalize|Finalized)")
        .allowlist_var("ompi_mpi_comm_world|MPI_THREAD_.*|HYPRE_PARCSR")
        .allowlist_type("HYPRE_.*")
        .layout_tests(false)
        .generate_comments(false)
        .parse_callbacks(Box::new(bindgen::CargoCallbacks::new()));
    for path in &mpi.include_paths {
        builder = builder.clang_arg(format!("-I{}", path.display()));
    }
    let bindings = builder
        .generate()
        .expect("anisph-hypre: bindgen failed on wrapper.h");
    let out = PathBuf::from(env::var("OUT_DIR").expect("OUT_DIR")).join("bindings.rs");
    bindings
        .write_to_file(out)
        .expect("anisph-hypre: writing bindings.rs");
}
