//! Image matching between real frames and renderings (the MASt3R matcher and its stand-ins).
pub mod correspondences;
