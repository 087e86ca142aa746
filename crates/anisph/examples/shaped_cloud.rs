//! Times the generation of a shaped domain's cloud (boundary sampling, the clipped lattice,
//! the volumes): `cargo run --release -p anisph --example shaped_cloud -- CASE.toml N [REPEAT]`.
//! Prints the particle count, the median wall time and the sum of the volumes.

use anisph::io::{Case, InDimension};

struct Generate {
    n: usize,
    repeat: usize,
}

impl InDimension for Generate {
    type Output = anisph::Result<()>;
    fn run<const D: usize>(self, setup: anisph::analysis::Setup<D>) -> Self::Output {
        let geometry = setup
            .geometry
            .as_ref()
            .ok_or_else(|| anisph::Error::InvalidParameter {
                name: "domain".into(),
                message: "not a shaped domain ([[domain.part]])".into(),
            })?;
        let mut times = Vec::new();
        let mut cloud = None;
        for _ in 0..self.repeat {
            let start = std::time::Instant::now();
            cloud = Some(anisph::cloud::shaped_lattice(
                geometry,
                self.n,
                setup.kappa,
                setup.distribution,
            )?);
            times.push(start.elapsed().as_secs_f64());
        }
        times.sort_by(f64::total_cmp);
        let cloud = cloud.expect("at least one run");
        let volume: f64 = cloud.volumes.iter().sum();
        let boundary = cloud.faces.iter().filter(|&&f| f != 0).count();
        println!(
            "{} particles ({boundary} on the boundary), median {:.3} s over {} run(s), sum of volumes {volume:.6}",
            cloud.len(),
            times[times.len() / 2],
            times.len()
        );
        Ok(())
    }
}

fn main() -> anisph::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let (Some(path), Some(n)) = (args.get(1), args.get(2).and_then(|s| s.parse().ok())) else {
        eprintln!("usage: shaped_cloud CASE.toml N [REPEAT]");
        std::process::exit(2);
    };
    let repeat = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(3);
    let case = Case::from_path(std::path::Path::new(path))?;
    case.in_dimension(Generate { n, repeat })?
}
