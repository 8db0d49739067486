//! `view.max_pixels`: the max-pixel-view ablation of Stage 3, wired in instead of `view.select`.
//! It takes the observation with the largest mask, which is often a truncating close-up, so the
//! asset generator has to guess the parts it did not see. Candidates are the same as
//! `view.select`'s (observations on frames with geometry), so the two differ only in the ranking.

use ras_engine::{Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs, PortType};
use ras_geometry::view_select::ViewCriterion;

use crate::data::PortData;

/// The `view.max_pixels` node type: the max-pixel-view ablation (module docs).
pub struct MaxPixels(NodeManifest);

impl MaxPixels {
    /// The node type with its manifest (ports, params), for the registry.
    pub fn new() -> Self {
        MaxPixels(
            NodeManifest::new(
                "view.max_pixels",
                "1",
                "Chooses the view of an instance with the largest mask (Stage 3 ablation).",
            )
            .input("instance", PortType::Instance, "the instance")
            .input(
                "geometry",
                PortType::Geometry,
                "cameras (which frames have geometry)",
            )
            .output("view", PortType::View, "the chosen view"),
        )
    }
}

impl Default for MaxPixels {
    fn default() -> Self {
        Self::new()
    }
}

impl Node for MaxPixels {
    fn manifest(&self) -> &NodeManifest {
        &self.0
    }

    fn run(&self, ctx: &NodeContext<'_>, inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        let view = super::select::select(inputs, ViewCriterion::PixelArea)?;
        crate::record::emit(ctx, || crate::record::Artefact::View(&view));
        Ok(NodeOutputs::new().with("view", view.to_value()))
    }
}
