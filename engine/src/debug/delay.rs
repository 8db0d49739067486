use std::time::{Duration, Instant};

use crate::{
    Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs, ParamKind, PortType, Value,
};

use super::scalar;

/// Passes its input through after `ms` milliseconds: stands in for a slow model call when
/// testing interruption and resumption.
pub struct Delay(NodeManifest);

impl Delay {
    /// The node type, with its manifest.
    pub fn new() -> Self {
        Delay(
            NodeManifest::new(
                "debug.delay",
                "1",
                "Passes a scalar through after sleeping `ms` milliseconds (cancellable).",
            )
            .input("x", PortType::Scalar, "value to pass through")
            .output("out", PortType::Scalar, "the same value")
            .param(
                "ms",
                ParamKind::Int {
                    min: Some(0),
                    max: None,
                },
                Some(serde_json::json!(100)),
                "delay in milliseconds",
            ),
        )
    }
}

impl Default for Delay {
    fn default() -> Self {
        Self::new()
    }
}

impl Node for Delay {
    fn manifest(&self) -> &NodeManifest {
        &self.0
    }

    fn run(&self, ctx: &NodeContext<'_>, inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        let x = scalar(inputs.get("x")?, "x")?;
        let total = Duration::from_millis(ctx.params.i64("ms")? as u64);
        let start = Instant::now();
        while start.elapsed() < total {
            ctx.check_cancelled()?;
            std::thread::sleep((total - start.elapsed()).min(Duration::from_millis(20)));
        }
        Ok(NodeOutputs::new().with("out", Value::scalar(x)))
    }
}
