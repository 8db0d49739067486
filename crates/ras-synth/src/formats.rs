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

/// `schema` of `cameras.json`.
pub const CAMERAS_SCHEMA: &str = "ras-synth/cameras";
/// `schema` of `gt/scene.json`.
pub const SCENE_SCHEMA: &str = "ras-synth/scene";
/// Version of both JSON schemas.
pub const SCHEMA_VERSION: u32 = 1;

/// Pinhole intrinsics of one frame (pixels; principal point in pixel coordinates).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct IntrinsicsJson {
    /// Focal length along x (pixels).
    pub fx: f64,
    /// Focal length along y (pixels).
    pub fy: f64,
    /// Principal point x (pixels).
    pub cx: f64,
    /// Principal point y (pixels).
    pub cy: f64,
    /// Image width (pixels).
    pub width: u32,
    /// Image height (pixels).
    pub height: u32,
}

/// The camera of one video frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FrameCamera {
    /// Frame number (`frames/NNNNNN.png`).
    pub index: usize,
    /// Relative path of the RGB frame.
    pub image: String,
    /// Intrinsics (constant over a scene, repeated per frame so a file is self-contained).
    pub intrinsics: IntrinsicsJson,
    /// 3x4 `[R|t]` rows, world -> camera, OpenCV axes (x right, y down, z forward).
    pub world_to_camera: [[f64; 4]; 3],
}

/// `cameras.json`: every frame's camera.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CamerasFile {
    /// [`CAMERAS_SCHEMA`].
    pub schema: String,
    /// [`SCHEMA_VERSION`].
    pub version: u32,
    /// Human-readable statement of the conventions.
    pub convention: String,
    /// Frame rate of the video (frames per second).
    pub fps: u32,
    /// One entry per frame, in frame order.
    pub frames: Vec<FrameCamera>,
}

/// What produced a scene (`generator` in `gt/scene.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GeneratorJson {
    /// Always `ras-synth`.
    pub name: String,
    /// Crate version of ras-synth.
    pub crate_version: String,
    /// [`crate::GENERATOR_VERSION`]: same seed + same version = same scene.
    pub generator_version: u32,
    /// The seed the scene was generated from.
    pub seed: u64,
    /// `small`, `medium` or `hard` ([`crate::Preset`]).
    pub preset: String,
}

/// A wall of the ground-truth room (see [`crate::room::Wall`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WallJson {
    /// Index into `room.walls` (the target relations name).
    pub index: usize,
    /// Instance id of the wall in `instances/*.png`.
    pub id: u32,
    /// Inward unit normal; room points p satisfy `normal . p >= offset`.
    pub normal: [f64; 3],
    /// Plane offset (metres): see `normal`.
    pub offset: f64,
    /// Length of the wall along its tangent (metres).
    pub length: f64,
}

/// The room shell (world frame: z up, floor at z = 0, metres).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RoomJson {
    /// Extent along x (room spans -width/2..width/2).
    pub width: f64,
    /// Extent along y.
    pub depth: f64,
    /// Floor-to-ceiling height (metres).
    pub height: f64,
    /// Floor height (always 0 in the world frame).
    pub floor_z: f64,
    /// The four walls, counter-clockwise seen from above.
    pub walls: Vec<WallJson>,
}

/// A piece of room structure in `instances/*.png` (floor, ceiling, walls).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StructureJson {
    /// Instance id (from [`crate::room::STRUCTURE_ID_BASE`]).
    pub id: u32,
    /// `floor`, `ceiling` or `wall_<i>`.
    pub name: String,
}

/// Canonical -> world similarity: `x_world = scale * R * x + translation`, written exactly as
/// a prediction's `scene.json` writes poses (one struct for both, so the two cannot drift).
pub use ras_scene::scene_json::Pose as PoseJson;

/// One ground-truth object of `gt/scene.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObjectJson {
    /// Instance id (1..N) in `instances/*.png`.
    pub id: u32,
    /// Category label ([`crate::Category::label`]).
    pub label: String,
    /// Other names of the same concept (matching accepts them).
    pub synonyms: Vec<String>,
    /// "floor", "small", "wall" or "embedded": how it is mounted.
    pub mount: String,
    /// Relative path of the canonical mesh (GLB).
    pub mesh: String,
    /// Canonical → world pose.
    pub pose: PoseJson,
    /// Bbox of the canonical mesh (y up, +z front, origin bottom-centre).
    pub canonical_bbox: Aabb,
    /// Axis-aligned world bbox (z up).
    pub world_bbox: Aabb,
    /// Scene-graph edges (support, wall attachment, embedding) with typed targets.
    pub relations: Vec<Relation>,
}

/// `gt/scene.json`: the ground truth of a scene folder.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SceneFile {
    /// [`SCENE_SCHEMA`].
    pub schema: String,
    /// [`SCHEMA_VERSION`].
    pub version: u32,
    /// Generator name, version, seed and preset: enough to regenerate the scene.
    pub generator: GeneratorJson,
    /// "world: metres, z up, floor z = 0; assets: y up, +z front, origin bottom-centre".
    pub frames: String,
    /// How `depth/*.png` encodes depth (in words; see the module docs).
    pub depth_encoding: String,
    /// Number of video frames.
    pub frame_count: usize,
    /// The room shell.
    pub room: RoomJson,
    /// Floor, ceiling and walls with their instance ids.
    pub structure: Vec<StructureJson>,
    /// Every object, in id order.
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
