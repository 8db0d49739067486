//! Simulated model backends for C3DR-Synth scenes.
//!
//! These are documented simulations, not the models: each reads the scene's ground truth and
//! adds the errors the real model makes, with every error rate a config parameter. They exist so
//! that the whole method runs, and can be measured, on machines without weights or GPUs.
//! Real backends live in `ras-backends` and are selected by config.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};

use nalgebra::{Point3, UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use ras_engine::NodeError;
use ras_scene::Sim3;
use ras_synth::loader::{load_scene, LoadedScene};

pub mod matcher;
pub mod vlm;

/// Ground truth of a scene, loaded once per process and shared by every simulated node.
pub fn scene(dir: &str) -> Result<Arc<LoadedScene>, NodeError> {
    static SCENES: OnceLock<Mutex<HashMap<PathBuf, Arc<LoadedScene>>>> = OnceLock::new();
    let map = SCENES.get_or_init(Default::default);
    let key = PathBuf::from(dir);
    if let Some(s) = map.lock().expect("scene cache").get(&key) {
        return Ok(s.clone());
    }
    let s = Arc::new(load_scene(&key).map_err(|e| {
        NodeError::failed(format!("simulated backend: cannot load ground truth: {e}"))
    })?);
    map.lock().expect("scene cache").insert(key, s.clone());
    Ok(s)
}

pub fn require_scene_dir(dir: &Option<String>, backend: &str) -> Result<String, NodeError> {
    dir.clone().ok_or_else(|| {
        NodeError::backend(
            backend,
            None,
            "the simulated backend needs a C3DR-Synth scene folder as input (it reads ground truth); for real videos configure a real backend (see configs/real-models.yaml)",
        )
    })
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

pub fn rng(seed: u64, salt: &str) -> ChaCha8Rng {
    let h = blake3_lite(salt);
    ChaCha8Rng::seed_from_u64(seed ^ h)
}

fn blake3_lite(s: &str) -> u64 {
    // FNV-1a: only used to decorrelate seeds, not for security or caching.
    let mut h: u64 = 0xcbf29ce484222325;
    for b in s.bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x100000001b3);
    }
    h
}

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

/// Ground-truth instance ids of frame `i` (0 = nothing, >= 1000 room structure).
pub fn instances(dir: &Path, i: usize) -> Result<Vec<u32>, NodeError> {
    ras_synth::loader::read_instances(dir, i)
        .map_err(|e| NodeError::failed(format!("simulated backend: {e}")))
}

pub fn point(p: [f32; 3]) -> Point3<f64> {
    Point3::new(p[0] as f64, p[1] as f64, p[2] as f64)
}
