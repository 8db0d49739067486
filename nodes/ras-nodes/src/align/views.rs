//! `align.views`: the alignment views V = {k*-r .. k*+r} of one object (paper Stage 4), each
//! with its real image, depth, camera and the object's real mask.
//!
//! Frames without geometry or without an observation of the instance are skipped, so V may be
//! smaller than 2r+1; an empty V is an error (nothing could score or correct the pose).

use ras_engine::{
    Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs, ParamKind, PortType,
};

use super::data::{AlignViewData, AlignViews};
use crate::data::{input, Asset, Frames, Geometry, Instance, PortData, View};

/// The `align.views` node type: the alignment views around the optimal view (module docs).
pub struct Views(NodeManifest);

impl Views {
    /// The node type with its manifest (ports, params), for the registry.
    pub fn new() -> Self {
        Views(
            NodeManifest::new("align.views", "1", "The alignment views k*-r..k*+r of one object: real image, depth, camera and mask (Stage 4).")
                .input("view", PortType::View, "the optimal view k*")
                .input("instance", PortType::Instance, "real masks of the instance")
                .input("asset", PortType::Asset, "the asset (its id and size)")
                .input("frames", PortType::Frames, "the video")
                .input("geometry", PortType::Geometry, "depth and cameras")
                .output("views", PortType::AlignViews, "the views V")
                .param("radius", ParamKind::Int { min: Some(0), max: Some(50) }, Some(serde_json::json!(3)), "r: views k*-r..k*+r")
                .param("view_step", ParamKind::Int { min: Some(1), max: None }, Some(serde_json::json!(2)), "frame spacing of the views (consecutive frames barely differ)"),
        )
    }
}

impl Default for Views {
    fn default() -> Self {
        Self::new()
    }
}

impl Node for Views {
    fn manifest(&self) -> &NodeManifest {
        &self.0
    }

    fn run(&self, ctx: &NodeContext<'_>, inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        let view: View = input(inputs, "view")?;
        let inst: Instance = input(inputs, "instance")?;
        let asset: Asset = input(inputs, "asset")?;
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
                views.push(AlignViewData {
                    frame: f,
                    source_frame: frames.source_index[f],
                    camera: g.cameras[slot],
                    image: frames.images[f].clone(),
                    depth: g.depth[slot].clone(),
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
        let out = AlignViews {
            object: asset.id,
            view_frame: view.frame,
            view_source_frame: frames.source_index[view.frame],
            object_mask: view.mask.to_mask(),
            mesh_diagonal: asset.mesh.bbox_diagonal(),
            views,
        };
        Ok(NodeOutputs::new().with("views", out.to_value()))
    }
}
