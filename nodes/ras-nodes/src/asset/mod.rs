//! Stage 3, second half: asset generation from the optimal view.
pub mod generate;
pub mod initial_pose;
