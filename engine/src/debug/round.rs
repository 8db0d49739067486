use crate::{
    Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs, ParamKind, PortType, Value,
};

use super::scalar;

/// Rounds down to a multiple of `step`. Different inputs often give the same output, which is
/// exactly what early cutoff needs to be tested.
pub struct Round(NodeManifest);

impl Round {
    /// The node type, with its manifest.
    pub fn new() -> Self {
        Round(
            NodeManifest::new("debug.round", "1", "Rounds down to a multiple of `step`.")
                .input("x", PortType::Scalar, "value")
                .output("out", PortType::Scalar, "floor(x / step) * step")
                .param(
                    "step",
                    ParamKind::Float {
                        min: Some(1e-12),
                        max: None,
                    },
                    Some(serde_json::json!(1.0)),
                    "rounding step",
                ),
        )
    }
}

impl Default for Round {
    fn default() -> Self {
        Self::new()
    }
}

impl Node for Round {
    fn manifest(&self) -> &NodeManifest {
        &self.0
    }

    fn run(&self, ctx: &NodeContext<'_>, inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        let x = scalar(inputs.get("x")?, "x")?;
        let step = ctx.params.f64("step")?;
        Ok(NodeOutputs::new().with("out", Value::scalar((x / step).floor() * step)))
    }
}
