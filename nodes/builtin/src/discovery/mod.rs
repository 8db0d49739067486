//! Stage 1: progressive object discovery.
pub mod progressive;
pub mod registry;
