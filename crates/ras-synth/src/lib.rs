//! C3DR-Synth: procedural indoor scenes with casual-video camera paths and full ground truth.
//!
//! This is the project's own benchmark and its out-of-the-box default input: no model weights
//! are available on the project's machines, so the pipeline is exercised end to end on scenes
//! whose every answer (objects, labels, poses, meshes, relations, cameras, depth, instance
//! masks) is known. [`generate`] builds a scene deterministically from a seed;
//! [`write_scene`] renders it as a handheld video with ground truth; [`load_scene`] reads
//! it back for simulated model backends and metrics.
//!
//! Running it:
//! - from code: [`run_synth`]`(seed, preset, out, &SynthOptions::default())` (creates a
//!   renderer, generates, writes; [`run::run_synth_reporting`] also reports rendered frames
//!   to a callback, which the `ras` binary draws as a progress bar);
//! - from a checkout: `cargo run -p ras-synth --example synth -- 0 small /tmp/scene0`;
//!   `--example timing -- 0 small` breaks the time down. Rendering needs a GPU or a CPU
//!   Vulkan driver (`apt-get install mesa-vulkan-drivers libvulkan1`).
//!
//! The folder layout and file encodings are documented in [`formats`].
//!
//! Frames: world z up, floor z = 0, metres; cameras OpenCV (x right, y down, z forward);
//! object meshes in the asset canonical frame (y up, +z front, origin bottom-centre).

pub mod camera_path;
pub mod error;
pub mod formats;
pub mod freespace;
pub mod furniture;
pub mod loader;
pub mod obb;
pub mod options;
pub mod placement;
pub mod primitives;
pub mod room;
pub mod run;
pub mod scene;
pub mod textures;
pub mod writer;

pub use error::SynthError;
pub use furniture::{Category, Mount};
pub use loader::{load_scene, load_structure, read_depth, read_frame, read_instances, LoadedScene};
pub use obb::{Aabb, Obb};
pub use options::{Preset, SynthOptions, UnknownPreset};
pub use room::{Room, Structure, Wall};
pub use run::run_synth;
pub use scene::{generate, Relation, SceneObject, SupportTarget, SynthScene, GENERATOR_VERSION};
pub use writer::{write_scene, write_scene_with_progress, SynthSummary};
