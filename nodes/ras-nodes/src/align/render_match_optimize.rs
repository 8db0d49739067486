//! `align.render_match_optimize`: refine T0 by rendering, matching and solving Umeyama
//! (paper Stage 4).
//!
//! Views V = {k*-r .. k*+r} (frames with geometry where the instance was observed). Iteration i
//! renders the asset at T(i-1) in every view, matches real against rendered images, lifts the
//! real pixels with the real depth and the rendered pixels with the rendered depth, and solves
//! the similarity that maps rendered points onto real ones (robust Umeyama over all views), so
//! T(i) = ΔT ∘ T(i-1). The iterate with the best mean mask IoU over V wins (T0 included, so
//! alignment never makes a pose worse by its own measure).
//!
//! `method: icp` (ablation) registers asset surface samples to the instance's lifted points from
//! the same T0; `method: none` (ablation) keeps T0.

use std::sync::Arc;

use nalgebra::Point3;
use ras_backends::{BackendRegistry, MatchPair, MatchRequest};
use ras_engine::{
    Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs, ParamKind, PortType,
    ResourceClass,
};
use ras_geometry::icp::{icp, IcpMethod, IcpParams};
use ras_render::{RenderOptions, Renderer};
use ras_scene::{Mesh, Sim3};

use crate::data::{input, Asset, Frames, Geometry, Instance, Object, PortData, View};

/// The `align.render_match_optimize` node type: Stage 4's whole loop in one node (module docs).
pub struct RenderMatchOptimize(NodeManifest, Arc<BackendRegistry>);

impl RenderMatchOptimize {
    /// The node type; its matcher is built from the run's `backends.match` section through `backends`.
    pub fn new(backends: Arc<BackendRegistry>) -> Self {
        RenderMatchOptimize(
            NodeManifest::new("align.render_match_optimize", "1", "Aligns the asset to the scene by render-match-optimise iterations with Umeyama (Stage 4); ICP and no-alignment ablations.")
                .input("asset", PortType::Asset, "mesh and T0")
                .input("view", PortType::View, "the optimal view k*")
                .input("instance", PortType::Instance, "real masks of the instance")
                .input("frames", PortType::Frames, "the video")
                .input("geometry", PortType::Geometry, "depth and cameras")
                .output("object", PortType::Object, "the aligned object")
                .param("method", ParamKind::Enum { choices: vec!["visual".into(), "icp".into(), "none".into()] }, Some(serde_json::json!("visual")), "alignment method")
                .param("iterations", ParamKind::Int { min: Some(0), max: Some(100) }, Some(serde_json::json!(5)), "K")
                .param("radius", ParamKind::Int { min: Some(0), max: Some(50) }, Some(serde_json::json!(3)), "r: views k*-r..k*+r")
                .param("view_step", ParamKind::Int { min: Some(1), max: None }, Some(serde_json::json!(2)), "frame spacing of the views (consecutive frames barely differ)")
                .param("inlier_fraction", ParamKind::Float { min: Some(0.0), max: None }, Some(serde_json::json!(0.03)), "RANSAC inlier threshold as a fraction of the object's size")
                .backend("match")
                .resource(ResourceClass::Gpu),
            backends,
        )
    }
}

/// One alignment view: geometry slot, frame, real mask.
pub struct AlignView {
    /// Position of the view's frame in the [`crate::data::Geometry`].
    pub slot: usize,
    /// Index of the frame in the video.
    pub frame: usize,
    /// The object's real mask in that frame (full frame).
    pub mask: ras_scene::Mask,
}

fn diag(mesh: &Mesh, pose: &Sim3) -> f64 {
    mesh.bbox_diagonal() * pose.scale
}

/// Renders the asset at `pose` in every view; mean mask IoU against the real masks.
pub fn mean_iou(
    r: &Renderer,
    handle: &ras_render::MeshHandle,
    pose: &Sim3,
    views: &[AlignView],
    g: &Geometry,
    want_rgb: bool,
) -> Result<(f64, Vec<ras_render::RenderOutput>), NodeError> {
    let cams: Vec<_> = views.iter().map(|v| g.cameras[v.slot]).collect();
    let opts = RenderOptions {
        want_rgb,
        ..RenderOptions::default()
    };
    let outs = r
        .render_handles(&[(handle.clone(), *pose, 1)], &cams, &opts)
        .map_err(|e| NodeError::failed(format!("render: {e}")))?;
    let iou = outs
        .iter()
        .zip(views)
        .map(|(o, v)| o.mask(1).iou(&v.mask))
        .sum::<f64>()
        / views.len().max(1) as f64;
    Ok((iou, outs))
}

impl Node for RenderMatchOptimize {
    fn manifest(&self) -> &NodeManifest {
        &self.0
    }

    fn run(&self, ctx: &NodeContext<'_>, inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        let asset: Asset = input(inputs, "asset")?;
        let view: View = input(inputs, "view")?;
        let inst: Instance = input(inputs, "instance")?;
        let method = ctx.params.str("method")?.to_string();
        let radius = ctx.params.i64("radius")?;
        let step = ctx.params.i64("view_step")?;
        // Only the alignment views' frames are decoded (k* ± radius·step, and k* itself).
        let in_window = |f: usize| {
            let d = f as i64 - view.frame as i64;
            d.abs() <= radius * step && (step == 0 || d % step == 0)
        };
        let frames = Frames::from_value_frames(inputs.get("frames")?, "frames", in_window)?;
        let g = Geometry::from_value_frames(inputs.get("geometry")?, "geometry", in_window)?;
        let mut views = Vec::new();
        for k in -radius..=radius {
            let f = view.frame as i64 + k * step;
            if f < 0 {
                continue;
            }
            let f = f as usize;
            if let (Some(slot), Some(obs)) =
                (g.slot(f), inst.observations.iter().find(|o| o.frame == f))
            {
                views.push(AlignView {
                    slot,
                    frame: f,
                    mask: obs.mask.to_mask(),
                });
            }
        }
        if views.is_empty() {
            return Err(NodeError::input(
                "view",
                "no alignment view has both geometry and a mask of the instance",
            ));
        }
        let r = crate::render::renderer()?;
        let handle = r
            .upload(&asset.mesh)
            .map_err(|e| NodeError::failed(format!("upload: {e}")))?;
        let t0 = asset.initial_pose;
        let (iou0, first) = mean_iou(&r, &handle, &t0, &views, &g, false)?;
        let mut poses = vec![t0];
        let mut ious = vec![iou0];
        match method.as_str() {
            "none" => {}
            "icp" => {
                let (src, _) = ras_geometry::sampling::sample_surface(&asset.mesh, 4000, 1)
                    .map_err(|e| NodeError::failed(format!("sampling: {e}")))?;
                let dst: Vec<Point3<f32>> = inst
                    .points
                    .iter()
                    .map(|p| Point3::new(p[0], p[1], p[2]))
                    .collect();
                let params = IcpParams {
                    method: IcpMethod::PointToPoint,
                    with_scale: true,
                    max_iterations: 30,
                    tolerance: 1e-6,
                    max_correspondence_distance: 0.3 * diag(&asset.mesh, &t0),
                };
                if let Ok(res) = icp(&src, &dst, None, &t0, &params) {
                    let (iou, _) = mean_iou(&r, &handle, &res.transform, &views, &g, false)?;
                    poses.push(res.transform);
                    ious.push(iou);
                }
            }
            _ => {
                let matcher = crate::backends::matcher(&self.1, ctx)?;
                let object_mask = view.mask.to_mask();
                // Colour renders only for matchers that look at pixels.
                let want_rgb = matcher.uses_images();
                let mut renders = if want_rgb {
                    mean_iou(&r, &handle, &t0, &views, &g, true)?.1
                } else {
                    first
                };
                let iterations = ctx.params.usize("iterations")?;
                let mut current = t0;
                for i in 0..iterations {
                    ctx.check_cancelled()?;
                    let masks: Vec<_> = renders.iter().map(|o| o.mask(1)).collect();
                    let req = MatchRequest {
                        pairs: views
                            .iter()
                            .zip(&renders)
                            .zip(&masks)
                            .map(|((v, out), m)| MatchPair {
                                real: &frames.images[v.frame],
                                real_frame: frames.source_index[v.frame],
                                real_depth: &g.depth[v.slot],
                                camera: &g.cameras[v.slot],
                                rendered: &out.rgb,
                                rendered_depth: &out.depth,
                                rendered_mask: Some(m),
                            })
                            .collect(),
                        pose: current,
                        object_frame: frames.source_index[view.frame],
                        object_mask: &object_mask,
                        seed: ras_backends::seed_with(
                            i as u64,
                            &format!("match/{}/{}", asset.id, view.frame),
                        ),
                    };
                    let matches = matcher
                        .match_views(&req)
                        .map_err(|e| NodeError::backend("match", None, e.to_string()))?;
                    if matches.len() != views.len() {
                        return Err(NodeError::backend(
                            "match",
                            None,
                            format!(
                                "`{}` returned {} match lists for {} views",
                                matcher.name(),
                                matches.len(),
                                views.len()
                            ),
                        ));
                    }
                    let (mut src, mut dst) = (Vec::new(), Vec::new());
                    for ((v, out), m) in views.iter().zip(&renders).zip(&matches) {
                        lift_matches(
                            &g.cameras[v.slot],
                            &g.depth[v.slot],
                            &out.depth,
                            m,
                            &mut src,
                            &mut dst,
                        );
                    }
                    let threshold =
                        ctx.params.f64("inlier_fraction")? * diag(&asset.mesh, &current);
                    let Some(next) = solve_update(&src, &dst, &current, threshold, i as u64) else {
                        break;
                    };
                    current = next;
                    let (iou, outs) = mean_iou(&r, &handle, &current, &views, &g, want_rgb)?;
                    poses.push(current);
                    ious.push(iou);
                    renders = outs;
                }
            }
        }
        let best = (0..ious.len())
            .max_by(|&a, &b| ious[a].total_cmp(&ious[b]).then(b.cmp(&a)))
            .unwrap_or(0);
        let object = Object {
            id: asset.id,
            label: asset.label.clone(),
            mesh: asset.mesh,
            pose: poses[best],
            initial_pose: t0,
            view_frame: view.frame,
            iou_history: ious,
            alignment: method,
        };
        Ok(NodeOutputs::new().with("object", object.to_value()))
    }
}

/// Lifts matches to 3D pairs: the real pixel with the real depth (`src` gets the rendered side,
/// `dst` the real side), both through the view's camera into world space. Matches whose depth
/// is missing on either side are dropped.
pub fn lift_matches(
    cam: &ras_scene::Camera,
    real_depth: &ras_scene::FloatMap,
    rendered_depth: &ras_scene::FloatMap,
    matches: &[ras_backends::PixelMatch],
    src: &mut Vec<nalgebra::Point3<f64>>,
    dst: &mut Vec<nalgebra::Point3<f64>>,
) {
    for m in matches {
        let (px, py) = (m.a[0].floor() as u32, m.a[1].floor() as u32);
        let (qx, qy) = (m.b[0].floor() as u32, m.b[1].floor() as u32);
        if px >= real_depth.width
            || py >= real_depth.height
            || qx >= rendered_depth.width
            || qy >= rendered_depth.height
        {
            continue;
        }
        let (dp, dq) = (real_depth.get(px, py), rendered_depth.get(qx, qy));
        if !(dp > 0.0 && dp.is_finite() && dq > 0.0) {
            continue;
        }
        src.push(cam.unproject(m.b[0] as f64, m.b[1] as f64, dq as f64));
        dst.push(cam.unproject(px as f64 + 0.5, py as f64 + 0.5, dp as f64));
    }
}

/// One Umeyama step (moved to `ras_geometry::robust::pose_update`, which external plugins call
/// too).
pub use ras_geometry::robust::pose_update as solve_update;
