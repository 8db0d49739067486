use crate::{
    Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs, ParamKind, PortType, Value,
};

/// The list `0, 1, …, n-1`: a source for `map` fan-outs in tests.
pub struct Range(NodeManifest);

impl Range {
    /// The node type, with its manifest.
    pub fn new() -> Self {
        Range(
            NodeManifest::new("debug.range", "1", "Emits the list of scalars 0..n.")
                .output(
                    "list",
                    PortType::list_of(PortType::Scalar),
                    "0, 1, ..., n-1",
                )
                .param(
                    "n",
                    ParamKind::Int {
                        min: Some(0),
                        max: Some(1_000_000),
                    },
                    Some(serde_json::json!(4)),
                    "list length",
                ),
        )
    }
}

impl Default for Range {
    fn default() -> Self {
        Self::new()
    }
}

impl Node for Range {
    fn manifest(&self) -> &NodeManifest {
        &self.0
    }

    fn run(&self, ctx: &NodeContext<'_>, _inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        let n = ctx.params.usize("n")?;
        let items = (0..n).map(|i| Value::scalar(i as f64)).collect();
        Ok(NodeOutputs::new().with("list", Value::list(PortType::Scalar, items)))
    }
}
