//! Errors, convergence studies and the deck's reference set-up.

pub mod convergence;
pub mod deck;
pub mod distortion;
pub mod distributed;
pub mod flow;
pub mod layered;
pub mod monotone;
pub mod norms;
pub mod study;
pub mod sweep;
pub mod truncation;

pub use convergence::{
    fit_rate, particles, run_level, solve_discretisation, velocity_of, with_discretisation,
    Discretisation, LevelResult, MediumStats, NeumannReport, RateFit, Setup, Solution,
};
pub use flow::{Balance, PartFlux, WellReport};
