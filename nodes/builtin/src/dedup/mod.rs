//! Stage 2, second half: spatial-guided deduplication.
pub mod spatial;
