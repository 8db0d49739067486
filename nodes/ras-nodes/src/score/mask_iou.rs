//! `score.mask_iou`: mean mask IoU of the renderings against the real masks over the
//! alignment views, the measure by which Stage 4 keeps its best iterate.

use ras_engine::{
    Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs, PortType, Value,
};

use crate::align::data::{AlignViews, Parts, Renders};

/// The `score.mask_iou` node type: mean mask IoU over the alignment views (module docs).
pub struct MaskIou(NodeManifest);

impl MaskIou {
    /// The node type with its manifest (ports, params), for the registry.
    pub fn new() -> Self {
        MaskIou(
            NodeManifest::new(
                "score.mask_iou",
                "1",
                "Mean mask IoU of renderings against the real masks over the alignment views.",
            )
            .input(
                "renders",
                PortType::Renders,
                "the object rendered in every view",
            )
            .input("views", PortType::AlignViews, "the real masks")
            .output("iou", PortType::Scalar, "mean IoU in [0, 1]"),
        )
    }
}

impl Default for MaskIou {
    fn default() -> Self {
        Self::new()
    }
}

impl Node for MaskIou {
    fn manifest(&self) -> &NodeManifest {
        &self.0
    }

    fn run(&self, _ctx: &NodeContext<'_>, inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        // Masks only, on both sides.
        let masks = Parts {
            mask: true,
            ..Parts::default()
        };
        let renders = Renders::from_value_parts(inputs.get("renders")?, "renders", masks)?;
        let views = AlignViews::from_value_parts(inputs.get("views")?, "views", masks)?;
        if renders.views.len() != views.views.len() {
            return Err(NodeError::input(
                "renders",
                format!(
                    "{} renderings for {} views",
                    renders.views.len(),
                    views.views.len()
                ),
            ));
        }
        let iou = renders
            .views
            .iter()
            .zip(&views.views)
            .map(|(o, v)| o.mask.iou(&v.mask))
            .sum::<f64>()
            / views.views.len().max(1) as f64;
        Ok(NodeOutputs::new().with("iou", Value::scalar(iou)))
    }
}
