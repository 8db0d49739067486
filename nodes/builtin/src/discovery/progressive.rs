//! `discovery.progressive`: the category list of the video (paper Stage 1).
//!
//! `mode: progressive` (the method) queries the keyframes one by one, each time asking only for
//! objects not already in the registry; `single_frame` (ablation) queries each keyframe
//! independently and unions the answers; `global` (ablation) sends all keyframes in one query.

use std::sync::Arc;

use ras_backends::BackendRegistry;
use ras_engine::{
    Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs, ParamKind, PortType,
    ResourceClass,
};

use super::registry::Registry;
use crate::backends;
use crate::data::{input, Categories, Frames, Indices, PortData};

pub struct Progressive(NodeManifest, Arc<BackendRegistry>);

impl Progressive {
    pub fn new(backends: Arc<BackendRegistry>) -> Self {
        Progressive(
            NodeManifest::new("discovery.progressive", "1", "Builds the open-vocabulary category list with the VLM and a dynamic registry (Stage 1).")
                .input("frames", PortType::Frames, "the video")
                .input("keyframes", PortType::Indices, "frames to query")
                .output("categories", PortType::Categories, "the registry")
                .param("mode", ParamKind::Enum { choices: vec!["progressive".into(), "single_frame".into(), "global".into()] }, Some(serde_json::json!("progressive")), "discovery strategy")
                .backend("vlm")
                .resource(ResourceClass::Net),
            backends,
        )
    }
}

impl Node for Progressive {
    fn manifest(&self) -> &NodeManifest {
        &self.0
    }

    fn run(&self, ctx: &NodeContext<'_>, inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        let frames: Frames = input(inputs, "frames")?;
        let keys: Indices = input(inputs, "keyframes")?;
        let vlm = backends::vlm(&self.1, ctx)?;
        let mode = ctx.params.str("mode")?;
        let mut reg = Registry {
            merge_synonyms: mode == "progressive",
            ..Default::default()
        };
        let mut queries = 0;
        let mut raw = 0;
        let err = |e: ras_backends::BackendError| NodeError::backend("vlm", None, e.to_string());
        for &f in &keys.0 {
            if f >= frames.images.len() {
                return Err(NodeError::input(
                    "keyframes",
                    format!("frame {f} is out of range ({} frames)", frames.images.len()),
                ));
            }
        }
        if mode == "global" {
            let images: Vec<_> = keys.0.iter().map(|&f| frames.images[f].clone()).collect();
            let answer = vlm.discover_video(&images).map_err(err)?;
            crate::record::emit(ctx, || crate::record::Artefact::DiscoveryQuery {
                frame: None,
                prompt: ras_backends::vlm_prompts::discovery_video(images.len()),
                answer: &answer,
            });
            queries = 1;
            raw += answer.len();
            for a in answer {
                reg.add(&a, keys.0.first().copied().unwrap_or(0));
            }
        } else {
            for (n, &f) in keys.0.iter().enumerate() {
                ctx.check_cancelled()?;
                ctx.progress(n as u64, keys.0.len() as u64);
                let shown = if mode == "progressive" {
                    reg.names()
                } else {
                    Vec::new()
                };
                let answer = vlm.discover(&frames.images[f], &shown).map_err(err)?;
                crate::record::emit(ctx, || crate::record::Artefact::DiscoveryQuery {
                    frame: Some(f),
                    prompt: ras_backends::vlm_prompts::discovery(&shown),
                    answer: &answer,
                });
                queries += 1;
                raw += answer.len();
                for a in answer {
                    reg.add(&a, f);
                }
            }
        }
        let cats = Categories {
            list: reg.entries,
            queries,
            raw_answers: raw,
        };
        crate::record::emit(ctx, || crate::record::Artefact::Categories(&cats));
        Ok(NodeOutputs::new().with("categories", cats.to_value()))
    }
}
