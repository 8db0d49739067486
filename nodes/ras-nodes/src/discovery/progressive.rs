//! `discovery.progressive`: the category list of the video (paper Stage 1).
//!
//! The method queries the keyframes one by one, each time asking only for objects not already in
//! the registry, which folds synonyms. Its ablations are node types of their own that a graph
//! wires in instead: `discovery.single_frame` (each keyframe independently, answers unioned) and
//! `discovery.global` (all keyframes in one query).

use std::sync::Arc;

use ras_backends::BackendRegistry;
use ras_engine::{Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs};

use super::registry::CategoryRegistry;
use crate::backends;
use crate::data::{input, Categories, Frames, Indices, PortData};

/// The `discovery.progressive` node type: the paper's progressive discovery (module docs).
pub struct Progressive(NodeManifest, Arc<BackendRegistry>);

impl Progressive {
    /// The node type; its VLM is built from the run's `backends.vlm` section through `backends`.
    pub fn new(backends: Arc<BackendRegistry>) -> Self {
        Progressive(
            super::manifest(
                "discovery.progressive",
                "Builds the open-vocabulary category list with the VLM and a dynamic registry (Stage 1).",
                "the registry",
            ),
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
        let mut reg = CategoryRegistry {
            merge_synonyms: true,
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
        for (n, &f) in keys.0.iter().enumerate() {
            ctx.check_cancelled()?;
            ctx.progress(n as u64, keys.0.len() as u64);
            let shown = reg.names();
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
        let cats = Categories {
            list: reg.entries,
            queries,
            raw_answers: raw,
        };
        crate::record::emit(ctx, || crate::record::Artefact::Categories(&cats));
        Ok(NodeOutputs::new().with("categories", cats.to_value()))
    }
}
