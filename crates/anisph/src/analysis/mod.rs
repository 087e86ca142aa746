//! Errors, convergence studies and the deck's reference set-up.

pub mod convergence;
pub mod deck;
pub mod norms;
pub mod study;

pub use convergence::{fit_rate, run_level, LevelResult, RateFit, Setup, Solution};
