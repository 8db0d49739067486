//! `geometry.estimate`: cameras and depth for the video (VGGT or a swap, chosen by
//! `backends.geometry`).

use std::sync::Arc;

use ras_backends::BackendRegistry;
use ras_engine::{
    Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs, ParamKind, PortType,
    ResourceClass,
};

use crate::data::{input, Frames, Geometry, PortData};
use crate::io::load_frames::select;

/// The `geometry.estimate` node type: cameras and depth of the video (module docs).
pub struct Estimate(NodeManifest, Arc<BackendRegistry>);

impl Estimate {
    /// The node type; its model is built from the run's `backends.geometry` section through `backends`.
    pub fn new(backends: Arc<BackendRegistry>) -> Self {
        Estimate(
            NodeManifest::new("geometry.estimate", "1", "Estimates per-frame cameras and depth in one world frame (VGGT or the configured geometry backend).")
                .input("frames", PortType::Frames, "the video")
                .output("geometry", PortType::Geometry, "cameras, depth and confidence")
                .param("max_frames", ParamKind::Int { min: Some(1), max: None }, Some(serde_json::json!(512)), "frames given to the model, evenly spaced (VGGT's memory grows with frames)")
                .backend("geometry")
                .resource(ResourceClass::Gpu),
            backends,
        )
    }
}

impl Node for Estimate {
    fn manifest(&self) -> &NodeManifest {
        &self.0
    }

    fn run(&self, ctx: &NodeContext<'_>, inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        let frames: Frames = input(inputs, "frames")?;
        let chosen = select(frames.images.len(), 1, ctx.params.usize("max_frames")?);
        let model = crate::backends::geometry(&self.1, ctx)?;
        let images: Vec<_> = chosen.iter().map(|&f| frames.images[f].clone()).collect();
        let indices: Vec<usize> = chosen.iter().map(|&f| frames.source_index[f]).collect();
        let est = model
            .estimate_frames(&images, &indices)
            .map_err(|e| NodeError::backend("geometry", None, e.to_string()))?;
        if est.cameras.len() != chosen.len() || est.depth.len() != chosen.len() {
            return Err(NodeError::backend(
                "geometry",
                None,
                format!(
                    "`{}` returned {} cameras and {} depth maps for {} frames",
                    model.name(),
                    est.cameras.len(),
                    est.depth.len(),
                    chosen.len()
                ),
            ));
        }
        let confidence = if est.depth_confidence.len() == chosen.len() {
            est.depth_confidence
        } else {
            est.depth
                .iter()
                .map(|d| ras_scene::FloatMap {
                    width: d.width,
                    height: d.height,
                    data: vec![1.0; d.data.len()],
                })
                .collect()
        };
        let geometry = Geometry {
            frames: chosen,
            cameras: est.cameras,
            depth: est.depth,
            confidence,
            backend: ctx
                .backend
                .and_then(|b| b.get("backend"))
                .and_then(|b| b.as_str())
                .unwrap_or_default()
                .to_string(),
        };
        crate::record::emit(ctx, || crate::record::Artefact::Geometry(&geometry));
        Ok(NodeOutputs::new().with("geometry", geometry.to_value()))
    }
}
