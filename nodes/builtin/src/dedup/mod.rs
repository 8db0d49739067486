//! Stage 2, second half: spatial-guided deduplication (`spatial`), and its ablation `none`.
pub mod none;
pub mod spatial;
