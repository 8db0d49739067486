//! Pure geometry algorithms of the ReplicateAnyScene method.
//!
//! Placeholder; expanded below as modules land.

pub mod assignment;
pub mod dedup;
pub mod error;
pub mod icp;
pub mod metrics;
pub mod plane;
pub mod robust;
pub mod sampling;
pub mod spatial_index;
pub mod umeyama;
pub mod union_find;
pub mod view_select;

#[cfg(test)]
mod test_support;

pub use error::{GeomError, Result};
