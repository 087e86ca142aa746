//! The truncation error of a case, per level, part of the operator and class of rows
//! (docs/method.md §9): what the exact solution leaves in each discrete equation.
//!
//! `cargo run --release -p anisph --example truncation -- CASE.toml [--scheme NAME]`
//! prints, for each class of rows (interior, within the support of a Dirichlet particle,
//! within the support of a flux particle, the flux rows themselves), the largest residual of
//! the whole row and of its spherical and deviatoric parts, and the order fitted over the
//! case's levels.

use anisph::analysis::fit_rate;
use anisph::analysis::truncation::{truncation, RowClass, Size, TruncationLevel};
use anisph::io::case::Case;

fn main() -> anisph::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(path) = args.first() else {
        eprintln!("usage: truncation CASE.toml [--scheme NAME]");
        std::process::exit(2);
    };
    let mut case = Case::from_path(path.as_ref())?;
    if let Some(k) = args.iter().position(|a| a == "--scheme") {
        case.scheme = args
            .get(k + 1)
            .map(|s| s.parse())
            .transpose()?
            .unwrap_or(case.scheme);
    }
    let levels = case.in_dimension(Levels(&case.levels))??;
    print(&case, &levels);
    Ok(())
}

/// The truncation error at each level, in the case's dimension.
struct Levels<'a>(&'a [usize]);

impl anisph::io::InDimension for Levels<'_> {
    type Output = anisph::Result<Vec<TruncationLevel>>;
    fn run<const D: usize>(self, setup: anisph::analysis::Setup<D>) -> Self::Output {
        self.0.iter().map(|&n| truncation(&setup, n)).collect()
    }
}

fn print(case: &Case, levels: &[TruncationLevel]) {
    println!(
        "{}: scheme {}, gradient {:?}",
        case.source, case.scheme, case.gradient
    );
    println!("max |tau| per level (order fitted over the levels); total / spherical / deviatoric");
    let h: Vec<f64> = levels.iter().map(|l| l.h).collect();
    for class in RowClass::ALL {
        let rows: Vec<_> = levels
            .iter()
            .filter_map(|l| l.classes.iter().find(|c| c.class == class))
            .collect();
        if rows.len() != levels.len() {
            continue;
        }
        let part = |f: &dyn Fn(&anisph::analysis::truncation::ClassTruncation) -> Option<Size>| {
            let e: Vec<f64> = rows
                .iter()
                .map(|c| f(c).map_or(f64::NAN, |s| s.max))
                .collect();
            let order = fit_rate(&h, &e).map_or(f64::NAN, |r| r.order);
            let values: Vec<String> = e.iter().map(|v| format!("{v:.2e}")).collect();
            format!("{} ({order:+.2})", values.join(" "))
        };
        println!(
            "  {:<15} total      {}",
            class.name(),
            part(&|c| Some(c.total))
        );
        let last = levels.last().expect("a level");
        let worst = |s: Option<Size>| {
            s.map_or(String::new(), |s| {
                format!("{:.3?}", last.positions[s.worst])
            })
        };
        if class != RowClass::Flux {
            println!("  {:<15} spherical  {}", "", part(&|c| c.spherical));
            println!("  {:<15} deviatoric {}", "", part(&|c| c.deviatoric));
            let c = rows.last().expect("a level");
            println!(
                "  {:<15} worst at the finest level: total {}, spherical {}, deviatoric {}",
                "",
                worst(Some(c.total)),
                worst(c.spherical),
                worst(c.deviatoric)
            );
        }
    }
    let last = levels.last().expect("a level");
    for (k, name) in ["interior", "near boundary", "boundary"].iter().enumerate() {
        let e: Vec<f64> = levels.iter().map(|l| l.gradient[k].max).collect();
        let order = fit_rate(&h, &e).map_or(f64::NAN, |r| r.order);
        let values: Vec<String> = e.iter().map(|v| format!("{v:.2e}")).collect();
        println!(
            "  gradient error, {name:<13} {} ({order:+.2}), worst at {:.3?}",
            values.join(" "),
            last.positions[last.gradient[k].worst]
        );
    }
}
