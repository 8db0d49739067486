//! Foundation-model backends behind small traits.
//!
//! The pipeline's nodes call these traits; a config file picks the implementation through the
//! [`registry`]. Every real backend keeps its real loading and inference code (ONNX Runtime
//! sessions with the exported tensor names, HTTP clients speaking the real protocols). The HTTP
//! clients (`vlm_openai`, `asset_http`) sit behind the default feature `http`, so a user of the
//! ONNX models alone (the evaluation's LPIPS/MUSIQ) builds no HTTP stack. The
//! simulated backends used on the synthetic benchmark implement the same traits in `ras-sim`,
//! which registers them; nothing here (and nothing in the nodes) knows of them or of ground truth.
//!
//! Each trait's `*_frames`/`*_view` method is what nodes call: it gives a backend everything a
//! model may legitimately know about its input (the frame's index in the video, the rendering
//! it is matched against, a seed), so that no backend has to recognise frames from pixels. Real
//! models ignore what they do not use; the default implementations forward to the plain method.

use ras_scene::{Camera, FloatMap, Image, Mask, Mesh, Sim3};

#[cfg(feature = "http")]
pub mod asset_http;
pub mod clip_tokenizer;
pub mod image_util;
pub mod mast3r_onnx;
pub mod matcher_classical;
pub mod ort_runtime;
pub mod perceptual_onnx;
pub mod registry;
pub mod sam3_onnx;
pub mod vggt_onnx;
pub mod video;
pub mod vlm_json;
#[cfg(feature = "http")]
pub mod vlm_openai;
pub mod vlm_prompts;

pub use matcher_classical::{ClassicalMatcher, ClassicalMatcherConfig};
pub use registry::{BackendRegistry, Built, Role};
#[cfg(feature = "http")]
pub use vlm_openai::{OpenAiVlm, OpenAiVlmConfig};

/// Why a backend failed; always names the backend and, where one is involved, the file.
#[derive(Debug, thiserror::Error)]
pub enum BackendError {
    /// A model file is missing, unreadable, or does not match the backend's contract
    /// (tensor names, types, ranks), or its inference failed.
    #[error("backend `{backend}`: model file {file}: {message}")]
    Model {
        /// The backend's name.
        backend: String,
        /// The model file.
        file: std::path::PathBuf,
        /// What is wrong (expected vs found).
        message: String,
    },
    /// Any other failure: bad config, unusable input, an answer that does not parse.
    #[error("backend `{backend}`: {message}")]
    Failed {
        /// The backend's name.
        backend: String,
        /// What went wrong.
        message: String,
    },
    /// A request to an HTTP service failed (after the client's retries, where it retries).
    #[error("backend `{backend}`: request to {url} failed: {message}")]
    Http {
        /// The backend's name.
        backend: String,
        /// The URL requested.
        url: String,
        /// Status and body, or the transport error.
        message: String,
    },
}

/// What a geometry model (VGGT) estimates for a set of frames, in one arbitrary-scale world.
#[derive(Clone, Debug, Default)]
pub struct GeometryEstimate {
    /// One camera per frame (world → camera, OpenCV axes), in the model's arbitrary-scale world.
    pub cameras: Vec<Camera>,
    /// Camera-space z per pixel; 0 where invalid.
    pub depth: Vec<FloatMap>,
    /// Per-pixel confidence of `depth` (the model's own scale: higher is surer).
    pub depth_confidence: Vec<FloatMap>,
    /// World points per pixel, row-major `[x, y, z]`.
    pub points: Vec<Vec<[f32; 3]>>,
    /// Per-pixel confidence of `points`.
    pub point_confidence: Vec<FloatMap>,
}

/// Stage 1's geometry model (VGGT in the paper, `backends.geometry`): cameras, depth and
/// world points of the sampled frames, all in one world whose scale is arbitrary (the room
/// frame and metric scale are fixed later by `refine.room_frame`).
pub trait GeometryBackend: Send + Sync {
    /// Backend name, for messages and provenance.
    fn name(&self) -> &str;
    /// Cameras, depth and points of `frames`, in input order.
    fn estimate(&self, frames: &[Image]) -> Result<GeometryEstimate, BackendError>;
    /// `indices[i]` is the index of `frames[i]` in the source video.
    fn estimate_frames(
        &self,
        frames: &[Image],
        indices: &[usize],
    ) -> Result<GeometryEstimate, BackendError> {
        let _ = indices;
        self.estimate(frames)
    }
}

/// A text prompt: a category's label and the synonyms the registry folded into it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Prompt {
    /// The registry's canonical name of the category.
    pub label: String,
    /// Other names of the same concept (prompted too by models that take several texts).
    pub synonyms: Vec<String>,
}

/// One text-prompted detection in one image.
#[derive(Clone, Debug)]
pub struct Detection {
    /// The prompt label it answers (a [`Prompt::label`]).
    pub label: String,
    /// Full-frame mask of the instance.
    pub mask: Mask,
    /// `[x0, y0, x1, y1]` in pixels.
    pub bbox: [f32; 4],
    /// Detection confidence in [0, 1].
    pub score: f32,
}

/// Stage 2's text-prompted segmenter (SAM3 in the paper, `backends.segment`): every
/// instance of each prompted category in one image. Association across frames is the
/// tracking node's job, not the segmenter's.
pub trait Segmenter: Send + Sync {
    /// Backend name, for messages and provenance.
    fn name(&self) -> &str;
    /// Detections of every prompt in `image` (labels are the prompt strings).
    fn segment(&self, image: &Image, prompts: &[String]) -> Result<Vec<Detection>, BackendError>;
    /// Frame `index` of the source video, prompted with every category; detections are labelled
    /// with the prompt's `label`. Models prompted by one text per category see only the labels.
    fn segment_frame(
        &self,
        image: &Image,
        index: usize,
        prompts: &[Prompt],
    ) -> Result<Vec<Detection>, BackendError> {
        let _ = index;
        let labels: Vec<String> = prompts.iter().map(|p| p.label.clone()).collect();
        self.segment(image, &labels)
    }
}

/// A pixel correspondence `(x_a, y_a) <-> (x_b, y_b)` between two images, with a score.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PixelMatch {
    /// Pixel in image `a` (x, y; pixels, origin top-left).
    pub a: [f32; 2],
    /// The matching pixel in image `b`.
    pub b: [f32; 2],
    /// Match confidence (higher is better; scale is the matcher's own).
    pub score: f32,
}

/// Stage 4's image matcher (MASt3R in the paper, `backends.match`): correspondences between a
/// real frame and the asset rendered with that frame's camera, which the solver lifts to 3D.
pub trait Matcher: Send + Sync {
    /// Backend name, for messages and provenance.
    fn name(&self) -> &str;
    /// `mask_b` (optional) restricts matches to pixels of interest in `b` (the rendered object).
    fn match_pair(
        &self,
        a: &Image,
        b: &Image,
        mask_b: Option<&Mask>,
    ) -> Result<Vec<PixelMatch>, BackendError>;
    /// Whether the matcher looks at the rendered colours (the renderer skips them otherwise).
    fn uses_images(&self) -> bool {
        true
    }
    /// One alignment iteration: every view's real frame against the asset rendered in it.
    /// Returns one match list per pair, `a` = real pixel, `b` = rendered pixel.
    fn match_views(&self, req: &MatchRequest<'_>) -> Result<Vec<Vec<PixelMatch>>, BackendError> {
        req.pairs
            .iter()
            .map(|p| self.match_pair(p.real, p.rendered, p.rendered_mask))
            .collect()
    }
}

/// One view of an alignment iteration: a real frame and the asset rendered with its camera.
pub struct MatchPair<'a> {
    /// The real video frame.
    pub real: &'a Image,
    /// Index of `real` in the source video.
    pub real_frame: usize,
    /// The geometry model's depth of the real frame.
    pub real_depth: &'a FloatMap,
    /// The view's camera (the rendering uses it too).
    pub camera: &'a Camera,
    /// The asset rendered with `camera` at the request's pose.
    pub rendered: &'a Image,
    /// Camera-space z of the rendering (0 where the asset is not).
    pub rendered_depth: &'a FloatMap,
    /// Where the asset covers the rendering.
    pub rendered_mask: Option<&'a Mask>,
}

/// What a matcher is asked in one alignment iteration.
pub struct MatchRequest<'a> {
    /// Every view of this iteration (the optimal view k* and its neighbours).
    pub pairs: Vec<MatchPair<'a>>,
    /// The pose (object -> world) the asset was rendered at.
    pub pose: Sim3,
    /// The view the asset was generated from (source-video frame index and the object's mask
    /// there): which object is being aligned, as the asset generator was shown it.
    pub object_frame: usize,
    /// The object's mask in `object_frame`.
    pub object_mask: &'a Mask,
    /// Seed for stochastic matchers (deterministic per object and iteration).
    pub seed: u64,
}

/// A generated asset: canonical mesh (y-up) and the layout mapping it into the camera frame.
#[derive(Clone, Debug)]
pub struct GeneratedAsset {
    /// Canonical mesh: y up, +z front, origin bottom-centre.
    pub mesh: Mesh,
    /// Object -> camera (OpenCV camera frame of the conditioning view).
    pub object_to_camera: Sim3,
}

/// Stage 3's single-view asset generator (SAM 3D Objects in the paper, `backends.asset`):
/// a mesh of one object from its optimal view, plus the layout that places it in that view's
/// camera frame (the initial pose T0 of alignment).
pub trait AssetGenerator: Send + Sync {
    /// Backend name, for messages and provenance.
    fn name(&self) -> &str;
    /// `points`: the view's camera-frame point map (row-major, same size as the image), masked.
    fn generate(
        &self,
        image: &Image,
        mask: &Mask,
        points: Option<&[[f32; 3]]>,
    ) -> Result<GeneratedAsset, BackendError>;
    /// The conditioning view with what the pipeline knows about it.
    fn generate_view(&self, req: &AssetRequest<'_>) -> Result<GeneratedAsset, BackendError> {
        self.generate(req.image, req.mask, req.points)
    }
}

/// An asset request: the object's optimal view.
pub struct AssetRequest<'a> {
    /// The optimal view's frame.
    pub image: &'a Image,
    /// Index of the view in the source video.
    pub frame: usize,
    /// The object's mask in that frame.
    pub mask: &'a Mask,
    /// The object's label (from discovery), for messages and text-conditioned generators.
    pub label: &'a str,
    /// The view's camera-frame point map (row-major, same size as the image).
    pub points: Option<&'a [[f32; 3]]>,
    /// The view's depth and camera from the geometry model, when it has the frame.
    pub depth: Option<&'a FloatMap>,
    /// The view's camera (intrinsics and world pose), when the geometry model has the frame.
    pub camera: Option<&'a Camera>,
    /// Seed for stochastic generators.
    pub seed: u64,
}

/// A deterministic seed from a base seed and a salt (FNV-1a of the salt, xor the seed): how
/// nodes derive per-object, per-iteration seeds for stochastic backends. Not for security.
pub fn seed_with(seed: u64, salt: &str) -> u64 {
    let mut h: u64 = 0xcbf29ce484222325;
    for b in salt.bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x100000001b3);
    }
    seed ^ h
}

/// A relation the VLM names for one object.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct RelationAnswer {
    /// The relation (support, attachment, embedding).
    pub relation: ras_scene::RelationKind,
    /// The other party: an object label/id, `floor` or `wall`.
    pub target: String,
}

/// The vision-language model (`backends.vlm`): progressive discovery and naming (Stages 1–2),
/// scene-graph relations (Stage 5) and, in the `vlm-materials` variant, materials;
/// the real client words its requests with [`vlm_prompts`].
pub trait Vlm: Send + Sync {
    /// Backend name, for messages and provenance.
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
    /// The material most of object `label` (highlighted by `mask`) is made of: one of
    /// `choices`, as given. Optional: a VLM that cannot say is refused by the node that asks.
    fn material(
        &self,
        _image: &Image,
        _mask: &Mask,
        _label: &str,
        _choices: &[String],
    ) -> Result<String, BackendError> {
        Err(BackendError::Failed {
            backend: self.name().to_string(),
            message: "this VLM backend does not answer material queries".into(),
        })
    }
    /// The everyday name of the object highlighted by `mask` in `image` (normalised), or
    /// `None` when the model says the region is not one object. Optional, like
    /// [`Vlm::material`]: `dedup.canonical_labels` asks it once per view to vote on each
    /// instance's label.
    fn name_object(&self, _image: &Image, _mask: &Mask) -> Result<Option<String>, BackendError> {
        Err(BackendError::Failed {
            backend: self.name().to_string(),
            message: "this VLM backend does not answer naming queries".into(),
        })
    }
}

impl registry::Knobs for vggt_onnx::VggtOnnxConfig {
    fn check(&self) -> Result<(), registry::FieldError> {
        registry::positive("input_width", self.input_width.into())?;
        registry::positive("max_frames", self.max_frames as u64)
    }
}
impl registry::Knobs for sam3_onnx::Sam3OnnxConfig {
    fn check(&self) -> Result<(), registry::FieldError> {
        registry::unit("score_threshold", self.score_threshold.into())
    }
}
impl registry::Knobs for mast3r_onnx::Mast3rOnnxConfig {
    fn check(&self) -> Result<(), registry::FieldError> {
        registry::positive("input_width", self.input_width.into())?;
        registry::positive("stride", self.stride.into())
    }
}
impl registry::Knobs for ClassicalMatcherConfig {}
#[cfg(feature = "http")]
impl registry::Knobs for asset_http::Sam3dHttpConfig {
    fn check(&self) -> Result<(), registry::FieldError> {
        registry::non_negative("timeout_s", self.timeout_s)
    }
}
#[cfg(feature = "http")]
impl registry::Knobs for OpenAiVlmConfig {}

/// The real backends of this crate, by role and name.
fn builtin_entries(r: &mut BackendRegistry) {
    use registry::Entry;
    use std::sync::Arc;
    r.register(
        Entry::new::<vggt_onnx::VggtOnnxConfig, _>(
            Role::Geometry,
            "vggt-onnx",
            "VGGT through ONNX Runtime",
            &["model"],
            move |c| Ok(Built::Geometry(Arc::new(vggt_onnx::VggtOnnx::new(c)?))),
        )
        .probe(|c: vggt_onnx::VggtOnnxConfig| vggt_onnx::VggtOnnx::new(c).map(|m| m.summary())),
    );
    r.register(
        Entry::new::<sam3_onnx::Sam3OnnxConfig, _>(
            Role::Segment,
            "sam3-onnx",
            "SAM3 (image path) through ONNX Runtime",
            &["dir"],
            |c| Ok(Built::Segment(Arc::new(sam3_onnx::Sam3Onnx::new(c)?))),
        )
        .probe(|c: sam3_onnx::Sam3OnnxConfig| sam3_onnx::Sam3Onnx::new(c).map(|m| m.summary())),
    );
    r.register(
        Entry::new::<mast3r_onnx::Mast3rOnnxConfig, _>(
            Role::Match,
            "mast3r-onnx",
            "MASt3R through ONNX Runtime",
            &["model"],
            |c| Ok(Built::Match(shared_mast3r(c)?)),
        )
        .probe(|c: mast3r_onnx::Mast3rOnnxConfig| {
            mast3r_onnx::Mast3rOnnx::new(c).map(|m| m.summary())
        }),
    );
    r.register(Entry::new::<ClassicalMatcherConfig, _>(
        Role::Match,
        "classical",
        "classical matcher (Shi-Tomasi + BRIEF + mutual check, no weights)",
        &[],
        |c| Ok(Built::Match(Arc::new(ClassicalMatcher::new(c)))),
    ));
    #[cfg(feature = "http")]
    http_entries(r);
}

/// The HTTP backends of this crate (feature `http`).
#[cfg(feature = "http")]
fn http_entries(r: &mut BackendRegistry) {
    use registry::Entry;
    use std::sync::Arc;
    r.register(
        Entry::new::<asset_http::Sam3dHttpConfig, _>(
            Role::Asset,
            "sam3d-http",
            "SAM 3D Objects behind scripts/sam3d_service.py",
            &[],
            |c| Ok(Built::Asset(Arc::new(asset_http::Sam3dHttp::new(c)))),
        )
        .probe(|c: asset_http::Sam3dHttpConfig| {
            let url = c.url.clone();
            asset_http::Sam3dHttp::new(c)
                .health()
                .map(|a| format!("service at {url} is up (adapter {a})"))
        }),
    );
    r.register(
        Entry::new::<OpenAiVlmConfig, _>(
            Role::Vlm,
            "openai",
            "an OpenAI-compatible VLM server (vLLM, SGLang, llama.cpp, Ollama)",
            &[],
            |c| Ok(Built::Vlm(Arc::new(OpenAiVlm::new(c)?))),
        )
        .probe(|c: OpenAiVlmConfig| {
            let v = OpenAiVlm::new(c)?;
            let img = Image::new(64, 48, 3);
            v.discover(&img, &[]).map(|objs| {
                format!(
                    "server answered a discovery prompt ({} objects in a blank image)",
                    objs.len()
                )
            })
        }),
    );
}

/// One MASt3R session per process and config: every object's alignment asks for the matcher,
/// and reloading MASt3R (a 1-3 GB file, its GPU memory and CUDA kernel selection) per object
/// cost more than its matching. Sessions serialise their runs.
fn shared_mast3r(
    c: mast3r_onnx::Mast3rOnnxConfig,
) -> Result<std::sync::Arc<mast3r_onnx::Mast3rOnnx>, BackendError> {
    use std::collections::HashMap;
    use std::sync::{Arc, Mutex, OnceLock};
    static LOADED: OnceLock<Mutex<HashMap<String, Arc<mast3r_onnx::Mast3rOnnx>>>> = OnceLock::new();
    let key = serde_json::to_string(&c).unwrap_or_default();
    let mut loaded = LOADED
        .get_or_init(Default::default)
        .lock()
        .unwrap_or_else(|e| e.into_inner());
    if let Some(m) = loaded.get(&key) {
        return Ok(m.clone());
    }
    let m = Arc::new(mast3r_onnx::Mast3rOnnx::new(c)?);
    loaded.insert(key, m.clone());
    Ok(m)
}
