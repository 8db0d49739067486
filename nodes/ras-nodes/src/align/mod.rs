//! Stage 4: iterative visual-spatial alignment.
//!
//! `graphs/replicate.yaml` wires Stage 4 from node types inside an `iterate` scope:
//! `align.views` → `render.views` (T0) → `score.mask_iou`, then per iteration
//! `match.correspondences` → `geometry.lift` → `solve.umeyama` → `render.views` →
//! `score.mask_iou`, keeping the best iterate by IoU; `align.object` assembles the result.
//! `align.render_match_optimize` is the same loop as one coarse node (kept for comparison and
//! for the alignment bench).
pub mod assemble_object;
pub mod data;
pub mod render_match_optimize;
pub mod views;
