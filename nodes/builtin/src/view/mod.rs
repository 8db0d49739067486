//! Stage 3, first half: optimal-view selection.
pub mod select;
