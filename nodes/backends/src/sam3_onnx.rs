//! [`Sam3Onnx`]: SAM3 text-prompted segmentation from a three-file ONNX export.
//!
//! Model folder layout: `image_encoder.onnx` (input `image` u8 `[3,1008,1008]`),
//! `language_encoder.onnx` (input `tokens` i64 `[1,32]`), `decoder.onnx`, and `tokenizer.json`
//! (CLIP BPE, see [`crate::clip_tokenizer`]). Public exports name the intermediate tensors
//! differently, so they are wired by name: every decoder input must be an output of one of the
//! encoders (e.g. `vision_features` / `backbone_fpn_*` and `text_features` / `text_mask`);
//! a decoder input found in neither is an error that lists what is available. The decoder must
//! output `boxes` (`[1,N,4]` or `[N,4]`, xyxy, normalised to [0,1] if all values are <= 1.5,
//! else pixels of the encoder input), `scores` (`[1,N]` or `[N]`; probabilities, or logits if any
//! value lies outside [0,1]) and `masks` (`[.., N, h, w]`; logits thresholded at 0, or
//! probabilities at 0.5 if all lie in [0,1]).
//!
//! The image is resized to the encoder's square input without padding (SAM3's own transform),
//! so boxes and masks map back by a plain rescale. Track association across frames lives in the
//! pipeline node, not here.

use std::path::PathBuf;

use ort::value::TensorElementType;
use ras_scene::{Image, Mask};
use serde::{Deserialize, Serialize};

use crate::clip_tokenizer::ClipTokenizer;
use crate::ort_runtime::{f32_input, i64_input, take, u8_input, OnnxModel, OutTensor};
use crate::{image_util, BackendError, Detection, Segmenter};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Sam3OnnxConfig {
    pub dir: PathBuf,
    pub ort_dylib: Option<PathBuf>,
    /// Encoder input side when the export's axes are dynamic (1008 for SAM3).
    pub image_size: u32,
    pub score_threshold: f32,
    pub threads: usize,
}

impl Default for Sam3OnnxConfig {
    fn default() -> Self {
        Sam3OnnxConfig {
            dir: "models/sam3-onnx".into(),
            ort_dylib: None,
            image_size: 1008,
            score_threshold: 0.5,
            threads: 0,
        }
    }
}

pub struct Sam3Onnx {
    cfg: Sam3OnnxConfig,
    image_encoder: OnnxModel,
    language_encoder: OnnxModel,
    decoder: OnnxModel,
    tokenizer: ClipTokenizer,
    side: u32,
    context: usize,
}

const NAME: &str = "sam3-onnx";

impl Sam3Onnx {
    pub fn new(cfg: Sam3OnnxConfig) -> Result<Self, BackendError> {
        let load = |f: &str| {
            OnnxModel::load(
                NAME,
                &cfg.dir.join(f),
                cfg.ort_dylib.as_deref(),
                cfg.threads,
            )
        };
        let image_encoder = load("image_encoder.onnx")?;
        let language_encoder = load("language_encoder.onnx")?;
        let decoder = load("decoder.onnx")?;
        let s = image_encoder.expect_input("image", TensorElementType::Uint8, 3, &[(0, 3)])?;
        if s[1] > 0 && s[2] > 0 && s[1] != s[2] {
            return Err(image_encoder.err(format!("`image` must be square, got {s:?}")));
        }
        let t = language_encoder.expect_input("tokens", TensorElementType::Int64, 2, &[(0, 1)])?;
        let context = if t[1] > 0 { t[1] as usize } else { 32 };
        for n in ["boxes", "scores", "masks"] {
            decoder.expect_output(n, TensorElementType::Float32, &[1, 2, 3, 4, 5])?;
        }
        for (name, _) in &decoder.inputs {
            if !image_encoder.has_output(name) && !language_encoder.has_output(name) {
                let avail: Vec<&str> = image_encoder
                    .outputs
                    .iter()
                    .chain(&language_encoder.outputs)
                    .map(|(n, _)| n.as_str())
                    .collect();
                return Err(decoder.err(format!("decoder input `{name}` is produced by neither encoder (their outputs: {avail:?})")));
            }
        }
        let tk_path = cfg.dir.join("tokenizer.json");
        let tokenizer = ClipTokenizer::from_file(&tk_path).map_err(|m| BackendError::Model {
            backend: NAME.into(),
            file: tk_path.clone(),
            message: m,
        })?;
        let side = if s[1] > 0 {
            s[1] as u32
        } else {
            cfg.image_size
        };
        Ok(Sam3Onnx {
            cfg,
            image_encoder,
            language_encoder,
            decoder,
            tokenizer,
            side,
            context,
        })
    }

    pub fn tokenizer(&self) -> &ClipTokenizer {
        &self.tokenizer
    }
}

fn to_input(
    m: &OnnxModel,
    name: &str,
    t: &OutTensor,
) -> Result<(String, ort::session::SessionInputValue<'static>), BackendError> {
    f32_input(m, name, t.shape.clone(), t.data.clone())
}

impl Segmenter for Sam3Onnx {
    fn name(&self) -> &str {
        NAME
    }

    fn segment(&self, image: &Image, prompts: &[String]) -> Result<Vec<Detection>, BackendError> {
        let side = self.side;
        let r = image_util::resize_rgb(&image_util::to_rgb(image), side, side);
        let n = (side * side) as usize;
        let mut chw = vec![0u8; 3 * n];
        for (i, px) in r.pixels().enumerate() {
            for c in 0..3 {
                chw[c * n + i] = px.0[c];
            }
        }
        let vis = self.image_encoder.run(vec![u8_input(
            &self.image_encoder,
            "image",
            vec![3, side as usize, side as usize],
            chw,
        )?])?;
        let mut out = Vec::new();
        for prompt in prompts {
            let ids = self.tokenizer.encode(prompt, self.context);
            let txt = self.language_encoder.run(vec![i64_input(
                &self.language_encoder,
                "tokens",
                vec![1, self.context],
                ids,
            )?])?;
            let mut inputs = Vec::new();
            for (name, _) in &self.decoder.inputs {
                let t = vis
                    .get(name)
                    .or_else(|| txt.get(name))
                    .ok_or_else(|| self.decoder.err(format!("missing `{name}`")))?;
                inputs.push(to_input(&self.decoder, name, t)?);
            }
            let mut d = self.decoder.run(inputs)?;
            let boxes = take(&self.decoder, &mut d, "boxes")?;
            let scores = take(&self.decoder, &mut d, "scores")?;
            let masks = take(&self.decoder, &mut d, "masks")?;
            let count = scores.data.len();
            if boxes.data.len() != count * 4 || masks.shape.len() < 2 {
                return Err(self.decoder.err(format!(
                    "inconsistent outputs: boxes {:?}, scores {:?}, masks {:?}",
                    boxes.shape, scores.shape, masks.shape
                )));
            }
            let (mh, mw) = (
                masks.shape[masks.shape.len() - 2],
                masks.shape[masks.shape.len() - 1],
            );
            if masks.data.len() != count * mh * mw {
                return Err(self
                    .decoder
                    .err(format!("masks {:?} do not hold {count} masks", masks.shape)));
            }
            let logits = scores.data.iter().any(|&s| !(0.0..=1.0).contains(&s));
            let mask_logits = masks.data.iter().any(|&s| !(0.0..=1.0).contains(&s));
            let normalised = boxes.data.iter().all(|&v| v <= 1.5);
            let (sx, sy) = if normalised {
                (image.width as f32, image.height as f32)
            } else {
                (
                    image.width as f32 / side as f32,
                    image.height as f32 / side as f32,
                )
            };
            for k in 0..count {
                let s = scores.data[k];
                let score = if logits { 1.0 / (1.0 + (-s).exp()) } else { s };
                if score < self.cfg.score_threshold {
                    continue;
                }
                let thr = if mask_logits { 0.0 } else { 0.5 };
                let small = Mask {
                    width: mw as u32,
                    height: mh as u32,
                    data: masks.data[k * mh * mw..(k + 1) * mh * mw]
                        .iter()
                        .map(|&v| (v > thr) as u8)
                        .collect(),
                };
                let mask = image_util::resize_mask(&small, image.width, image.height);
                let b = &boxes.data[k * 4..k * 4 + 4];
                out.push(Detection {
                    label: prompt.clone(),
                    mask,
                    bbox: [b[0] * sx, b[1] * sy, b[2] * sx, b[3] * sy],
                    score,
                });
            }
        }
        Ok(out)
    }
}
