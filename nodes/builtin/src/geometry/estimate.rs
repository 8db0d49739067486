//! `geometry.estimate`: cameras and depth for the video (VGGT or a swap, chosen by
//! `backends.geometry`).
//!
//! Backend `sim` (the C3DR-Synth default) reads ground-truth depth and cameras and adds what
//! VGGT gets wrong: an arbitrary world frame and scale (the first camera's frame, median depth
//! 1), relative depth noise, and camera pose noise.

use nalgebra::{Isometry3, Translation3};
use ras_engine::{
    Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs, ParamKind, PortType,
    ResourceClass,
};
use ras_scene::{Camera, FloatMap};
use serde::Deserialize;

use crate::backends::{backend_name, parse};
use crate::data::{input, Frames, Geometry, PortData};
use crate::io::load_frames::select;
use crate::sim;

pub struct Estimate(NodeManifest);

impl Estimate {
    pub fn new() -> Self {
        Estimate(
            NodeManifest::new("geometry.estimate", "1", "Estimates per-frame cameras and depth in one world frame (VGGT or the configured geometry backend).")
                .input("frames", PortType::Frames, "the video")
                .output("geometry", PortType::Geometry, "cameras, depth and confidence")
                .param("max_frames", ParamKind::Int { min: Some(1), max: None }, Some(serde_json::json!(512)), "frames given to the model, evenly spaced (VGGT's memory grows with frames)")
                .backend("geometry")
                .resource(ResourceClass::Gpu),
        )
    }
}

impl Default for Estimate {
    fn default() -> Self {
        Self::new()
    }
}

#[derive(Deserialize)]
#[serde(default, deny_unknown_fields)]
struct SimGeometryConfig {
    backend: String,
    /// Relative standard deviation of depth noise.
    depth_noise: f64,
    /// Camera rotation noise (degrees) and translation noise (fraction of scene scale).
    rotation_noise_deg: f64,
    translation_noise: f64,
    seed: u64,
}

impl Default for SimGeometryConfig {
    fn default() -> Self {
        SimGeometryConfig {
            backend: "sim".into(),
            depth_noise: 0.01,
            rotation_noise_deg: 0.2,
            translation_noise: 0.005,
            seed: 11,
        }
    }
}

impl Node for Estimate {
    fn manifest(&self) -> &NodeManifest {
        &self.0
    }

    fn model_files(
        &self,
        backend: Option<&serde_json::Value>,
        base: &std::path::Path,
    ) -> Vec<std::path::PathBuf> {
        crate::backends::model_paths(backend, base)
    }

    fn run(&self, ctx: &NodeContext<'_>, inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        let frames: Frames = input(inputs, "frames")?;
        let chosen = select(frames.images.len(), 1, ctx.params.usize("max_frames")?);
        let backend = backend_name(ctx.backend);
        let geometry = match backend.as_str() {
            "sim" => {
                let cfg: SimGeometryConfig = parse("geometry", ctx.backend)?;
                simulate(ctx, &frames, &chosen, &cfg)?
            }
            "vggt-onnx" => {
                use ras_backends::vggt_onnx::{VggtOnnx, VggtOnnxConfig};
                use ras_backends::GeometryBackend;
                let cfg: VggtOnnxConfig =
                    crate::backends::real_config("geometry", ctx.backend, ctx.base_dir)?;
                let model = VggtOnnx::new(cfg)
                    .map_err(|e| NodeError::backend("geometry", None, e.to_string()))?;
                let images: Vec<_> = chosen.iter().map(|&f| frames.images[f].clone()).collect();
                let est = model
                    .estimate(&images)
                    .map_err(|e| NodeError::backend("geometry", None, e.to_string()))?;
                Geometry {
                    frames: chosen.clone(),
                    cameras: est.cameras,
                    depth: est.depth,
                    confidence: est.depth_confidence,
                    backend: "vggt-onnx".into(),
                }
            }
            other => {
                return Err(NodeError::backend(
                    "geometry",
                    None,
                    format!("unknown geometry backend `{other}` (available: sim, vggt-onnx)"),
                ));
            }
        };
        Ok(NodeOutputs::new().with("geometry", geometry.to_value()))
    }
}

fn simulate(
    ctx: &NodeContext<'_>,
    frames: &Frames,
    chosen: &[usize],
    cfg: &SimGeometryConfig,
) -> Result<Geometry, NodeError> {
    let dir = sim::require_scene_dir(&frames.scene_dir, "geometry")?;
    let scene = sim::scene(&dir)?;
    let world = sim::model_world(&scene);
    let inv = world.inverse();
    let mut cameras = Vec::new();
    let mut depth = Vec::new();
    let mut confidence = Vec::new();
    for (n, &f) in chosen.iter().enumerate() {
        ctx.check_cancelled()?;
        ctx.progress(n as u64, chosen.len() as u64);
        let src = frames.source_index[f];
        let gt = scene
            .cameras
            .get(src)
            .ok_or_else(|| NodeError::failed(format!("scene has no camera for frame {src}")))?;
        let mut rng = sim::rng(cfg.seed, &format!("geometry/{src}"));
        // A camera in the model world: x_cam = R_gt x_room + t_gt, x_room = inv(x_model).
        let iso = gt.world_to_camera;
        let r = iso.rotation * inv.rotation;
        let t = iso.rotation * (inv.translation) + iso.translation.vector;
        // x_cam (metres) = s_inv R x_model + t; the model reports depth in model units, i.e.
        // x_cam_model = world.scale * x_cam, so the camera is R, t * world.scale.
        let t_model = t * world.scale;
        let noise_r = sim::small_rotation(&mut rng, cfg.rotation_noise_deg);
        let noise_t = nalgebra::Vector3::new(
            sim::gaussian(&mut rng),
            sim::gaussian(&mut rng),
            sim::gaussian(&mut rng),
        ) * cfg.translation_noise;
        let cam = Camera {
            intrinsics: gt.intrinsics,
            world_to_camera: Isometry3::from_parts(
                Translation3::from(t_model + noise_t),
                noise_r * r,
            ),
        };
        let d = ras_synth::loader::read_depth(&scene.dir, src)
            .map_err(|e| NodeError::failed(format!("simulated geometry: {e}")))?;
        let mut noisy = FloatMap::new(d.width, d.height);
        let mut conf = FloatMap::new(d.width, d.height);
        for (i, &z) in d.data.iter().enumerate() {
            if z > 0.0 {
                let e = cfg.depth_noise * sim::gaussian(&mut rng);
                noisy.data[i] = (z as f64 * world.scale * (1.0 + e)) as f32;
                conf.data[i] = (1.0 / (1.0 + 10.0 * e.abs())) as f32 * 5.0;
            }
        }
        cameras.push(cam);
        depth.push(noisy);
        confidence.push(conf);
    }
    Ok(Geometry {
        frames: chosen.to_vec(),
        cameras,
        depth,
        confidence,
        backend: "sim".into(),
    })
}
