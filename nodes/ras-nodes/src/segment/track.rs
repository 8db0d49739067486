//! `segment.track`: masks of every category in every frame, linked into tracks.
//!
//! The configured segmenter (SAM3 or a swap) is prompted with every category (its label and
//! synonyms) in every `stride`-th frame; masks below `min_area` are dropped and the rest are
//! linked into tracks by [`super::tracker`].

use std::sync::Arc;

use ras_backends::{BackendRegistry, Prompt};
use ras_engine::{
    Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs, ParamKind, PortType,
    ResourceClass,
};

use super::tracker::Tracker;
use crate::data::{input, Categories, Frames, MaskCrop, PortData, Tracks};

/// The `segment.track` node type: per-frame masks linked into tracks (module docs).
pub struct Track(NodeManifest, Arc<BackendRegistry>);

impl Track {
    /// The node type; its segmenter is built from the run's `backends.segment` section through `backends`.
    pub fn new(backends: Arc<BackendRegistry>) -> Self {
        Track(
            NodeManifest::new("segment.track", "1", "Text-prompted segmentation of every category in every frame (SAM3 or the configured segmenter), linked into 2D tracks.")
                .input("frames", PortType::Frames, "the video")
                .input("categories", PortType::Categories, "text prompts")
                .output("tracks", PortType::Tracks, "2D mask tracks")
                .param("stride", ParamKind::Int { min: Some(1), max: None }, Some(serde_json::json!(1)), "segment every n-th frame")
                .param("iou_threshold", ParamKind::Float { min: Some(0.0), max: Some(1.0) }, Some(serde_json::json!(0.3)), "minimum mask IoU to continue a track")
                .param("max_gap", ParamKind::Int { min: Some(1), max: None }, Some(serde_json::json!(3)), "frames a track may be unseen before it ends")
                .param("min_area", ParamKind::Int { min: Some(1), max: None }, Some(serde_json::json!(150)), "smallest mask (pixels) reported")
                .backend("segment")
                .resource(ResourceClass::Gpu),
            backends,
        )
    }
}

impl Node for Track {
    fn manifest(&self) -> &NodeManifest {
        &self.0
    }

    fn run(&self, ctx: &NodeContext<'_>, inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        let frames: Frames = input(inputs, "frames")?;
        let cats: Categories = input(inputs, "categories")?;
        let mut tracker = Tracker::new(
            ctx.params.f64("iou_threshold")?,
            ctx.params.usize("max_gap")? * ctx.params.usize("stride")?,
        );
        let model = crate::backends::segmenter(&self.1, ctx)?;
        let prompts: Vec<Prompt> = cats
            .list
            .iter()
            .map(|c| Prompt {
                label: c.label.clone(),
                synonyms: c.synonyms.clone(),
            })
            .collect();
        let min_area = ctx.params.usize("min_area")?;
        let n = frames.images.len();
        for f in (0..n).step_by(ctx.params.usize("stride")?) {
            ctx.check_cancelled()?;
            ctx.progress(f as u64, n as u64);
            let dets = model
                .segment_frame(&frames.images[f], frames.source_index[f], &prompts)
                .map_err(|e| NodeError::backend("segment", None, e.to_string()))?;
            let dets = dets
                .into_iter()
                .filter(|d| d.mask.area() >= min_area)
                .filter_map(|d| MaskCrop::from_mask(&d.mask).map(|m| (d.label, m, d.score)))
                .collect();
            tracker.push(f, dets);
        }
        let tracks = Tracks(tracker.finish());
        crate::record::emit(ctx, || crate::record::Artefact::Tracks(&tracks.0));
        Ok(NodeOutputs::new().with("tracks", tracks.to_value()))
    }
}
