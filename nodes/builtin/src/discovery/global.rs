//! `discovery.global`: the global-video ablation of Stage 1. All keyframes go to the VLM in one
//! query; the answers are unioned by exact label and attributed to the first keyframe. A graph
//! wires it in place of `discovery.progressive`.

use std::sync::Arc;

use ras_backends::BackendRegistry;
use ras_engine::{
    Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs, PortType, ResourceClass,
};

use super::registry::Registry;
use crate::backends;
use crate::data::{input, Categories, Frames, Indices, PortData};

pub struct Global(NodeManifest, Arc<BackendRegistry>);

impl Global {
    pub fn new(backends: Arc<BackendRegistry>) -> Self {
        Global(
            NodeManifest::new(
                "discovery.global",
                "1",
                "Sends all keyframes to the VLM in one query (Stage 1 ablation).",
            )
            .input("frames", PortType::Frames, "the video")
            .input("keyframes", PortType::Indices, "frames to query")
            .output("categories", PortType::Categories, "the answer")
            .backend("vlm")
            .resource(ResourceClass::Net),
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
        let mut reg = Registry {
            merge_synonyms: false,
            ..Default::default()
        };
        crate::record::emit(ctx, || crate::record::Artefact::DiscoveryQuery {
            frame: None,
            prompt: ras_backends::vlm_prompts::discovery_video(images.len()),
            answer: &answer,
        });
        let raw = answer.len();
        for a in answer {
            reg.add(&a, keys.0.first().copied().unwrap_or(0));
        }
        let cats = Categories {
            list: reg.entries,
            queries: 1,
            raw_answers: raw,
        };
        crate::record::emit(ctx, || crate::record::Artefact::Categories(&cats));
        Ok(NodeOutputs::new().with("categories", cats.to_value()))
    }
}
