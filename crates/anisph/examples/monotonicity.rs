//! Where does the full scheme stop being monotone? Bouchon's ratio ||A~||/m(A_S) and the sign
//! of A^-1 as the anisotropy ratio grows, against Seibold's positive stencils.
//!
//! `cargo run --release -p anisph --example monotonicity`

use anisph::analysis::monotone::{analyse, MonotoneParams};
use anisph::analysis::sweep::rotated;
use anisph::analysis::{deck, with_discretisation, Setup};
use anisph::problem::Problem;
use anisph::scheme::SchemeKind;

fn main() -> anisph::Result<()> {
    println!(
        "{:<14} {:>6} {:>12} {:>16} {:>10}",
        "scheme", "ratio", "||A~||/m", "neg. A^-1", "monotone"
    );
    for scheme in [SchemeKind::LukyanovVuik, SchemeKind::Seibold] {
        for ratio in [1.0, 2.0, 4.0, 10.0] {
            let m = rotated(ratio, 30.0).map(|r| r.map(|v| format!("{v:.17e}")));
            let refs = [
                [m[0][0].as_str(), m[0][1].as_str()],
                [m[1][0].as_str(), m[1][1].as_str()],
            ];
            let setup = Setup {
                scheme,
                ..Setup::new(Problem::manufactured(deck::EXACT, &refs)?)
            };
            let r = with_discretisation(&setup, 16, |d| analyse(d, &MonotoneParams::default()))?;
            let ratio_text = r
                .bouchon
                .map_or("-".to_string(), |b| format!("{:.3}", b.ratio));
            let neg = r
                .inverse_negative_entries
                .map_or("-".to_string(), |n| n.to_string());
            println!(
                "{:<14} {:>6} {:>12} {:>16} {:>10}",
                scheme.name(),
                ratio,
                ratio_text,
                neg,
                r.is_monotone()
            );
        }
    }
    Ok(())
}
