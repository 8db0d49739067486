//! Why a sim-ready export could not be produced.

/// Why an export failed: one object's geometry, the CoACD subprocess, or the settings.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// One object could not be made a rigid body (e.g. no volume, no hull).
    #[error("object {id} ({label}): {message}")]
    Object {
        /// Object id.
        id: usize,
        /// Object label.
        label: String,
        /// What is wrong.
        message: String,
    },
    /// The CoACD subprocess failed (scratch files, the Python run or its output).
    #[error("CoACD: {0}")]
    Coacd(String),
    /// [`crate::HullSettings::validate`] rejected the settings.
    #[error("settings: {0}")]
    Settings(String),
}

impl SimError {
    /// An [`SimError::Object`] for object `id` labelled `label`.
    pub fn object(id: usize, label: &str, message: impl Into<String>) -> Self {
        SimError::Object {
            id,
            label: label.to_string(),
            message: message.into(),
        }
    }
}
