use crate::{
    Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs, ParamKind, PortType, Value,
};

/// Emits its `value` param: the usual source of test graphs.
pub struct Constant(NodeManifest);

impl Constant {
    /// The node type, with its manifest.
    pub fn new() -> Self {
        Constant(
            NodeManifest::new(
                "debug.constant",
                "1",
                "Emits the `value` param as a scalar.",
            )
            .output("out", PortType::Scalar, "the value")
            .param(
                "value",
                ParamKind::Float {
                    min: None,
                    max: None,
                },
                Some(serde_json::json!(0.0)),
                "value to emit",
            ),
        )
    }
}

impl Default for Constant {
    fn default() -> Self {
        Self::new()
    }
}

impl Node for Constant {
    fn manifest(&self) -> &NodeManifest {
        &self.0
    }

    fn run(&self, ctx: &NodeContext<'_>, _inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        Ok(NodeOutputs::new().with("out", Value::scalar(ctx.params.f64("value")?)))
    }
}
