//! Exporters: scene files that open in standard tools.
pub mod previews;
pub mod scene;
pub mod sim;
