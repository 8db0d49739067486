//! `discovery.single_frame`: the single-frame merging ablation of Stage 1. Each keyframe is
//! queried on its own, with nothing shown of what earlier frames found, and the answers are
//! unioned by exact label only (no synonym folding): the redundancy this leaves is what the
//! ablation measures. A graph wires it in place of `discovery.progressive`.

use std::sync::Arc;

use ras_backends::BackendRegistry;
use ras_engine::{Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs};

use crate::backends;
use crate::data::{input, Frames, Indices, PortData};

/// The `discovery.single_frame` node type: the single-frame merging ablation (module docs).
pub struct SingleFrame(NodeManifest, Arc<BackendRegistry>);

impl SingleFrame {
    /// The node type; its VLM is built from the run's `backends.vlm` section through `backends`.
    pub fn new(backends: Arc<BackendRegistry>) -> Self {
        SingleFrame(
            super::manifest(
                "discovery.single_frame",
                "Queries the VLM on each keyframe independently and unions the answers (Stage 1 ablation).",
                "the union of the answers",
            ),
            backends,
        )
    }
}

impl Node for SingleFrame {
    fn manifest(&self) -> &NodeManifest {
        &self.0
    }

    fn run(&self, ctx: &NodeContext<'_>, inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        let frames: Frames = input(inputs, "frames")?;
        let keys: Indices = input(inputs, "keyframes")?;
        super::check_keyframes(&keys, &frames)?;
        let vlm = backends::vlm(&self.1, ctx)?;
        let mut answers = Vec::with_capacity(keys.0.len());
        for (n, &f) in keys.0.iter().enumerate() {
            ctx.check_cancelled()?;
            ctx.progress(n as u64, keys.0.len() as u64);
            let answer = vlm
                .discover(&frames.images[f], &[])
                .map_err(|e| NodeError::backend("vlm", None, e.to_string()))?;
            crate::record::emit(ctx, || crate::record::Artefact::DiscoveryQuery {
                frame: Some(f),
                prompt: ras_backends::vlm_prompts::discovery(&[]),
                answer: &answer,
            });
            answers.push((answer, f));
        }
        let cats = super::exact_union(answers, keys.0.len());
        crate::record::emit(ctx, || crate::record::Artefact::Categories(&cats));
        Ok(NodeOutputs::new().with("categories", cats.to_value()))
    }
}
