//! Simulated segmentation (SAM3 stand-in): ground-truth instance masks of the objects whose
//! label or synonyms match the prompt, with missed detections, boundary noise and a minimum
//! visible size, as SAM3 behaves.

use std::path::PathBuf;
use std::sync::Arc;

use rand::Rng;
use ras_backends::registry::{unit, Entry, FieldError, Knobs, Role};
use ras_backends::{BackendError, BackendRegistry, Built, Detection, Prompt, Segmenter};
use ras_scene::{Image, Mask};
use serde::{Deserialize, Serialize};

use crate::{fail, instances, require_ground_truth, rng, scene};

/// `backends.segment` with `backend: sim`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimSegmentConfig {
    /// The C3DR-Synth scene whose ground truth is simulated.
    pub ground_truth: PathBuf,
    /// Probability of missing an object in one frame.
    pub miss_rate: f64,
    /// Probability that a boundary pixel is dropped.
    pub boundary_noise: f64,
    pub seed: u64,
}

impl Default for SimSegmentConfig {
    fn default() -> Self {
        SimSegmentConfig {
            ground_truth: PathBuf::new(),
            miss_rate: 0.05,
            boundary_noise: 0.3,
            seed: 5,
        }
    }
}

impl Knobs for SimSegmentConfig {
    fn check(&self) -> Result<(), FieldError> {
        require_ground_truth(&self.ground_truth)?;
        unit("miss_rate", self.miss_rate)?;
        unit("boundary_noise", self.boundary_noise)
    }
}

pub(crate) fn register(reg: &mut BackendRegistry) {
    reg.register(
        Entry::new::<SimSegmentConfig, _>(
            Role::Segment,
            crate::NAME,
            "simulated SAM3: ground-truth instance masks of a C3DR-Synth scene, with misses and boundary noise",
            &["ground_truth"],
            |c| Ok(Built::Segment(Arc::new(SimSegmenter { cfg: c }))),
        )
        .simulated(),
    );
}

/// Category names compared as the pipeline's registry compares them (lowercase, single spaces,
/// a trailing plural `s` dropped), so that a prompt finds the objects it names.
fn normalise(s: &str) -> String {
    s.trim()
        .to_lowercase()
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
        .trim_end_matches('s')
        .to_string()
}

pub struct SimSegmenter {
    pub cfg: SimSegmentConfig,
}

impl Segmenter for SimSegmenter {
    fn name(&self) -> &str {
        "sim-segment"
    }

    fn segment(&self, _image: &Image, _prompts: &[String]) -> Result<Vec<Detection>, BackendError> {
        Err(fail(
            "sim-segment",
            "the simulated segmenter needs the frame's index in the video (segment_frame)",
        ))
    }

    fn segment_frame(
        &self,
        image: &Image,
        index: usize,
        prompts: &[Prompt],
    ) -> Result<Vec<Detection>, BackendError> {
        let cfg = &self.cfg;
        let scene = scene(&cfg.ground_truth)?;
        // Which ground-truth objects each prompt finds (label or any synonym).
        let prompt_hits: Vec<(&str, Vec<u32>)> = prompts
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
                (c.label.as_str(), ids)
            })
            .collect();
        let ids = instances(&scene.dir, index)?;
        let (w, h) = (image.width, image.height);
        if ids.len() != (w * h) as usize {
            return Err(fail(
                "sim-segment",
                format!("frame {index} is {w}x{h}, unlike the ground truth's: the input is not this scene's video"),
            ));
        }
        let mut rng = rng(cfg.seed, &format!("segment/{index}"));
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
                if m.area() == 0 {
                    continue;
                }
                dets.push(Detection {
                    label: label.to_string(),
                    bbox: bbox(&m),
                    mask: m,
                    score: 0.9,
                });
            }
        }
        Ok(dets)
    }
}

/// `[x0, y0, x1, y1]` of a non-empty mask (x1, y1 exclusive).
fn bbox(m: &Mask) -> [f32; 4] {
    let (mut x0, mut y0, mut x1, mut y1) = (u32::MAX, u32::MAX, 0, 0);
    for y in 0..m.height {
        for x in 0..m.width {
            if m.data[(y * m.width + x) as usize] != 0 {
                x0 = x0.min(x);
                y0 = y0.min(y);
                x1 = x1.max(x + 1);
                y1 = y1.max(y + 1);
            }
        }
    }
    [x0 as f32, y0 as f32, x1 as f32, y1 as f32]
}
