//! Meshless finite differences.

mod seibold;

pub use seibold::{Seibold, SeiboldParams, StencilStatus};
