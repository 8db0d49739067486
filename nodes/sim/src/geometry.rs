//! Simulated geometry (VGGT stand-in): ground-truth depth and cameras with what VGGT gets
//! wrong: an arbitrary world frame and scale (the first camera's frame, median depth 1),
//! relative depth noise, and camera pose noise.

use std::path::PathBuf;
use std::sync::Arc;

use nalgebra::{Isometry3, Translation3};
use ras_backends::registry::{non_negative, Entry, FieldError, Knobs, Role};
use ras_backends::{BackendError, BackendRegistry, Built, GeometryBackend, GeometryEstimate};
use ras_scene::{Camera, FloatMap, Image};
use serde::{Deserialize, Serialize};

use crate::{fail, gaussian, model_world, require_ground_truth, rng, scene, small_rotation};

/// `backends.geometry` with `backend: sim`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimGeometryConfig {
    /// The C3DR-Synth scene whose ground truth is simulated.
    pub ground_truth: PathBuf,
    /// Relative standard deviation of depth noise.
    pub depth_noise: f64,
    /// Camera rotation noise (degrees) and translation noise (fraction of scene scale).
    pub rotation_noise_deg: f64,
    pub translation_noise: f64,
    pub seed: u64,
}

impl Default for SimGeometryConfig {
    fn default() -> Self {
        SimGeometryConfig {
            ground_truth: PathBuf::new(),
            depth_noise: 0.01,
            rotation_noise_deg: 0.2,
            translation_noise: 0.005,
            seed: 11,
        }
    }
}

impl Knobs for SimGeometryConfig {
    fn check(&self) -> Result<(), FieldError> {
        require_ground_truth(&self.ground_truth)?;
        non_negative("depth_noise", self.depth_noise)?;
        non_negative("rotation_noise_deg", self.rotation_noise_deg)?;
        non_negative("translation_noise", self.translation_noise)
    }
}

pub(crate) fn register(reg: &mut BackendRegistry) {
    reg.register(
        Entry::new::<SimGeometryConfig, _>(
            Role::Geometry,
            crate::NAME,
            "simulated VGGT: ground-truth depth and cameras of a C3DR-Synth scene, with noise",
            &["ground_truth"],
            |c| Ok(Built::Geometry(Arc::new(SimGeometry { cfg: c }))),
        )
        .simulated(),
    );
}

pub struct SimGeometry {
    pub cfg: SimGeometryConfig,
}

impl GeometryBackend for SimGeometry {
    fn name(&self) -> &str {
        "sim-geometry"
    }

    fn estimate(&self, _frames: &[Image]) -> Result<GeometryEstimate, BackendError> {
        Err(fail(
            "sim-geometry",
            "the simulated geometry needs each frame's index in the video (estimate_frames)",
        ))
    }

    fn estimate_frames(
        &self,
        frames: &[Image],
        indices: &[usize],
    ) -> Result<GeometryEstimate, BackendError> {
        let cfg = &self.cfg;
        let scene = scene(&cfg.ground_truth)?;
        let world = model_world(&scene);
        let inv = world.inverse();
        let mut out = GeometryEstimate::default();
        for (&src, img) in indices.iter().zip(frames) {
            let gt = scene.cameras.get(src).ok_or_else(|| {
                fail(
                    "sim-geometry",
                    format!("the ground-truth scene has no camera for frame {src}"),
                )
            })?;
            let mut rng = rng(cfg.seed, &format!("geometry/{src}"));
            // A camera in the model world: x_cam = R_gt x_room + t_gt, x_room = inv(x_model).
            let iso = gt.world_to_camera;
            let r = iso.rotation * inv.rotation;
            let t = iso.rotation * (inv.translation) + iso.translation.vector;
            // x_cam (metres) = s_inv R x_model + t; the model reports depth in model units, i.e.
            // x_cam_model = world.scale * x_cam, so the camera is R, t * world.scale.
            let t_model = t * world.scale;
            let noise_r = small_rotation(&mut rng, cfg.rotation_noise_deg);
            let noise_t =
                nalgebra::Vector3::new(gaussian(&mut rng), gaussian(&mut rng), gaussian(&mut rng))
                    * cfg.translation_noise;
            let cam = Camera {
                intrinsics: gt.intrinsics,
                world_to_camera: Isometry3::from_parts(
                    Translation3::from(t_model + noise_t),
                    noise_r * r,
                ),
            };
            let d = ras_synth::loader::read_depth(&scene.dir, src)
                .map_err(|e| fail("sim-geometry", e.to_string()))?;
            if (d.width, d.height) != (img.width, img.height) {
                return Err(fail(
                    "sim-geometry",
                    format!(
                        "frame {src} is {}x{} but the ground truth's is {}x{}: the input is not this scene's video",
                        img.width, img.height, d.width, d.height
                    ),
                ));
            }
            let mut noisy = FloatMap::new(d.width, d.height);
            let mut conf = FloatMap::new(d.width, d.height);
            for (i, &z) in d.data.iter().enumerate() {
                if z > 0.0 {
                    let e = cfg.depth_noise * gaussian(&mut rng);
                    noisy.data[i] = (z as f64 * world.scale * (1.0 + e)) as f32;
                    conf.data[i] = (1.0 / (1.0 + 10.0 * e.abs())) as f32 * 5.0;
                }
            }
            out.cameras.push(cam);
            out.depth.push(noisy);
            out.depth_confidence.push(conf);
        }
        Ok(out)
    }
}
