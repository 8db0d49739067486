//! `asset.generate`: a textured mesh and initial pose T0 for an instance, from its optimal view
//! (SAM 3D Objects or the configured asset backend).
//!
//! Backend `sim` (C3DR-Synth default) returns the ground-truth canonical mesh of the object the
//! view's mask covers, with SAM3D-like layout errors: translation noise proportional to the
//! object's size, rotation noise, log-normal scale error, and optional vertex jitter (shape
//! degradation), all growing as the conditioning view shows less of the object. Parts of the
//! object outside the conditioning view's frustum (a close-up cuts them off) are *guessed*, as
//! a single-view generator must: those vertices are pulled horizontally toward the seen part
//! (optionally jittered), and their colours wash out toward the seen part's mean. This is the failure the paper
//! attributes to largest-pixel-area views ("extreme camera proximity ... incomplete and
//! inaccurate" assets). A mask over nothing known fails, as a hallucinated instance should.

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
    /// Vertices outside the conditioning view move this fraction of the way toward the seen
    /// part's centroid, horizontally (0 = unseen parts are exact).
    unseen_shrink: f64,
    /// ... plus jitter of this fraction of the bbox diagonal.
    unseen_jitter: f64,
    /// ... and their vertex colours blend this much toward the seen part's mean colour.
    unseen_color_wash: f64,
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
            unseen_shrink: 0.3,
            unseen_jitter: 0.0,
            unseen_color_wash: 0.6,
        }
    }
}

/// Which canonical vertices of an object at `pose` (canonical → scene world) the camera
/// sees: in front of it and inside the image (occlusion is not modelled: a truncating close-up
/// is the failure this simulates).
fn in_view(mesh: &ras_scene::Mesh, pose: &Sim3, cam: &ras_scene::Camera) -> Vec<bool> {
    let k = &cam.intrinsics;
    mesh.positions
        .iter()
        .map(|p| {
            let w = pose.apply(&sim::point(*p));
            let (u, v, z) = cam.project(&w);
            z > 0.05 && u >= 0.0 && v >= 0.0 && u < f64::from(k.width) && v < f64::from(k.height)
        })
        .collect()
}

/// Degrades the vertices the conditioning view did not see (see the module docs).
fn guess_unseen(
    mesh: &mut ras_scene::Mesh,
    seen: &[bool],
    cfg: &SimAssetConfig,
    diag: f64,
    rng: &mut rand_chacha::ChaCha8Rng,
) {
    let n_seen = seen.iter().filter(|s| **s).count();
    if n_seen == 0 || n_seen == seen.len() {
        return;
    }
    let mut c = [0.0f64; 3];
    let mut col = [0.0f64; 3];
    for (i, p) in mesh.positions.iter().enumerate() {
        if seen[i] {
            for k in 0..3 {
                c[k] += f64::from(p[k]) / n_seen as f64;
                if let Some(cc) = mesh.colors.get(i) {
                    col[k] += f64::from(cc[k]) / n_seen as f64;
                }
            }
        }
    }
    for (i, p) in mesh.positions.iter_mut().enumerate() {
        if seen[i] {
            continue;
        }
        // Horizontally only (canonical x and z; y is up): a single-view generator gets the
        // object's height and ground contact from its shape prior, and errs in the depth and
        // width it could not see.
        for k in [0, 2] {
            let x = f64::from(p[k]);
            p[k] = (x + cfg.unseen_shrink * (c[k] - x)) as f32;
        }
        if cfg.unseen_jitter > 0.0 {
            for v in p.iter_mut() {
                *v += (cfg.unseen_jitter * diag * sim::gaussian(rng)) as f32;
            }
        }
        if let Some(cc) = mesh.colors.get_mut(i) {
            for k in 0..3 {
                let x = f64::from(cc[k]);
                cc[k] = (x + cfg.unseen_color_wash * (col[k] - x)) as f32;
            }
        }
    }
    // Positions moved: stored normals no longer match.
    if !mesh.normals.is_empty() {
        mesh.normals.clear();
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
        let src = frames.source_index[view.frame];
        if let Some(cam) = scene.cameras.get(src) {
            if cfg.unseen_shrink > 0.0 || cfg.unseen_jitter > 0.0 || cfg.unseen_color_wash > 0.0 {
                let seen = in_view(&scene.meshes[k], &gt_pose, cam);
                let canonical_diag = scene.meshes[k].bbox_diagonal();
                guess_unseen(&mut mesh, &seen, &cfg, canonical_diag, &mut rng);
            }
        }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unseen_vertices_are_guessed_and_seen_ones_kept() {
        let mut mesh = ras_scene::Mesh {
            positions: vec![[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [10.0, 0.0, 0.0]],
            colors: vec![[1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
            indices: vec![[0, 1, 2]],
            ..Default::default()
        };
        let cfg = SimAssetConfig::default();
        let mut rng = sim::rng(0, "test");
        guess_unseen(&mut mesh, &[true, true, false], &cfg, 10.0, &mut rng);
        assert_eq!(mesh.positions[0], [0.0, 0.0, 0.0]);
        assert_eq!(mesh.positions[1], [2.0, 0.0, 0.0]);
        // Pulled 30% of the way toward the seen centroid (1, 0, 0), no jitter by default.
        assert!(
            (mesh.positions[2][0] - 7.3).abs() < 1e-5,
            "{:?}",
            mesh.positions[2]
        );
        // Colour washed 60% toward the seen mean (red).
        assert!((mesh.colors[2][0] - 0.6).abs() < 1e-6 && (mesh.colors[2][2] - 0.4).abs() < 1e-6);
        // Nothing seen, or everything seen: unchanged.
        let before = mesh.clone();
        guess_unseen(&mut mesh, &[false, false, false], &cfg, 10.0, &mut rng);
        guess_unseen(&mut mesh, &[true, true, true], &cfg, 10.0, &mut rng);
        assert_eq!(mesh.positions, before.positions);
    }
}
