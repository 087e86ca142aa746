//! The subcommands.

pub mod schemes;
pub mod study;
