use crate::{
    Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs, ParamKind, PortType, Value,
};

use super::scalar;

/// Passes its input through, but as a fallback: the output is marked degraded when the input
/// equals `value`, the way a node that could not reach its model answers with a default. Lets
/// tests check that degraded results are used but never become cache hits.
pub struct Fallback(NodeManifest);

impl Fallback {
    /// The node type, with its manifest.
    pub fn new() -> Self {
        Fallback(
            NodeManifest::new(
                "debug.fallback",
                "1",
                "Passes the input through; marks the output degraded when it equals `value`.",
            )
            .input("x", PortType::Scalar, "value to pass")
            .output("out", PortType::Scalar, "the same value")
            .param(
                "value",
                ParamKind::Float {
                    min: None,
                    max: None,
                },
                None,
                "the value answered by a fallback",
            ),
        )
    }
}

impl Default for Fallback {
    fn default() -> Self {
        Self::new()
    }
}

impl Node for Fallback {
    fn manifest(&self) -> &NodeManifest {
        &self.0
    }

    fn run(&self, ctx: &NodeContext<'_>, inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        let x = scalar(inputs.get("x")?, "x")?;
        let out = NodeOutputs::new().with("out", Value::scalar(x));
        Ok(if x == ctx.params.f64("value")? {
            out.degrade(format!("{x} is a fallback answer"))
        } else {
            out
        })
    }
}
