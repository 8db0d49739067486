//! `segment.track`: masks of every category in every frame, linked into tracks.
//!
//! Backend `sim` (C3DR-Synth default): ground-truth instance masks of the objects whose label
//! or synonyms match the prompt, with missed detections, boundary noise and a minimum visible
//! size, as SAM3 behaves; tracks then come from [`super::tracker`].

use rand::Rng;
use ras_engine::{
    Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs, ParamKind, PortType,
    ResourceClass,
};
use ras_scene::Mask;
use serde::Deserialize;

use super::tracker::Tracker;
use crate::backends::{backend_name, parse};
use crate::data::{input, Categories, Frames, MaskCrop, PortData, Tracks};
use crate::discovery::registry::normalise;
use crate::sim;

pub struct Track(NodeManifest);

impl Track {
    pub fn new() -> Self {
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
        )
    }
}

impl Default for Track {
    fn default() -> Self {
        Self::new()
    }
}

#[derive(Deserialize)]
#[serde(default, deny_unknown_fields)]
struct SimSegmentConfig {
    backend: String,
    /// Probability of missing an object in one frame.
    miss_rate: f64,
    /// Probability that a boundary pixel is dropped.
    boundary_noise: f64,
    seed: u64,
}

impl Default for SimSegmentConfig {
    fn default() -> Self {
        SimSegmentConfig {
            backend: "sim".into(),
            miss_rate: 0.05,
            boundary_noise: 0.3,
            seed: 5,
        }
    }
}

impl Node for Track {
    fn manifest(&self) -> &NodeManifest {
        &self.0
    }

    fn model_files(
        &self,
        backend: Option<&serde_json::Value>,
        base: &std::path::Path,
    ) -> Vec<std::path::PathBuf> {
        crate::backends::model_paths(backend, base)
    }

    fn run(&self, ctx: &NodeContext<'_>, inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        let frames: Frames = input(inputs, "frames")?;
        let cats: Categories = input(inputs, "categories")?;
        let mut tracker = Tracker::new(
            ctx.params.f64("iou_threshold")?,
            ctx.params.usize("max_gap")? * ctx.params.usize("stride")?,
        );
        match backend_name(ctx.backend).as_str() {
            "sim" => {}
            "sam3-onnx" => {
                use ras_backends::sam3_onnx::{Sam3Onnx, Sam3OnnxConfig};
                use ras_backends::Segmenter;
                let cfg: Sam3OnnxConfig =
                    crate::backends::real_config("segment", ctx.backend, ctx.base_dir)?;
                let model = Sam3Onnx::new(cfg)
                    .map_err(|e| NodeError::backend("segment", None, e.to_string()))?;
                let prompts: Vec<String> = cats.list.iter().map(|c| c.label.clone()).collect();
                let min_area = ctx.params.usize("min_area")?;
                for f in (0..frames.images.len()).step_by(ctx.params.usize("stride")?) {
                    ctx.check_cancelled()?;
                    let dets = model
                        .segment(&frames.images[f], &prompts)
                        .map_err(|e| NodeError::backend("segment", None, e.to_string()))?;
                    let dets = dets
                        .into_iter()
                        .filter(|d| d.mask.area() >= min_area)
                        .filter_map(|d| MaskCrop::from_mask(&d.mask).map(|m| (d.label, m, d.score)))
                        .collect();
                    tracker.push(f, dets);
                }
                return Ok(NodeOutputs::new().with("tracks", Tracks(tracker.finish()).to_value()));
            }
            other => {
                return Err(NodeError::backend(
                    "segment",
                    None,
                    format!("unknown segment backend `{other}` (available: sim, sam3-onnx)"),
                ))
            }
        }
        let cfg: SimSegmentConfig = parse("segment", ctx.backend)?;
        let dir = sim::require_scene_dir(&frames.scene_dir, "segment")?;
        let scene = sim::scene(&dir)?;
        // Which ground-truth objects each prompt finds (label or any synonym).
        let prompt_hits: Vec<(String, Vec<u32>)> = cats
            .list
            .iter()
            .map(|c| {
                let names: Vec<String> = std::iter::once(&c.label)
                    .chain(&c.synonyms)
                    .map(|n| normalise(n))
                    .collect();
                let ids = scene
                    .gt
                    .objects
                    .iter()
                    .filter(|o| {
                        std::iter::once(&o.label)
                            .chain(&o.synonyms)
                            .any(|n| names.contains(&normalise(n)))
                    })
                    .map(|o| o.id)
                    .collect();
                (c.label.clone(), ids)
            })
            .collect();
        let min_area = ctx.params.usize("min_area")?;
        let stride = ctx.params.usize("stride")?;
        let n = frames.images.len();
        for f in (0..n).step_by(stride) {
            ctx.check_cancelled()?;
            ctx.progress(f as u64, n as u64);
            let src = frames.source_index[f];
            let ids = sim::instances(&scene.dir, src)?;
            let (w, h) = (frames.images[f].width, frames.images[f].height);
            let mut rng = sim::rng(cfg.seed, &format!("segment/{src}"));
            let mut dets = Vec::new();
            for (label, gt_ids) in &prompt_hits {
                for &gid in gt_ids {
                    if rng.random::<f64>() < cfg.miss_rate {
                        continue;
                    }
                    let mut m = Mask {
                        width: w,
                        height: h,
                        data: ids.iter().map(|&i| (i == gid) as u8).collect(),
                    };
                    // Boundary noise: drop some pixels that touch the background.
                    let orig = m.clone();
                    for y in 1..h.saturating_sub(1) {
                        for x in 1..w.saturating_sub(1) {
                            let i = (y * w + x) as usize;
                            if orig.data[i] != 0 {
                                let edge = orig.data[i - 1] == 0
                                    || orig.data[i + 1] == 0
                                    || orig.data[i - w as usize] == 0
                                    || orig.data[i + w as usize] == 0;
                                if edge && rng.random::<f64>() < cfg.boundary_noise {
                                    m.data[i] = 0;
                                }
                            }
                        }
                    }
                    if m.area() < min_area {
                        continue;
                    }
                    if let Some(crop) = MaskCrop::from_mask(&m) {
                        dets.push((label.clone(), crop, 0.9));
                    }
                }
            }
            tracker.push(f, dets);
        }
        Ok(NodeOutputs::new().with("tracks", Tracks(tracker.finish()).to_value()))
    }
}
