//! Stage 1: progressive object discovery (`progressive`), and its ablations as node types of
//! their own (`single_frame`, `global`).
pub mod global;
pub mod progressive;
pub mod registry;
pub mod single_frame;

use ras_engine::NodeError;

use crate::data::{Frames, Indices};

/// Refuses keyframe indices outside the video, naming the port.
fn check_keyframes(keys: &Indices, frames: &Frames) -> Result<(), NodeError> {
    match keys.0.iter().find(|&&f| f >= frames.images.len()) {
        Some(f) => Err(NodeError::input(
            "keyframes",
            format!("frame {f} is out of range ({} frames)", frames.images.len()),
        )),
        None => Ok(()),
    }
}
