//! Stage 1: progressive object discovery (`progressive`), and its ablations as node types of
//! their own (`single_frame`, `global`).
pub mod global;
pub mod progressive;
pub mod registry;
pub mod single_frame;

use ras_engine::{NodeError, NodeManifest, PortType, ResourceClass};

use crate::data::{Categories, Frames, Indices};

/// The manifest every Stage 1 node type shares: video and keyframes in, categories out, the
/// VLM as its backend. One definition, so the ablation node types stay drop-in replacements for
/// `discovery.progressive` (a rewiring swaps the node type, never the ports).
fn manifest(name: &str, summary: &str, output: &str) -> NodeManifest {
    NodeManifest::new(name, "1", summary)
        .input("frames", PortType::Frames, "the video")
        .input("keyframes", PortType::Indices, "frames to query")
        .output("categories", PortType::Categories, output)
        .backend("vlm")
        .resource(ResourceClass::Net)
}

/// The ablations' union of answers: exact labels only (no synonym folding), each attributed to
/// the frame whose query first named it. The redundancy this leaves is what they measure.
fn exact_union(answers: Vec<(Vec<String>, usize)>, queries: usize) -> Categories {
    let mut reg = registry::CategoryRegistry {
        merge_synonyms: false,
        ..Default::default()
    };
    let mut raw = 0;
    for (answer, frame) in answers {
        raw += answer.len();
        for a in answer {
            reg.add(&a, frame);
        }
    }
    Categories {
        list: reg.entries,
        queries,
        raw_answers: raw,
    }
}

/// Refuses keyframe indices outside the video, naming the port.
fn check_keyframes(keys: &Indices, frames: &Frames) -> Result<(), NodeError> {
    match keys.0.iter().find(|&&f| f >= frames.images.len()) {
        Some(f) => Err(NodeError::input(
            "keyframes",
            format!("frame {f} is out of range ({} frames)", frames.images.len()),
        )),
        None => Ok(()),
    }
}
