//! Why an evaluation could not be produced.
//!
//! Only problems that make the whole report meaningless are errors (unreadable inputs, a
//! prediction or ground truth without any surface). Metric groups that cannot be computed on
//! this machine (no renderer, no ONNX model) are reported as unavailable inside the report
//! instead, so one missing capability never hides the others.

use std::path::PathBuf;

/// An evaluation that cannot produce a meaningful report (see the module docs).
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// A file of the prediction or ground truth could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A JSON input (`scene.json`, `run.json`, categories) does not parse.
    #[error("bad JSON in {path}: {source}")]
    Json {
        /// The file.
        path: PathBuf,
        /// The parse error.
        #[source]
        source: serde_json::Error,
    },
    /// An input parses but breaks a contract the metrics need (non-finite pose, missing mesh).
    #[error("bad format in {path}: {message}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// An object's GLB could not be decoded into a mesh.
    #[error("cannot read GLB {path}: {message}")]
    Gltf {
        /// The GLB file.
        path: PathBuf,
        /// The decoder's message.
        message: String,
    },
    /// The C3DR-Synth scene folder could not be loaded.
    #[error("cannot load ground truth: {0}")]
    GroundTruth(#[from] ras_synth::SynthError),
    /// A geometric algorithm refused its input (e.g. a degenerate alignment).
    #[error("geometry: {0}")]
    Geometry(#[from] ras_geometry::GeomError),
    /// An [`crate::EvalOptions`] value out of range, caught before any work.
    #[error("invalid option {name}: {reason}")]
    Option {
        /// The option's field name.
        name: &'static str,
        /// The allowed range or rule.
        reason: String,
    },
    /// The prediction or the ground truth has no surface to compare.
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
