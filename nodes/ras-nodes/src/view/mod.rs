//! Stage 3, first half: optimal-view selection (`select`), and its ablation `max_pixels`.
pub mod max_pixels;
pub mod select;
