use crate::{Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs, PortType};

/// Always panics: proves the scheduler turns a panic into a node failure.
pub struct Panic(NodeManifest);

impl Panic {
    /// The node type, with its manifest.
    pub fn new() -> Self {
        Panic(
            NodeManifest::new("debug.panic", "1", "Panics (to test failure isolation).")
                .input("x", PortType::Scalar, "ignored")
                .output("out", PortType::Scalar, "never produced"),
        )
    }
}

impl Default for Panic {
    fn default() -> Self {
        Self::new()
    }
}

impl Node for Panic {
    fn manifest(&self) -> &NodeManifest {
        &self.0
    }

    fn run(&self, _ctx: &NodeContext<'_>, _inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        panic!("debug.panic was asked to panic")
    }
}
