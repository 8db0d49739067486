//! Simulated model backends for C3DR-Synth scenes.
//!
//! These are documented simulations, not the models: each reads a synthetic scene's ground
//! truth and adds the errors the real model makes, with every error rate a config knob. They
//! exist so that the whole method runs, and can be measured, on machines without weights or
//! GPUs. Each implements the `ras-backends` trait of the real model it stands in for and is
//! registered under the name `sim` ([`register`]); the nodes cannot tell them apart from a real
//! model and know nothing of ground truth.
//!
//! Every simulated backend reads its ground truth from its own config: `ground_truth: SCENE`
//! (a scene folder written by `ras synth`). That path is a declared file of the backend, so the
//! scene's content enters the cache key of every node that uses it. A simulator learns which
//! frame or object it is asked about only from what a real model gets too: the frame's index in
//! the video, the object's mask in its view (whose pixels it looks up in the ground-truth
//! instance ids), the pose the asset was rendered at.
//!
//! | role | simulates | module |
//! | --- | --- | --- |
//! | geometry | VGGT | [`geometry`] |
//! | segment | SAM3 | [`segment`] |
//! | vlm | a VLM, served over the OpenAI protocol | [`vlm`], [`vlm_server`] |
//! | asset | SAM 3D Objects | [`asset`] |
//! | match | MASt3R | [`matcher`] |

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};

use nalgebra::{Point3, UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use ras_backends::registry::FieldError;
use ras_backends::{BackendError, BackendRegistry};
use ras_scene::Sim3;
use ras_synth::loader::{load_scene, LoadedScene};
use ras_synth::room::STRUCTURE_ID_BASE;

pub mod asset;
pub mod geometry;
pub mod matcher;
pub mod segment;
pub mod shape;
pub mod vlm;
pub mod vlm_server;
pub mod vocabulary;

/// The name every simulated backend is registered under.
pub const NAME: &str = "sim";

/// The presets every simulated backend's knobs come in: `easy` (the type's `Default`, the
/// simulation the project was developed on) and `realistic` (each error set from the real
/// model's published figures where they could be found; each knob's doc says where from).
pub const PRESETS: &[&str] = &["easy", "realistic"];

/// A config type with named presets of its knobs.
pub trait Presets: Sized + Default + serde::Serialize + serde::de::DeserializeOwned {
    /// The `realistic` preset.
    fn realistic() -> Self;

    /// The knobs of preset `name` (`easy` is `Default`), `None` for an unknown name.
    fn preset(name: &str) -> Option<Self> {
        match name {
            "easy" => Some(Self::default()),
            "realistic" => Some(Self::realistic()),
            _ => None,
        }
    }
}

/// A config section read with its presets: `preset: NAME` (default `easy`) chooses the values
/// every field not named in the section takes; named fields override them. It is the section
/// type the registry sees, so `preset` enters cache keys like every knob.
#[derive(Clone, Debug, Default)]
pub struct WithPreset<C>(pub C);

impl<C: Presets> serde::Serialize for WithPreset<C> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.0.serialize(s)
    }
}

impl<'de, C: Presets> serde::Deserialize<'de> for WithPreset<C> {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        let v = serde_json::Value::deserialize(d)?;
        let name = match v.get("preset") {
            None => "easy",
            Some(p) => p
                .as_str()
                .ok_or_else(|| D::Error::custom("`preset` must be a string (easy, realistic)"))?,
        };
        let base = C::preset(name).ok_or_else(|| {
            D::Error::custom(format!(
                "unknown preset `{name}` (known: {})",
                PRESETS.join(", ")
            ))
        })?;
        let mut merged = serde_json::to_value(base).map_err(D::Error::custom)?;
        if let (Some(m), Some(over)) = (merged.as_object_mut(), v.as_object()) {
            for (k, x) in over {
                m.insert(k.clone(), x.clone());
            }
        } else if !v.is_null() {
            return Err(D::Error::custom("a backend section must be a mapping"));
        }
        serde_json::from_value(merged)
            .map(WithPreset)
            .map_err(D::Error::custom)
    }
}

impl<C: ras_backends::registry::Knobs> ras_backends::registry::Knobs for WithPreset<C> {
    fn check(&self) -> Result<(), FieldError> {
        self.0.check()
    }
}

/// `preset` must name a known preset (the deserialiser already refuses others; this names the
/// field for `ras config check`).
pub fn check_preset(name: &str) -> Result<(), FieldError> {
    if PRESETS.contains(&name) {
        Ok(())
    } else {
        Err(FieldError::field(
            "preset",
            format!("unknown preset `{name}` (known: {})", PRESETS.join(", ")),
        ))
    }
}

pub(crate) fn easy() -> String {
    "easy".into()
}

/// Registers the simulated backend of every role (and `sim-inprocess`, the VLM without HTTP).
pub fn register(reg: &mut BackendRegistry) {
    geometry::register(reg);
    segment::register(reg);
    vlm::register(reg);
    asset::register(reg);
    matcher::register(reg);
}

/// The built-in real backends plus every simulated one.
pub fn registry_with_simulation() -> BackendRegistry {
    let mut r = BackendRegistry::builtin();
    register(&mut r);
    r
}

/// Whether `dir` is a C3DR-Synth scene folder with ground truth (what `ras synth` writes).
pub fn is_scene(dir: &Path) -> bool {
    dir.join("cameras.json").is_file() && dir.join("gt/scene.json").is_file()
}

/// `ground_truth` must name a scene; the message says how.
pub fn require_ground_truth(p: &Path) -> Result<(), FieldError> {
    if p.as_os_str().is_empty() {
        return Err(FieldError::field(
            "ground_truth",
            "missing: a simulated backend reads a C3DR-Synth scene's ground truth; set `ground_truth: SCENE_FOLDER` (ras run fills it from --input when the input is such a scene), or configure a real backend (see configs/real-models.yaml)",
        ));
    }
    Ok(())
}

pub(crate) fn fail(backend: &str, message: impl Into<String>) -> BackendError {
    BackendError::Failed {
        backend: backend.into(),
        message: message.into(),
    }
}

/// Ground truth of a scene, loaded once per process and shared by every simulated backend.
pub fn scene(dir: &Path) -> Result<Arc<LoadedScene>, BackendError> {
    static SCENES: OnceLock<Mutex<HashMap<PathBuf, Arc<LoadedScene>>>> = OnceLock::new();
    let map = SCENES.get_or_init(Default::default);
    let key = dir.to_path_buf();
    if let Some(s) = map.lock().expect("scene cache").get(&key) {
        return Ok(s.clone());
    }
    let s = Arc::new(load_scene(&key).map_err(|e| {
        fail(
            NAME,
            format!(
                "cannot load the ground truth of {}: {e} (`ground_truth` must be a scene folder written by `ras synth`)",
                key.display()
            ),
        )
    })?);
    map.lock().expect("scene cache").insert(key, s.clone());
    Ok(s)
}

/// The world frame a VGGT-like model would report for this scene: the first camera's frame,
/// scaled so that the first frame's median depth is 1. Ground truth maps into it with this
/// similarity (room -> model world). Simulated geometry and assets share it, so they agree
/// with each other exactly as a real pipeline's models would not have to.
pub fn model_world(scene: &LoadedScene) -> Sim3 {
    let cam0 = scene.cameras[0].world_to_camera;
    let d = ras_synth::loader::read_depth(&scene.dir, 0).ok();
    let mut depths: Vec<f32> = d
        .map(|m| m.data.into_iter().filter(|v| *v > 0.0).collect())
        .unwrap_or_default();
    depths.sort_by(f32::total_cmp);
    let median = depths
        .get(depths.len() / 2)
        .copied()
        .unwrap_or(1.0)
        .max(1e-3) as f64;
    let s = 1.0 / median;
    Sim3::new(s, cam0.rotation, cam0.translation.vector * s)
}

/// A deterministic RNG for one purpose: `seed` mixed with `salt`, so draws for different
/// purposes (frames, objects) do not shift each other.
pub fn rng(seed: u64, salt: &str) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(ras_backends::seed_with(seed, salt))
}

/// A standard normal sample (Box-Muller).
pub fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
    use rand::Rng;
    let u1: f64 = rng.random::<f64>().max(1e-12);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

/// A small random rotation with angle ~ N(0, sigma_deg) about a random axis.
pub fn small_rotation(rng: &mut ChaCha8Rng, sigma_deg: f64) -> UnitQuaternion<f64> {
    let axis = Vector3::new(gaussian(rng), gaussian(rng), gaussian(rng));
    if axis.norm() < 1e-9 {
        return UnitQuaternion::identity();
    }
    UnitQuaternion::from_scaled_axis(axis.normalize() * (gaussian(rng) * sigma_deg).to_radians())
}

/// Ground-truth instance ids of frame `i` (0 = nothing, >= [`STRUCTURE_ID_BASE`] room structure).
pub fn instances(dir: &Path, i: usize) -> Result<Vec<u32>, BackendError> {
    ras_synth::loader::read_instances(dir, i).map_err(|e| fail(NAME, e.to_string()))
}

/// The ground-truth object a mask of frame `frame` mostly covers: `(id, pixels)` of the most
/// frequent object id under the mask (ties to the smaller id), as a real model's output would
/// be matched to ground truth.
pub fn object_under(
    scene: &LoadedScene,
    frame: usize,
    mask: &ras_scene::Mask,
) -> Result<Option<(u32, usize)>, BackendError> {
    let ids = instances(&scene.dir, frame)?;
    let mut counts: HashMap<u32, usize> = HashMap::new();
    for (id, m) in ids.iter().zip(&mask.data) {
        if *m != 0 && *id > 0 && *id < STRUCTURE_ID_BASE {
            *counts.entry(*id).or_default() += 1;
        }
    }
    Ok(counts
        .into_iter()
        .max_by_key(|(id, n)| (*n, std::cmp::Reverse(*id))))
}

/// `[f32; 3]` as a `Point3<f64>`.
pub fn point(p: [f32; 3]) -> Point3<f64> {
    Point3::new(p[0] as f64, p[1] as f64, p[2] as f64)
}
