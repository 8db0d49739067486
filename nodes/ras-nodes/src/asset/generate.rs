//! `asset.generate`: a textured mesh and initial pose T0 for an instance, from its optimal view
//! (SAM 3D Objects or the configured asset backend).
//!
//! The generator gets the view's image, the object's mask, the view's camera-frame point map
//! (from the geometry model's depth), its index in the video and a seed; it returns a
//! canonical mesh and the layout in the view's camera frame, which the view's camera takes into
//! the world: T0 = camera_to_world ∘ object_to_camera.

use std::sync::Arc;

use ras_backends::{AssetRequest, BackendRegistry};
use ras_engine::{
    Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs, ParamKind, PortType,
    ResourceClass,
};
use ras_scene::Sim3;

use crate::data::{input, Asset, Frames, Geometry, PortData, View};

/// The `asset.generate` node type: mesh and T0 from the optimal view (module docs).
pub struct Generate(NodeManifest, Arc<BackendRegistry>);

impl Generate {
    /// The node type; its generator is built from the run's `backends.asset` section through `backends`.
    pub fn new(backends: Arc<BackendRegistry>) -> Self {
        Generate(
            NodeManifest::new("asset.generate", "1", "Generates the object's mesh and initial pose T0 from its optimal view (SAM 3D or the configured asset backend).")
                .input("frames", PortType::Frames, "the video")
                .input("geometry", PortType::Geometry, "depth and cameras (the point map)")
                .input("view", PortType::View, "the optimal view")
                .output("asset", PortType::Asset, "canonical mesh and T0")
                .param("seed", ParamKind::Int { min: Some(0), max: None }, Some(serde_json::json!(0)), "seed of stochastic backends")
                .backend("asset")
                .resource(ResourceClass::Net),
            backends,
        )
    }
}

impl Node for Generate {
    fn manifest(&self) -> &NodeManifest {
        &self.0
    }

    fn run(&self, ctx: &NodeContext<'_>, inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        let view: View = input(inputs, "view")?;
        // Only the view's frame is read (see `Geometry::from_value_frames`).
        let frames =
            Frames::from_value_frames(inputs.get("frames")?, "frames", |f| f == view.frame)?;
        let g =
            Geometry::from_value_frames(inputs.get("geometry")?, "geometry", |f| f == view.frame)?;
        let model = crate::backends::asset_generator(&self.1, ctx)?;
        let s = g
            .slot(view.frame)
            .ok_or_else(|| NodeError::input("view", "the view's frame has no geometry"))?;
        let image = frames
            .images
            .get(view.frame)
            .ok_or_else(|| NodeError::input("view", "the view's frame is not in the video"))?;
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
        let mask = view.mask.to_mask();
        let gen = model
            .generate_view(&AssetRequest {
                image,
                frame: frames.source_index[view.frame],
                mask: &mask,
                label: &view.label,
                points: Some(&points),
                depth: Some(depth),
                camera: Some(cam),
                seed: ctx.params.i64("seed")? as u64,
            })
            .map_err(|e| NodeError::backend("asset", None, e.to_string()))?;
        let inv = cam.world_to_camera.inverse();
        let camera_to_world = Sim3::new(1.0, inv.rotation, inv.translation.vector);
        let asset = Asset {
            id: view.instance,
            label: view.label.clone(),
            mesh: gen.mesh,
            initial_pose: camera_to_world.compose(&gen.object_to_camera),
            view_frame: view.frame,
            backend: ctx
                .backend
                .and_then(|b| b.get("backend"))
                .and_then(|b| b.as_str())
                .unwrap_or_default()
                .to_string(),
        };
        crate::record::emit(ctx, || crate::record::Artefact::Asset {
            asset: &asset,
            image,
        });
        Ok(NodeOutputs::new().with("asset", asset.to_value()))
    }
}
