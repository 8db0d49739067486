//! `asset.generate`: a textured mesh and initial pose T0 for an instance, from its optimal view
//! (SAM 3D Objects or the configured asset backend).
//!
//! Backend `sim` (C3DR-Synth default) returns the ground-truth canonical mesh of the object the
//! view's mask covers, with SAM3D-like layout errors: translation noise proportional to the
//! object's size, rotation noise, log-normal scale error, and optional vertex jitter (shape
//! degradation), all growing as the conditioning view shows less of the object. A mask over
//! nothing known fails, as a hallucinated instance should.

use std::collections::HashMap;

use nalgebra::Vector3;
use ras_engine::{
    Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs, ParamKind, PortType,
    ResourceClass,
};
use ras_scene::Sim3;
use serde::Deserialize;

use crate::backends::{backend_name, parse};
use crate::data::{input, Asset, Frames, Geometry, PortData, View};
use crate::sim;

pub struct Generate(NodeManifest);

impl Generate {
    pub fn new() -> Self {
        Generate(
            NodeManifest::new("asset.generate", "1", "Generates the object's mesh and initial pose T0 from its optimal view (SAM 3D or the configured asset backend).")
                .input("frames", PortType::Frames, "the video")
                .input("geometry", PortType::Geometry, "depth and cameras (the point map)")
                .input("view", PortType::View, "the optimal view")
                .output("asset", PortType::Asset, "canonical mesh and T0")
                .param("seed", ParamKind::Int { min: Some(0), max: None }, Some(serde_json::json!(0)), "seed of stochastic backends")
                .backend("asset")
                .resource(ResourceClass::Net),
        )
    }
}

impl Default for Generate {
    fn default() -> Self {
        Self::new()
    }
}

#[derive(Deserialize)]
#[serde(default, deny_unknown_fields)]
struct SimAssetConfig {
    backend: String,
    /// Translation error, as a fraction of the object's bounding-box diagonal.
    translation_error: f64,
    rotation_error_deg: f64,
    /// Standard deviation of log(scale error).
    scale_error: f64,
    /// Vertex jitter as a fraction of the bbox diagonal (0 = exact shape).
    shape_noise: f64,
    /// How strongly errors grow as the view shows less of the object: all errors are scaled
    /// by `1 + view_sensitivity * (0.5 - f)`, f = lifted visible area / half the surface area.
    view_sensitivity: f64,
}

impl Default for SimAssetConfig {
    fn default() -> Self {
        SimAssetConfig {
            backend: "sim".into(),
            translation_error: 0.15,
            rotation_error_deg: 8.0,
            scale_error: 0.1,
            shape_noise: 0.0,
            view_sensitivity: 1.0,
        }
    }
}

impl Node for Generate {
    fn manifest(&self) -> &NodeManifest {
        &self.0
    }

    fn run(&self, ctx: &NodeContext<'_>, inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        let frames: Frames = input(inputs, "frames")?;
        let g: Geometry = input(inputs, "geometry")?;
        let view: View = input(inputs, "view")?;
        match backend_name(ctx.backend).as_str() {
            "sim" => {}
            "sam3d-http" => return generate_http(ctx, &frames, &g, &view),
            other => {
                return Err(NodeError::backend(
                    "asset",
                    None,
                    format!("unknown asset backend `{other}` (available: sim, sam3d-http)"),
                ));
            }
        }
        let cfg: SimAssetConfig = parse("asset", ctx.backend)?;
        let dir = sim::require_scene_dir(&frames.scene_dir, "asset")?;
        let scene = sim::scene(&dir)?;
        let ids = sim::instances(&scene.dir, frames.source_index[view.frame])?;
        let mut counts: HashMap<u32, usize> = HashMap::new();
        for (x, y) in view.mask.pixels() {
            let id = ids[(y * view.mask.frame_width + x) as usize];
            if id > 0 && id < 1000 {
                *counts.entry(id).or_default() += 1;
            }
        }
        let Some((&gid, &n)) = counts
            .iter()
            .max_by_key(|(id, n)| (**n, std::cmp::Reverse(**id)))
        else {
            return Err(NodeError::backend(
                "asset",
                None,
                format!(
                    "the mask of `{}` covers no object (nothing to generate)",
                    view.label
                ),
            ));
        };
        if n * 3 < view.mask.area() {
            return Err(NodeError::backend(
                "asset",
                None,
                format!("the mask of `{}` is mostly background", view.label),
            ));
        }
        let k = scene
            .gt
            .objects
            .iter()
            .position(|o| o.id == gid)
            .expect("ids come from the scene");
        let gt = &scene.gt.objects[k];
        let mut mesh = scene.meshes[k].clone();
        let gt_pose = gt.pose.to_sim3();
        let world = sim::model_world(&scene);
        let diag = mesh.bbox_diagonal() * gt.pose.scale * world.scale;
        let mut rng = sim::rng(
            ctx.params.i64("seed")? as u64,
            &format!("asset/{gid}/{}", view.frame),
        );
        // Single-view generators do better the more of the object they see: errors scale
        // with how much of the surface the conditioning view lifts (half the surface = a
        // fully informative view).
        let seen = g
            .slot(view.frame)
            .and_then(|s| {
                ras_geometry::view_select::lifted_surface_area(
                    &view.mask.to_mask(),
                    &g.depth[s],
                    &g.cameras[s].intrinsics,
                    0.05,
                )
                .ok()
            })
            .unwrap_or(0.0);
        let surface = scene.meshes[k].area() * (gt.pose.scale * world.scale).powi(2);
        let fraction = if surface > 0.0 {
            (seen / (0.5 * surface)).clamp(0.0, 1.0)
        } else {
            1.0
        };
        let m = (1.0 + cfg.view_sensitivity * (0.5 - fraction)).max(0.0);
        if cfg.shape_noise > 0.0 {
            let j = m * cfg.shape_noise * diag / (gt.pose.scale * world.scale);
            for p in &mut mesh.positions {
                for c in p.iter_mut() {
                    *c += (j * sim::gaussian(&mut rng)) as f32;
                }
            }
        }
        let err = Sim3::new(
            (m * cfg.scale_error * sim::gaussian(&mut rng)).exp(),
            sim::small_rotation(&mut rng, m * cfg.rotation_error_deg),
            Vector3::zeros(),
        );
        let mut t0 = world.compose(&gt_pose).compose(&err);
        t0.translation += Vector3::new(
            sim::gaussian(&mut rng),
            sim::gaussian(&mut rng),
            sim::gaussian(&mut rng),
        ) * (m * cfg.translation_error * diag / 3f64.sqrt());
        let asset = Asset {
            id: view.instance,
            label: view.label.clone(),
            mesh,
            initial_pose: t0,
            view_frame: view.frame,
            backend: "sim".into(),
            source_id: Some(gid),
        };
        Ok(NodeOutputs::new().with("asset", asset.to_value()))
    }
}

/// SAM 3D Objects through its HTTP service: the view's image, mask and camera-frame point map
/// in; the layout (object -> camera) composed with the view's camera gives T0 in world space.
fn generate_http(
    ctx: &NodeContext<'_>,
    frames: &Frames,
    g: &Geometry,
    view: &View,
) -> Result<NodeOutputs, NodeError> {
    use ras_backends::asset_http::{Sam3dHttp, Sam3dHttpConfig};
    use ras_backends::AssetGenerator;
    let cfg: Sam3dHttpConfig = crate::backends::real_config("asset", ctx.backend, ctx.base_dir)?;
    let client = Sam3dHttp::new(cfg);
    let s = g
        .slot(view.frame)
        .ok_or_else(|| NodeError::input("view", "the view's frame has no geometry"))?;
    let cam = &g.cameras[s];
    let k = &cam.intrinsics;
    let depth = &g.depth[s];
    let points: Vec<[f32; 3]> = (0..depth.height)
        .flat_map(|y| (0..depth.width).map(move |x| (x, y)))
        .map(|(x, y)| {
            let z = depth.get(x, y) as f64;
            if z > 0.0 {
                [
                    ((x as f64 + 0.5 - k.cx) / k.fx * z) as f32,
                    ((y as f64 + 0.5 - k.cy) / k.fy * z) as f32,
                    z as f32,
                ]
            } else {
                [0.0; 3]
            }
        })
        .collect();
    let gen = client
        .generate(
            &frames.images[view.frame],
            &view.mask.to_mask(),
            Some(&points),
        )
        .map_err(|e| NodeError::backend("asset", None, e.to_string()))?;
    let inv = cam.world_to_camera.inverse();
    let camera_to_world = Sim3::new(1.0, inv.rotation, inv.translation.vector);
    let asset = Asset {
        id: view.instance,
        label: view.label.clone(),
        mesh: gen.mesh,
        initial_pose: camera_to_world.compose(&gen.object_to_camera),
        view_frame: view.frame,
        backend: "sam3d-http".into(),
        source_id: None,
    };
    Ok(NodeOutputs::new().with("asset", asset.to_value()))
}
