//! Scores of a pose against the real observations.
pub mod mask_iou;
