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
    /// Which preset the knobs not named here take (`easy` or `realistic`).
    pub preset: String,
    /// Relative standard deviation of per-pixel depth noise.
    ///
    /// Realistic 0.03. The VGGT paper (arXiv 2503.11651) reports its depth and point-map
    /// accuracy on DTU and ETH3D, not as an indoor relative error this project could read; no
    /// figure was found in the references available here. 3% is a stated assumption: the
    /// relative depth error feed-forward multi-view models are usually credited with indoors,
    /// three times the `easy` 1%.
    pub depth_noise: f64,
    /// Camera rotation noise (degrees) and translation noise (fraction of scene scale).
    ///
    /// Realistic 0.5° and 0.01. VGGT's pose tables report AUC over angular thresholds, which
    /// this project could not read; the values are assumptions (a feed-forward model's
    /// per-frame pose is good to a fraction of a degree on a smooth handheld video).
    pub rotation_noise_deg: f64,
    /// See `rotation_noise_deg`.
    pub translation_noise: f64,
    /// Standard deviation of a per-frame relative depth scale error (the whole depth map of a
    /// frame is off by one factor, the camera is not): the inconsistency across frames that
    /// makes one object's fragments from different frames disagree in 3D. Realistic 0.01, an
    /// assumption (no published figure found).
    pub depth_scale_drift: f64,
    /// Seed of every noise draw (same seed, same geometry).
    pub seed: u64,
}

impl Default for SimGeometryConfig {
    fn default() -> Self {
        SimGeometryConfig {
            ground_truth: PathBuf::new(),
            depth_noise: 0.01,
            rotation_noise_deg: 0.2,
            translation_noise: 0.005,
            preset: crate::easy(),
            depth_scale_drift: 0.0,
            seed: 11,
        }
    }
}

impl crate::Presets for SimGeometryConfig {
    fn realistic() -> Self {
        SimGeometryConfig {
            preset: "realistic".into(),
            depth_noise: 0.03,
            rotation_noise_deg: 0.5,
            translation_noise: 0.01,
            depth_scale_drift: 0.01,
            ..SimGeometryConfig::default()
        }
    }
}

impl Knobs for SimGeometryConfig {
    fn check(&self) -> Result<(), FieldError> {
        require_ground_truth(&self.ground_truth)?;
        crate::check_preset(&self.preset)?;
        non_negative("depth_scale_drift", self.depth_scale_drift)?;
        non_negative("depth_noise", self.depth_noise)?;
        non_negative("rotation_noise_deg", self.rotation_noise_deg)?;
        non_negative("translation_noise", self.translation_noise)
    }
}

pub(crate) fn register(reg: &mut BackendRegistry) {
    reg.register(
        Entry::new::<crate::WithPreset<SimGeometryConfig>, _>(
            Role::Geometry,
            crate::NAME,
            "simulated VGGT: ground-truth depth and cameras of a C3DR-Synth scene, with noise",
            &["ground_truth"],
            |c| Ok(Built::Geometry(Arc::new(SimGeometry { cfg: c.0 }))),
        )
        .simulated(),
    );
}

/// The simulated geometry estimator: the scene's ground-truth depth and cameras, with
/// [`SimGeometryConfig`]'s noise, in [`crate::model_world`] (the first camera's frame at unit
/// median depth, as a feed-forward model reports it).
pub struct SimGeometry {
    /// Its knobs.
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
        // Frames are independent (one random stream per frame index), so they are simulated
        // in parallel and collected in order: the same estimate as a sequential loop.
        use rayon::prelude::*;
        let per_frame: Vec<Result<(Camera, FloatMap, FloatMap), BackendError>> = indices
            .par_iter()
            .zip(frames.par_iter())
            .map(|(&src, img)| {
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
            // Drawn after the camera noise, so the `easy` stream (no drift) is unchanged.
            let frame_scale = if cfg.depth_scale_drift > 0.0 {
                1.0 + cfg.depth_scale_drift * gaussian(&mut rng)
            } else {
                1.0
            };
            let mut noisy = FloatMap::new(d.width, d.height);
            let mut conf = FloatMap::new(d.width, d.height);
            for (i, &z) in d.data.iter().enumerate() {
                if z > 0.0 {
                    let e = cfg.depth_noise * gaussian(&mut rng);
                    noisy.data[i] = (z as f64 * world.scale * frame_scale * (1.0 + e)) as f32;
                    conf.data[i] = (1.0 / (1.0 + 10.0 * e.abs())) as f32 * 5.0;
                }
            }
            Ok((cam, noisy, conf))
            })
            .collect();
        let mut out = GeometryEstimate::default();
        for r in per_frame {
            let (cam, noisy, conf) = r?;
            out.cameras.push(cam);
            out.depth.push(noisy);
            out.depth_confidence.push(conf);
        }
        Ok(out)
    }
}
