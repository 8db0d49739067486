//! Geometry estimation (VGGT and its stand-ins) and lifting masks into it.
pub mod estimate;
pub mod lift;
