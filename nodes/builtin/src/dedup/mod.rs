//! Stage 2, second half: spatial-guided deduplication, and one voted label per instance.
pub mod labels;
pub mod spatial;
