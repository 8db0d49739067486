//! Why an evaluation could not be produced.
//!
//! Only problems that make the whole report meaningless are errors (unreadable inputs, a
//! prediction or ground truth without any surface). Metric groups that cannot be computed on
//! this machine (no renderer, no ONNX model) are reported as unavailable inside the report
//! instead, so one missing capability never hides the others.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error("cannot read {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("bad JSON in {path}: {source}")]
    Json {
        path: PathBuf,
        #[source]
        source: serde_json::Error,
    },
    #[error("bad format in {path}: {message}")]
    Format { path: PathBuf, message: String },
    #[error("cannot read GLB {path}: {message}")]
    Gltf { path: PathBuf, message: String },
    #[error("cannot load ground truth: {0}")]
    GroundTruth(#[from] ras_synth::SynthError),
    #[error("geometry: {0}")]
    Geometry(#[from] ras_geometry::GeomError),
    #[error("invalid option {name}: {reason}")]
    Option { name: &'static str, reason: String },
    #[error("{0}")]
    Empty(String),
}

impl EvalError {
    pub(crate) fn io(path: &std::path::Path) -> impl FnOnce(std::io::Error) -> EvalError + '_ {
        move |source| EvalError::Io {
            path: path.to_path_buf(),
            source,
        }
    }

    pub(crate) fn format(path: &std::path::Path, message: impl Into<String>) -> EvalError {
        EvalError::Format {
            path: path.to_path_buf(),
            message: message.into(),
        }
    }
}
