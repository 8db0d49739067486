//! Foundation-model backends behind small traits.
//!
//! The pipeline's nodes call these traits; a config file picks the implementation. Every real
//! backend keeps its real loading and inference code (ONNX Runtime sessions with the exported
//! tensor names, HTTP clients speaking the real protocols). The simulated backends used on the
//! synthetic benchmark live in `ras-nodes` (they need the scene's ground truth), except the
//! simulated VLM, which is served over the real OpenAI protocol by [`vlm_sim_server`] so that the
//! real client runs in the default pipeline.

use ras_scene::{Camera, FloatMap, Image, Mask, Mesh, Sim3};

pub mod asset_http;
pub mod clip_tokenizer;
pub mod image_util;
pub mod mast3r_onnx;
pub mod matcher_classical;
pub mod ort_runtime;
pub mod perceptual_onnx;
pub mod sam3_onnx;
pub mod vggt_onnx;
pub mod video;
pub mod vlm_json;
pub mod vlm_openai;
pub mod vlm_prompts;
pub mod vlm_sim_server;

pub use matcher_classical::{ClassicalMatcher, ClassicalMatcherConfig};
pub use vlm_openai::{OpenAiVlm, OpenAiVlmConfig};
pub use vlm_sim_server::{Malformed, SimAnswerer, SimFaults, SimRequest, SimVlmServer};

/// Why a backend failed; always names the backend and, where one is involved, the file.
#[derive(Debug, thiserror::Error)]
pub enum BackendError {
    #[error("backend `{backend}`: model file {file}: {message}")]
    Model {
        backend: String,
        file: std::path::PathBuf,
        message: String,
    },
    #[error("backend `{backend}`: {message}")]
    Failed { backend: String, message: String },
    #[error("backend `{backend}`: request to {url} failed: {message}")]
    Http {
        backend: String,
        url: String,
        message: String,
    },
}

/// What a geometry model (VGGT) estimates for a set of frames, in one arbitrary-scale world.
#[derive(Clone, Debug, Default)]
pub struct GeometryEstimate {
    pub cameras: Vec<Camera>,
    /// Camera-space z per pixel; 0 where invalid.
    pub depth: Vec<FloatMap>,
    pub depth_confidence: Vec<FloatMap>,
    /// World points per pixel, row-major `[x, y, z]`.
    pub points: Vec<Vec<[f32; 3]>>,
    pub point_confidence: Vec<FloatMap>,
}

pub trait GeometryBackend: Send + Sync {
    fn name(&self) -> &str;
    fn estimate(&self, frames: &[Image]) -> Result<GeometryEstimate, BackendError>;
}

/// One text-prompted detection in one image.
#[derive(Clone, Debug)]
pub struct Detection {
    pub label: String,
    pub mask: Mask,
    /// `[x0, y0, x1, y1]` in pixels.
    pub bbox: [f32; 4],
    pub score: f32,
}

pub trait Segmenter: Send + Sync {
    fn name(&self) -> &str;
    fn segment(&self, image: &Image, prompts: &[String]) -> Result<Vec<Detection>, BackendError>;
}

/// A pixel correspondence `(x_a, y_a) <-> (x_b, y_b)` between two images, with a score.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PixelMatch {
    pub a: [f32; 2],
    pub b: [f32; 2],
    pub score: f32,
}

pub trait Matcher: Send + Sync {
    fn name(&self) -> &str;
    /// `mask_b` (optional) restricts matches to pixels of interest in `b` (the rendered object).
    fn match_pair(
        &self,
        a: &Image,
        b: &Image,
        mask_b: Option<&Mask>,
    ) -> Result<Vec<PixelMatch>, BackendError>;
}

/// A generated asset: canonical mesh (y-up) and the layout mapping it into the camera frame.
#[derive(Clone, Debug)]
pub struct GeneratedAsset {
    pub mesh: Mesh,
    /// Object -> camera (OpenCV camera frame of the conditioning view).
    pub object_to_camera: Sim3,
}

pub trait AssetGenerator: Send + Sync {
    fn name(&self) -> &str;
    /// `points`: the view's camera-frame point map (row-major, same size as the image), masked.
    fn generate(
        &self,
        image: &Image,
        mask: &Mask,
        points: Option<&[[f32; 3]]>,
    ) -> Result<GeneratedAsset, BackendError>;
}

/// A relation the VLM names for one object.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct RelationAnswer {
    /// `supported_by`, `attached_to`, `embedded_in`, or `none`.
    pub relation: String,
    /// The other party: an object label/id, `floor` or `wall`.
    pub target: String,
}

pub trait Vlm: Send + Sync {
    fn name(&self) -> &str;
    /// Objects visible in `image` that are not already in `registry` (synonyms count as present).
    fn discover(&self, image: &Image, registry: &[String]) -> Result<Vec<String>, BackendError>;
    /// Objects visible in all `images` at once (the paper's global-video ablation).
    fn discover_video(&self, images: &[Image]) -> Result<Vec<String>, BackendError>;
    /// The relation of object `label` (highlighted by `mask` in `image`) to the others in `others`.
    fn relation(
        &self,
        image: &Image,
        mask: &Mask,
        label: &str,
        others: &[String],
    ) -> Result<RelationAnswer, BackendError>;
}
