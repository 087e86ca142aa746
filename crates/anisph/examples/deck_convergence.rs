//! The deck's study, N tensor, uniform and jittered particles: errors and fitted orders.
//!
//! `cargo run --release -p anisph --example deck_convergence`

use anisph::analysis::{deck, fit_rate, run_level};

fn main() -> anisph::Result<()> {
    let params = deck::DeckParams::default();
    for (row, setup) in deck::setups(&params)? {
        let mut h = Vec::new();
        let (mut ep, mut eu) = (Vec::new(), Vec::new());
        for n in [20, 40, 80] {
            let (level, _) = run_level(&setup, n)?;
            println!(
                "{} {:<17} n={:<4} e_p={:.3e} e_u={:.3e} ({:.2}s)",
                row.tensor, row.distribution, n, level.err_p, level.err_u, level.seconds
            );
            h.push(level.h);
            ep.push(level.err_p);
            eu.push(level.err_u);
        }
        let (p, u) = (fit_rate(&h, &ep), fit_rate(&h, &eu));
        if let (Some(p), Some(u)) = (p, u) {
            println!(
                "  alpha_p = {:.3} (deck {:.3}), alpha_u = {:.3} (deck {:.3})",
                p.order, row.alpha_p, u.order, row.alpha_u
            );
        }
    }
    Ok(())
}
