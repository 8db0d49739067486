//! Stage 2, second half: spatial-guided deduplication (`spatial`), its ablation `none`, and
//! one voted label per instance (`labels`).
pub mod labels;
pub mod none;
pub mod spatial;
