use crate::{Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs, PortType, Value};

use super::scalar;

/// `a + b`.
pub struct Add(NodeManifest);

impl Add {
    /// The node type, with its manifest.
    pub fn new() -> Self {
        Add(NodeManifest::new("debug.add", "1", "Adds two scalars.")
            .input("a", PortType::Scalar, "first term")
            .input("b", PortType::Scalar, "second term")
            .output("out", PortType::Scalar, "a + b"))
    }
}

impl Default for Add {
    fn default() -> Self {
        Self::new()
    }
}

impl Node for Add {
    fn manifest(&self) -> &NodeManifest {
        &self.0
    }

    fn run(&self, _ctx: &NodeContext<'_>, inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        let a = scalar(inputs.get("a")?, "a")?;
        let b = scalar(inputs.get("b")?, "b")?;
        Ok(NodeOutputs::new().with("out", Value::scalar(a + b)))
    }
}
