//! Input nodes.
pub mod load_frames;
