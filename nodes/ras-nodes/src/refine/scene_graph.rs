//! `refine.scene_graph`: the scene-graph-only placement ablation of Stage 5 (SimRecon-style),
//! wired in instead of `refine.apply_rules`. The relations still decide contacts (supported
//! objects rest on their supporter, wall items are flush with their wall) but rotations stay as
//! alignment left them: no canonical-axis alignment, so tilts remain.

use ras_engine::{
    Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs, ParamKind, PortType,
};

use super::apply_rules::refine_scene;
use crate::data::{input, PortData};

/// The `refine.scene_graph` node type: the scene-graph-only placement ablation (module docs).
pub struct SceneGraphOnly(NodeManifest);

impl SceneGraphOnly {
    /// The node type with its manifest (ports, params), for the registry.
    pub fn new() -> Self {
        SceneGraphOnly(
            NodeManifest::new("refine.scene_graph", "3", "Places objects by their relations only, keeping their aligned rotations (Stage 5 ablation).")
                .input("scene", PortType::Scene, "the assembled scene, in the room frame")
                .output("scene", PortType::Scene, "the placed scene")
                .param("separate", ParamKind::Bool, Some(serde_json::json!(true)), "push interpenetrating objects apart (as `refine.apply_rules` does, with its default settings)"),
        )
    }
}

impl Default for SceneGraphOnly {
    fn default() -> Self {
        Self::new()
    }
}

impl Node for SceneGraphOnly {
    fn manifest(&self) -> &NodeManifest {
        &self.0
    }

    fn run(&self, ctx: &NodeContext<'_>, inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        let settings = super::apply_rules::Settings {
            separate: ctx.params.bool("separate")?,
            align_axes: false,
            ..Default::default()
        };
        let scene = refine_scene(input(inputs, "scene")?, &settings);
        crate::record::emit(ctx, || crate::record::Artefact::Scene(&scene));
        Ok(NodeOutputs::new().with("scene", scene.to_value()))
    }
}
