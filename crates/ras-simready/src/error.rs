//! Why a sim-ready export could not be produced.

#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error("object {id} ({label}): {message}")]
    Object {
        id: usize,
        label: String,
        message: String,
    },
    #[error("CoACD: {0}")]
    Coacd(String),
    #[error("settings: {0}")]
    Settings(String),
}

impl SimError {
    pub fn object(id: usize, label: &str, message: impl Into<String>) -> Self {
        SimError::Object {
            id,
            label: label.to_string(),
            message: message.into(),
        }
    }
}
