//! The subcommands.

pub mod bench;
pub mod distortion;
pub mod layered;
pub mod monotone;
pub mod plot;
pub mod schemes;
pub mod solve;
pub mod study;
