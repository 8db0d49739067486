//! Errors of the writer, loader and CLI entry point.

use std::path::PathBuf;

/// Why a scene could not be written or read back; every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The renderer (frames, depth, instance maps) failed or is unavailable.
    #[error("rendering failed: {0}")]
    Render(#[from] ras_render::RenderError),
    /// `cameras.json` or `gt/scene.json` does not parse.
    #[error("{path}: invalid JSON: {source}")]
    Json {
        /// The file.
        path: PathBuf,
        /// The parse error.
        #[source]
        source: serde_json::Error,
    },
    /// A GLB could not be written or read.
    #[error("{path}: {source}")]
    Gltf {
        /// The GLB file.
        path: PathBuf,
        /// The glTF error.
        #[source]
        source: ras_scene::gltf::GltfError,
    },
    /// A PNG frame, depth or instance map could not be encoded or decoded.
    #[error("{path}: {message}")]
    Image {
        /// The PNG file.
        path: PathBuf,
        /// The codec's message.
        message: String,
    },
    /// A file parses but breaks the folder's contract (wrong schema or version, missing frame).
    #[error("{path}: {message}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
}

impl SynthError {
    pub(crate) fn io(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> SynthError {
        let path = path.into();
        move |source| SynthError::Io { path, source }
    }
}
