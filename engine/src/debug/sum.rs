use crate::{Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs, PortType, Value};

use super::scalar;

/// Sums a gathered list: the usual sink after a `map`.
pub struct Sum(NodeManifest);

impl Sum {
    /// The node type, with its manifest.
    pub fn new() -> Self {
        Sum(
            NodeManifest::new("debug.sum", "1", "Sums a list of scalars.")
                .input("items", PortType::list_of(PortType::Scalar), "values")
                .output("out", PortType::Scalar, "their sum"),
        )
    }
}

impl Default for Sum {
    fn default() -> Self {
        Self::new()
    }
}

impl Node for Sum {
    fn manifest(&self) -> &NodeManifest {
        &self.0
    }

    fn run(&self, _ctx: &NodeContext<'_>, inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        let list = inputs.get("items")?;
        let mut total = 0.0;
        for v in &list.items {
            total += scalar(v, "items")?;
        }
        Ok(NodeOutputs::new().with("out", Value::scalar(total)))
    }
}
