//! `align.object`: the aligned object of Stage 4: the asset at the pose the alignment kept,
//! with the IoU of every iterate (index 0 = T0) for diagnostics and the report.

use ras_engine::{
    Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs, ParamKind, PortType,
};

use super::data::Pose;
use crate::data::{input, Asset, Object, PortData, View};

/// The `align.object` node type: the asset at the kept pose with its IoU history (module docs).
pub struct AssembleObject(NodeManifest);

impl AssembleObject {
    /// The node type with its manifest (ports, params), for the registry.
    pub fn new() -> Self {
        AssembleObject(
            NodeManifest::new("align.object", "2", "The aligned object: the asset at its kept pose, with the IoU of every iterate.")
                .input("asset", PortType::Asset, "mesh and T0")
                .input("view", PortType::View, "the optimal view k*")
                .input("pose", PortType::Sim3, "the kept pose")
                .optional_input("iou_history", PortType::list_of(PortType::Scalar), "mean mask IoU of every iterate, T0 first")
                .optional_input("iou", PortType::Scalar, "the pose's mean mask IoU, when there was no iteration (no alignment)")
                .optional_input("pose_history", PortType::list_of(PortType::Sim3), "every iterate's pose, T0 first: the solver that wrote them names the alignment")
                .output("object", PortType::Object, "the aligned object")
                .param("label", ParamKind::Enum { choices: vec!["visual".into(), "icp".into(), "none".into()] }, Some(serde_json::json!("visual")), "how the pose was found, as scene.json reports it, when no iterate's pose names its solver (no iteration, or the solver stopped at once); a label, it changes nothing else"),
        )
    }
}

impl Default for AssembleObject {
    fn default() -> Self {
        Self::new()
    }
}

impl Node for AssembleObject {
    fn manifest(&self) -> &NodeManifest {
        &self.0
    }

    fn run(&self, ctx: &NodeContext<'_>, inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        let asset: Asset = input(inputs, "asset")?;
        let view: View = input(inputs, "view")?;
        let Pose(pose) = input(inputs, "pose")?;
        let ious: Vec<f64> = match (inputs.get_opt("iou_history"), inputs.get_opt("iou")) {
            (Some(h), None) => h
                .items
                .iter()
                .map(|v| {
                    v.as_scalar()
                        .ok_or_else(|| NodeError::input("iou_history", "an item is not a Scalar"))
                })
                .collect::<Result<_, _>>()?,
            (None, Some(iou)) => vec![iou
                .as_scalar()
                .ok_or_else(|| NodeError::input("iou", "not a Scalar"))?],
            _ => {
                return Err(NodeError::input(
                    "iou_history",
                    "connect exactly one of `iou_history` (after iterations) and `iou`",
                ))
            }
        };
        let object = Object {
            id: asset.id,
            label: asset.label.clone(),
            initial_pose: asset.initial_pose,
            mesh: asset.mesh,
            pose,
            view_frame: view.frame,
            iou_history: ious,
            alignment: match inputs
                .get_opt("pose_history")
                .and_then(|h| h.items.iter().find_map(Pose::solver_of))
            {
                Some(solver) => solver.to_string(),
                None => ctx.params.str("label")?.to_string(),
            },
        };
        crate::record::emit(ctx, || crate::record::Artefact::Aligned(&object));
        Ok(NodeOutputs::new().with("object", object.to_value()))
    }
}
