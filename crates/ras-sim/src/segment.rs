//! Simulated segmentation (SAM3 stand-in): ground-truth instance masks of the objects whose
//! label or synonyms match the prompt, with missed detections, boundary noise and a minimum
//! visible size, as SAM3 behaves.

use std::collections::HashMap;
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
    /// Which preset the knobs not named here take (`easy` or `realistic`).
    pub preset: String,
    /// Probability of missing an object in one frame.
    ///
    /// Realistic 0.1. SAM 3 reaches cgF1 54.1 on SA-Co/Gold against 72.8 for humans (SAM 3's
    /// evaluation overview, facebookresearch/sam3 documentation): far from perfect on
    /// open-vocabulary concepts with hard negatives. The common indoor categories prompted here
    /// are its easy end, so the per-frame miss of a clearly visible object is set to 10%, an
    /// assumption, twice the `easy` 5%; small objects miss more ([`Self::small_object_pixels`]).
    pub miss_rate: f64,
    /// Objects whose visible area is below this many pixels are missed more: the miss
    /// probability rises linearly from `miss_rate` at this area to 1 at zero area. Visible area
    /// is what occlusion and distance leave, so this is also the occlusion model (occlusion is
    /// not simulated separately; the frames have no motion blur to simulate). Realistic 1500 px
    /// (0.5% of a 640x480 frame, a 39-pixel square): no size-binned recall of SAM 3 was found;
    /// detectors' small-object recall (COCO's "small" is below 32² px) falls off about there.
    /// 0 disables it (`easy`).
    pub small_object_pixels: f64,
    /// Whether a prompt finds objects by what its words mean (near-synonyms, qualified labels,
    /// broader words such as `lamp`: [`crate::vocabulary::names_object`]), as the
    /// open-vocabulary SAM 3 does, rather than only by the scene's label and listed synonyms.
    /// Realistic: on (the simulated VLM then says such words). `easy`: off.
    pub open_vocabulary: bool,
    /// Probability that a boundary pixel is dropped.
    pub boundary_noise: f64,
    /// Seed of every draw (misses and boundary noise), mixed per frame.
    pub seed: u64,
}

impl Default for SimSegmentConfig {
    fn default() -> Self {
        SimSegmentConfig {
            ground_truth: PathBuf::new(),
            miss_rate: 0.05,
            boundary_noise: 0.3,
            preset: crate::easy(),
            small_object_pixels: 0.0,
            open_vocabulary: false,
            seed: 5,
        }
    }
}

impl crate::Presets for SimSegmentConfig {
    fn realistic() -> Self {
        SimSegmentConfig {
            preset: "realistic".into(),
            miss_rate: 0.1,
            small_object_pixels: 1500.0,
            open_vocabulary: true,
            ..SimSegmentConfig::default()
        }
    }
}

impl Knobs for SimSegmentConfig {
    fn check(&self) -> Result<(), FieldError> {
        require_ground_truth(&self.ground_truth)?;
        crate::check_preset(&self.preset)?;
        ras_backends::registry::non_negative("small_object_pixels", self.small_object_pixels)?;
        unit("miss_rate", self.miss_rate)?;
        unit("boundary_noise", self.boundary_noise)
    }
}

pub(crate) fn register(reg: &mut BackendRegistry) {
    reg.register(
        Entry::new::<crate::WithPreset<SimSegmentConfig>, _>(
            Role::Segment,
            crate::NAME,
            "simulated SAM3: ground-truth instance masks of a C3DR-Synth scene, with misses and boundary noise",
            &["ground_truth"],
            |c| Ok(Built::Segment(Arc::new(SimSegmenter { cfg: c.0 }))),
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

/// The simulated segmenter: ground-truth instance masks for the prompted concepts, with
/// boundary noise.
pub struct SimSegmenter {
    /// Its knobs.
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
                            || (cfg.open_vocabulary
                                && std::iter::once(&c.label).chain(&c.synonyms).any(|n| {
                                    crate::vocabulary::names_object(n, &o.label, &o.synonyms)
                                }))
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
        // One pass over the frame: pixel count and bounds of every id, so each object's mask
        // and boundary noise touch only its own box (a full-frame pass per object per frame was
        // most of tracking's time on hard scenes). The noise visits pixels in the same order as
        // a full-frame scan, so the random stream, and every mask, are unchanged.
        let mut boxes: HashMap<u32, (usize, [u32; 4])> = HashMap::new();
        for y in 0..h {
            for x in 0..w {
                let id = ids[(y * w + x) as usize];
                let e = boxes.entry(id).or_insert((0, [x, y, x, y]));
                e.0 += 1;
                e.1 = [e.1[0].min(x), e.1[1].min(y), e.1[2].max(x), e.1[3].max(y)];
            }
        }
        let mut dets = Vec::new();
        for (label, gt_ids) in &prompt_hits {
            for &gid in gt_ids {
                let (area, b) = boxes.get(&gid).copied().unwrap_or((0, [0, 0, 0, 0]));
                let miss = miss_probability(cfg, area as f64);
                if rng.random::<f64>() < miss || area == 0 {
                    continue;
                }
                let mut m = Mask {
                    width: w,
                    height: h,
                    data: vec![0; (w * h) as usize],
                };
                for y in b[1]..=b[3] {
                    for x in b[0]..=b[2] {
                        let i = (y * w + x) as usize;
                        m.data[i] = (ids[i] == gid) as u8;
                    }
                }
                // Boundary noise: drop some pixels that touch the background (not on the
                // image border, as before).
                let orig = m.clone();
                for y in b[1].max(1)..=b[3].min(h.saturating_sub(2)) {
                    for x in b[0].max(1)..=b[2].min(w.saturating_sub(2)) {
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
                let Some(bb) = bbox_within(&m, b) else {
                    continue;
                };
                dets.push(Detection {
                    label: label.to_string(),
                    bbox: bb,
                    mask: m,
                    score: 0.9,
                });
            }
        }
        Ok(dets)
    }
}

/// `[x0, y0, x1, y1]` (x1, y1 exclusive) of the mask's pixels, all of which lie in the inclusive
/// box `b`; `None` if it has none.
fn bbox_within(m: &Mask, b: [u32; 4]) -> Option<[f32; 4]> {
    let (mut x0, mut y0, mut x1, mut y1) = (u32::MAX, u32::MAX, 0, 0);
    for y in b[1]..=b[3] {
        for x in b[0]..=b[2] {
            if m.data[(y * m.width + x) as usize] != 0 {
                x0 = x0.min(x);
                y0 = y0.min(y);
                x1 = x1.max(x + 1);
                y1 = y1.max(y + 1);
            }
        }
    }
    (x1 > 0).then_some([x0 as f32, y0 as f32, x1 as f32, y1 as f32])
}

/// The probability of missing an object whose visible area is `area` pixels.
pub fn miss_probability(cfg: &SimSegmentConfig, area: f64) -> f64 {
    if cfg.small_object_pixels > 0.0 && area < cfg.small_object_pixels {
        let t = (area / cfg.small_object_pixels).clamp(0.0, 1.0);
        1.0 - t * (1.0 - cfg.miss_rate)
    } else {
        cfg.miss_rate
    }
}
