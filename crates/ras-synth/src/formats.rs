//! On-disk schemas of a C3DR-Synth scene folder (`cameras.json`, `gt/scene.json`).
//!
//! Folder layout (all paths relative to the scene folder):
//! - `frames/NNNNNN.png`: RGB8 video frames (sRGB), N from 000000.
//! - `depth/NNNNNN.png`: 16-bit grey PNG, metric camera-space z in millimetres (rounded),
//!   0 = no surface. Max representable depth 65.535 m.
//! - `instances/NNNNNN.png`: 16-bit grey PNG of instance ids. Objects have ids 1..N (as in
//!   `gt/scene.json`); room structure has ids from [`crate::room::STRUCTURE_ID_BASE`]
//!   (floor 1000, ceiling 1001, wall i = 1002 + i), listed under `structure`, not `objects`;
//!   0 = nothing hit.
//! - `cameras.json`: [`CamerasFile`].
//! - `gt/scene.json`: [`SceneFile`]; `gt/scene.glb`: all objects and structure (see
//!   [`crate::writer`]); `gt/objects/<id>_<label>.glb`: each object in its canonical frame.
//! - `video.mp4`: H.264 of the frames, only when `ffmpeg` was on PATH.
//!
//! Keys are serialised in struct order (stable); floats use shortest round-trip formatting.

use crate::obb::Aabb;
use crate::scene::Relation;
use serde::{Deserialize, Serialize};

pub const CAMERAS_SCHEMA: &str = "ras-synth/cameras";
pub const SCENE_SCHEMA: &str = "ras-synth/scene";
/// Version of both JSON schemas.
pub const SCHEMA_VERSION: u32 = 1;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct IntrinsicsJson {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub width: u32,
    pub height: u32,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FrameCamera {
    pub index: usize,
    /// Relative path of the RGB frame.
    pub image: String,
    pub intrinsics: IntrinsicsJson,
    /// 3x4 `[R|t]` rows, world -> camera, OpenCV axes (x right, y down, z forward).
    pub world_to_camera: [[f64; 4]; 3],
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CamerasFile {
    pub schema: String,
    pub version: u32,
    /// Human-readable statement of the conventions.
    pub convention: String,
    pub fps: u32,
    pub frames: Vec<FrameCamera>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GeneratorJson {
    pub name: String,
    /// Crate version of ras-synth.
    pub crate_version: String,
    /// [`crate::GENERATOR_VERSION`]: same seed + same version = same scene.
    pub generator_version: u32,
    pub seed: u64,
    pub preset: String,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WallJson {
    pub index: usize,
    /// Instance id of the wall in `instances/*.png`.
    pub id: u32,
    /// Inward unit normal; room points p satisfy `normal . p >= offset`.
    pub normal: [f64; 3],
    pub offset: f64,
    pub length: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RoomJson {
    /// Extent along x (room spans -width/2..width/2).
    pub width: f64,
    /// Extent along y.
    pub depth: f64,
    pub height: f64,
    pub floor_z: f64,
    pub walls: Vec<WallJson>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StructureJson {
    pub id: u32,
    pub name: String,
}

/// Canonical -> world similarity: `x_world = scale * R * x + translation`, written exactly as
/// a prediction's `scene.json` writes poses (one struct for both, so the two cannot drift).
pub use ras_scene::scene_json::Pose as PoseJson;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObjectJson {
    pub id: u32,
    pub label: String,
    pub synonyms: Vec<String>,
    /// "floor", "small", "wall" or "embedded": how it is mounted.
    pub mount: String,
    /// Relative path of the canonical mesh (GLB).
    pub mesh: String,
    pub pose: PoseJson,
    /// Bbox of the canonical mesh (y up, +z front, origin bottom-centre).
    pub canonical_bbox: Aabb,
    /// Axis-aligned world bbox (z up).
    pub world_bbox: Aabb,
    pub relations: Vec<Relation>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SceneFile {
    pub schema: String,
    pub version: u32,
    pub generator: GeneratorJson,
    /// "world: metres, z up, floor z = 0; assets: y up, +z front, origin bottom-centre".
    pub frames: String,
    pub depth_encoding: String,
    pub frame_count: usize,
    pub room: RoomJson,
    pub structure: Vec<StructureJson>,
    pub objects: Vec<ObjectJson>,
}

/// File stem of an object's files: `<id>_<label with spaces as underscores>`.
pub fn object_stem(id: u32, label: &str) -> String {
    format!("{id}_{}", label.replace(' ', "_"))
}

/// Relative path of frame `i` in a sub-folder (`frames`, `depth`, `instances`).
pub fn frame_path(kind: &str, i: usize) -> String {
    format!("{kind}/{i:06}.png")
}
