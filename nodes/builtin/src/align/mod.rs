//! Stage 4: iterative visual-spatial alignment, and its ablations.
pub mod render_match_optimize;
