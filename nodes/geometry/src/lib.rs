//! Pure geometry algorithms of the ReplicateAnyScene method.
//!
//! Placeholder; expanded below as modules land.

pub mod error;
pub mod robust;
pub mod umeyama;

#[cfg(test)]
mod test_support;

pub use error::{GeomError, Result};
