//! Exporters: scene files that open in standard tools.
pub mod scene;
pub mod sim;
