//! `discovery.global`: the global-video ablation of Stage 1. All keyframes go to the VLM in one
//! query; the answers are unioned by exact label and attributed to the first keyframe. A graph
//! wires it in place of `discovery.progressive`.

use std::sync::Arc;

use ras_backends::BackendRegistry;
use ras_engine::{Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs};

use crate::backends;
use crate::data::{input, Frames, Indices, PortData};

/// The `discovery.global` node type: the global-video ablation (module docs).
pub struct Global(NodeManifest, Arc<BackendRegistry>);

impl Global {
    /// The node type; its VLM is built from the run's `backends.vlm` section through `backends`.
    pub fn new(backends: Arc<BackendRegistry>) -> Self {
        Global(
            super::manifest(
                "discovery.global",
                "Sends all keyframes to the VLM in one query (Stage 1 ablation).",
                "the answer",
            ),
            backends,
        )
    }
}

impl Node for Global {
    fn manifest(&self) -> &NodeManifest {
        &self.0
    }

    fn run(&self, ctx: &NodeContext<'_>, inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        let frames: Frames = input(inputs, "frames")?;
        let keys: Indices = input(inputs, "keyframes")?;
        super::check_keyframes(&keys, &frames)?;
        let vlm = backends::vlm(&self.1, ctx)?;
        let images: Vec<_> = keys.0.iter().map(|&f| frames.images[f].clone()).collect();
        let answer = vlm
            .discover_video(&images)
            .map_err(|e| NodeError::backend("vlm", None, e.to_string()))?;
        crate::record::emit(ctx, || crate::record::Artefact::DiscoveryQuery {
            frame: None,
            prompt: ras_backends::vlm_prompts::discovery_video(images.len()),
            answer: &answer,
        });
        let first = keys.0.first().copied().unwrap_or(0);
        let cats = super::exact_union(vec![(answer, first)], 1);
        crate::record::emit(ctx, || crate::record::Artefact::Categories(&cats));
        Ok(NodeOutputs::new().with("categories", cats.to_value()))
    }
}
