//! `asset.initial_pose`: the asset generator's initial pose T0 as a pose port, the start of
//! Stage 4's iterations (and the result of the no-alignment ablation).

use ras_engine::{Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs, PortType};

use crate::align::data::Pose;
use crate::data::{input, Asset, PortData};

/// The `asset.initial_pose` node type: T0 as a pose port (module docs).
pub struct InitialPose(NodeManifest);

impl InitialPose {
    /// The node type with its manifest (ports, params), for the registry.
    pub fn new() -> Self {
        InitialPose(
            NodeManifest::new(
                "asset.initial_pose",
                "1",
                "The asset's initial pose T0 (object -> world).",
            )
            .input("asset", PortType::Asset, "the generated asset")
            .output("pose", PortType::Sim3, "T0"),
        )
    }
}

impl Default for InitialPose {
    fn default() -> Self {
        Self::new()
    }
}

impl Node for InitialPose {
    fn manifest(&self) -> &NodeManifest {
        &self.0
    }

    fn run(&self, _ctx: &NodeContext<'_>, inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        let asset: Asset = input(inputs, "asset")?;
        Ok(NodeOutputs::new().with("pose", Pose(asset.initial_pose).to_value()))
    }
}
