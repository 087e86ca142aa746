//! The subcommands.

pub mod monotone;
pub mod plot;
pub mod schemes;
pub mod solve;
pub mod study;
