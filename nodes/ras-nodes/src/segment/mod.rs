//! Stage 2, first half: text-prompted segmentation and 2D tracking.
pub mod track;
pub mod tracker;
