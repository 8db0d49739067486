use crate::{
    Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs, ParamKind, PortType, Value,
};

use super::scalar;

/// Fails when its input equals `value`; otherwise passes it through. Lets tests make exactly one
/// object of a fan-out fail.
pub struct FailIf(NodeManifest);

impl FailIf {
    /// The node type, with its manifest.
    pub fn new() -> Self {
        FailIf(
            NodeManifest::new(
                "debug.fail_if",
                "1",
                "Fails when the input equals `value`, else passes it through.",
            )
            .input("x", PortType::Scalar, "value to test")
            .output("out", PortType::Scalar, "the same value")
            .param(
                "value",
                ParamKind::Float {
                    min: None,
                    max: None,
                },
                None,
                "the value that fails",
            ),
        )
    }
}

impl Default for FailIf {
    fn default() -> Self {
        Self::new()
    }
}

impl Node for FailIf {
    fn manifest(&self) -> &NodeManifest {
        &self.0
    }

    fn run(&self, ctx: &NodeContext<'_>, inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        let x = scalar(inputs.get("x")?, "x")?;
        if x == ctx.params.f64("value")? {
            return Err(NodeError::failed(format!(
                "input is {x}, the failing value"
            )));
        }
        Ok(NodeOutputs::new().with("out", Value::scalar(x)))
    }
}
