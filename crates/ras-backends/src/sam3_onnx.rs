//! [`Sam3Onnx`]: SAM3 text-prompted segmentation from a three-file ONNX export of its image
//! path (image encoder, language encoder, decoder).
//!
//! WHY two layouts: SAM3's public ONNX exports come in two families, and a user should be able
//! to point `dir` at either unchanged. Both are recognised by their file names (or given
//! explicitly with `image_encoder` / `language_encoder` / `decoder`):
//!
//! | | `sam3_*` export (from the `sam3` package) | `transformers` export (`Sam3Model`) |
//! | --- | --- | --- |
//! | files | `sam3_image_encoder.onnx`, `sam3_language_encoder.onnx`, `sam3_decoder.onnx` | `vision-encoder.onnx`, `text-encoder.onnx`, `geo-encoder-mask-decoder.onnx` (or `decoder.onnx`) |
//! | image | `image` u8 `[3,H,W]` (the graph normalises) | `images` f32 `[B,3,H,W]`, `x / 127.5 - 1` |
//! | text | `tokens` i64 `[1,32]`, zero padded | `input_ids` (+ `attention_mask`) i64 `[B,32]`, padded with `<\|endoftext\|>` |
//! | decoder | `boxes` `[N,4]`, `scores` `[N]`, `masks` `[N,1,H,W]` (bool, or probabilities; the export's own score threshold already applied), plus scalar inputs `original_height` / `original_width` | `pred_boxes`, `pred_logits`, `pred_masks` (logits), `presence_logits` |
//!
//! Decoder inputs are wired by name: an encoder output of the same name, a known alias
//! (`language_mask` <- `text_attention_mask`, `language_features` <- `text_memory`,
//! `language_embeds` <- `text_embeds`), or a prompt input this backend fills for "text prompt,
//! no box" (`box_coords` / `input_boxes` zeros, `box_labels` 1 with `box_masks` true, i.e.
//! padded, `input_boxes_labels` -10, SAM3's padding label, `original_height` /
//! `original_width` the frame's size, so that SAM3 itself upsamples its mask logits to the frame
//! before thresholding, as its own processor does). Anything else is an error that lists what
//! is available.
//! Encoder outputs go to the decoder as ORT values, without a copy or a dtype change (the
//! largest FPN level of the real model is 256 x 288 x 288 floats, 85 MB).
//!
//! Boxes are xyxy. Normalised ones (every value <= 1.5) are scaled to the frame; pixel ones are
//! replaced by the mask's extent, because the `sam3_*` exporter freezes its box scaling at the
//! export-time image size. Scores are `sigmoid(pred_logits) * sigmoid(presence_logits)`, or
//! `scores` taken as probabilities (as logits if any lies outside `[0, 1]`). Masks are bilinearly
//! upsampled to the frame, then thresholded at 0 (logits) or 0.5 (bool, or every value in
//! `[0, 1]`). The image is resized to the encoder's input without padding (SAM3's own transform),
//! so everything maps back by a plain rescale. Track association across frames lives in the
//! pipeline node, not here.
//!
//! The tokenizer is `tokenizer` from config, else `tokenizer.json` or
//! `bpe_simple_vocab_16e6.txt.gz` in `dir` (see [`crate::clip_tokenizer`]).

use std::path::{Path, PathBuf};

use ort::session::SessionInputValue;
use ort::value::{DynValue, TensorElementType, ValueType};
use ras_scene::{Image, Mask};
use serde::{Deserialize, Serialize};

use crate::clip_tokenizer::ClipTokenizer;
use crate::ort_runtime::{f32_input, i64_input, take, u8_input, OnnxModel, OutTensor, Provider};
use crate::{image_util, BackendError, Detection, Segmenter};

/// Config of `sam3-onnx` (`backends.segment`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Sam3OnnxConfig {
    /// Folder holding the three ONNX files (and usually the tokenizer).
    pub dir: PathBuf,
    /// File names in `dir`; unset = recognise one of the public layouts (module docs).
    pub image_encoder: Option<String>,
    /// See `image_encoder`.
    pub language_encoder: Option<String>,
    /// See `image_encoder`.
    pub decoder: Option<String>,
    /// `tokenizer.json` or CLIP's merges file (relative to `dir`); unset = look in `dir`.
    pub tokenizer: Option<PathBuf>,
    /// ONNX Runtime library; see [`crate::ort_runtime`] for the fallbacks.
    pub ort_dylib: Option<PathBuf>,
    /// Encoder input side when the export's axes are dynamic (1008 for SAM3).
    pub image_size: u32,
    /// Detections scoring below this are dropped (0..1).
    pub score_threshold: f32,
    /// ORT intra-op threads (0 = ORT default).
    pub threads: usize,
    /// Execution providers, tried in order (`cpu`, `cuda`, `cuda:N`, `tensorrt`); unset:
    /// env `RAS_ORT_PROVIDERS`, else `cpu` (see [`crate::ort_runtime`]).
    pub providers: Vec<Provider>,
}

impl Default for Sam3OnnxConfig {
    fn default() -> Self {
        Sam3OnnxConfig {
            dir: "models/sam3-onnx".into(),
            image_encoder: None,
            language_encoder: None,
            decoder: None,
            tokenizer: None,
            ort_dylib: None,
            image_size: 1008,
            score_threshold: 0.5,
            threads: 0,
            providers: Vec::new(),
        }
    }
}

const NAME: &str = "sam3-onnx";

/// The public layouts, by file name: (label, image encoder, language encoder, decoders).
const LAYOUTS: [(&str, &str, &str, &[&str]); 2] = [
    (
        "sam3_* export",
        "sam3_image_encoder.onnx",
        "sam3_language_encoder.onnx",
        &["sam3_decoder.onnx"],
    ),
    (
        "transformers export",
        "vision-encoder.onnx",
        "text-encoder.onnx",
        &["geo-encoder-mask-decoder.onnx", "decoder.onnx"],
    ),
];

const TOKENIZERS: [&str; 2] = ["tokenizer.json", "bpe_simple_vocab_16e6.txt.gz"];

/// Decoder inputs that one of the language encoders produces under another name.
const ALIASES: [(&str, &str); 3] = [
    ("language_mask", "text_attention_mask"),
    ("language_features", "text_memory"),
    ("language_embeds", "text_embeds"),
];

#[derive(Clone, Copy, Debug, PartialEq)]
enum ImageInput {
    /// `[3,H,W]` u8, normalised inside the graph.
    U8Chw,
    /// `[1,3,H,W]` f32 in [-1,1].
    F32Nchw,
}

#[derive(Clone, Debug)]
enum TextInput {
    /// `tokens`: zero padded.
    Tokens,
    /// `input_ids` padded with `<|endoftext|>`, plus `attention_mask` if the export has it.
    InputIds { attention_mask: bool },
}

#[derive(Clone, Debug)]
enum Source {
    Vision(String),
    Text(String),
    /// Filled by this backend: element type, shape, value.
    Prompt(TensorElementType, Vec<usize>, f64),
    /// The frame's height (`true`) or width (`false`): element type, shape.
    FrameSize(TensorElementType, Vec<usize>, bool),
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Outputs {
    /// `boxes`, `scores`, `masks`.
    Plain,
    /// `pred_boxes`, `pred_logits`, `pred_masks` and optionally `presence_logits`.
    Pred { presence: bool },
}

/// SAM3 on a three-file ONNX export (layouts and decoding in the module docs).
pub struct Sam3Onnx {
    cfg: Sam3OnnxConfig,
    image_encoder: OnnxModel,
    language_encoder: OnnxModel,
    decoder: OnnxModel,
    tokenizer: ClipTokenizer,
    image_input: (String, ImageInput),
    text_input: TextInput,
    wiring: Vec<(String, Source)>,
    outputs: Outputs,
    /// Encoder input size (height, width).
    size: (u32, u32),
    context: usize,
}

/// The three model files: explicit names from config, else the first complete public layout.
fn model_files(cfg: &Sam3OnnxConfig) -> Result<[PathBuf; 3], BackendError> {
    let d = &cfg.dir;
    if let (Some(i), Some(l), Some(dec)) = (&cfg.image_encoder, &cfg.language_encoder, &cfg.decoder)
    {
        return Ok([d.join(i), d.join(l), d.join(dec)]);
    }
    for (_, i, l, decs) in LAYOUTS {
        let pick = |explicit: &Option<String>, default: &str| {
            d.join(explicit.as_deref().unwrap_or(default))
        };
        let (ip, lp) = (pick(&cfg.image_encoder, i), pick(&cfg.language_encoder, l));
        let dp = match &cfg.decoder {
            Some(x) => Some(d.join(x)),
            None => decs.iter().map(|x| d.join(x)).find(|p| p.is_file()),
        };
        if let Some(dp) = dp {
            if ip.is_file() && lp.is_file() && dp.is_file() {
                return Ok([ip, lp, dp]);
            }
        }
    }
    let expected: Vec<String> = LAYOUTS
        .iter()
        .map(|(label, i, l, decs)| format!("{label}: {i}, {l}, {}", decs.join(" or ")))
        .collect();
    let found: Vec<String> = std::fs::read_dir(d)
        .map(|rd| {
            rd.filter_map(|e| e.ok())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.ends_with(".onnx"))
                .collect()
        })
        .unwrap_or_default();
    Err(BackendError::Model {
        backend: NAME.into(),
        file: d.clone(),
        message: format!(
            "no SAM3 export found (model file does not exist). Expected one of [{}], or set \
             `image_encoder`, `language_encoder` and `decoder`; the folder has ONNX files {found:?}",
            expected.join("; ")
        ),
    })
}

fn tokenizer_path(cfg: &Sam3OnnxConfig) -> PathBuf {
    if let Some(t) = &cfg.tokenizer {
        return if t.is_absolute() {
            t.clone()
        } else {
            cfg.dir.join(t)
        };
    }
    TOKENIZERS
        .iter()
        .map(|t| cfg.dir.join(t))
        .find(|p| p.is_file())
        .unwrap_or_else(|| cfg.dir.join(TOKENIZERS[0]))
}

fn shape_of(vt: &ValueType) -> Vec<i64> {
    vt.tensor_shape().map(|s| s.to_vec()).unwrap_or_default()
}

impl Sam3Onnx {
    /// Finds the three files (or takes the configured names), loads them, wires the decoder's inputs by name and loads the tokenizer.
    pub fn new(cfg: Sam3OnnxConfig) -> Result<Self, BackendError> {
        let [ip, lp, dp] = model_files(&cfg)?;
        let load = |f: &Path| {
            OnnxModel::load(
                NAME,
                f,
                cfg.ort_dylib.as_deref(),
                cfg.threads,
                &cfg.providers,
            )
        };
        let image_encoder = load(&ip)?;
        let language_encoder = load(&lp)?;
        let decoder = load(&dp)?;

        // Image encoder: one image input, u8 CHW or f32 NCHW.
        let (iname, ivt) = match image_encoder.inputs.as_slice() {
            [one] => one.clone(),
            other => {
                return Err(image_encoder.err(format!(
                    "expected exactly one image input, found {}",
                    other.len()
                )))
            }
        };
        let (kind, s) = match (ivt.tensor_type(), shape_of(&ivt).len()) {
            (Some(TensorElementType::Uint8), 3) => (
                ImageInput::U8Chw,
                image_encoder.expect_input(&iname, TensorElementType::Uint8, 3, &[(0, 3)])?,
            ),
            (Some(TensorElementType::Float32), 4) => (
                ImageInput::F32Nchw,
                image_encoder.expect_input(&iname, TensorElementType::Float32, 4, &[(1, 3)])?,
            ),
            _ => {
                return Err(image_encoder.err(format!(
                    "image input `{iname}` is {ivt}; expected u8 [3,H,W] or f32 [B,3,H,W]"
                )))
            }
        };
        let (hd, wd) = (s[s.len() - 2], s[s.len() - 1]);
        let side = |d: i64| if d > 0 { d as u32 } else { cfg.image_size };
        let size = (side(hd), side(wd));

        // Language encoder.
        let (text_input, t) = if language_encoder.has_input("tokens") {
            let t =
                language_encoder.expect_input("tokens", TensorElementType::Int64, 2, &[(0, 1)])?;
            (TextInput::Tokens, t)
        } else if language_encoder.has_input("input_ids") {
            let t = language_encoder.expect_input(
                "input_ids",
                TensorElementType::Int64,
                2,
                &[(0, 1)],
            )?;
            let attention_mask = language_encoder.has_input("attention_mask");
            if attention_mask {
                language_encoder.expect_input(
                    "attention_mask",
                    TensorElementType::Int64,
                    2,
                    &[(0, 1)],
                )?;
            }
            (TextInput::InputIds { attention_mask }, t)
        } else {
            return Err(language_encoder.err(format!(
                "expected an input `tokens` or `input_ids`; the model has inputs {:?}",
                language_encoder
                    .inputs
                    .iter()
                    .map(|(n, _)| n)
                    .collect::<Vec<_>>()
            )));
        };
        let context = if t[1] > 0 { t[1] as usize } else { 32 };

        // Decoder outputs.
        let outputs = if decoder.has_output("pred_logits") {
            for n in ["pred_boxes", "pred_logits"] {
                decoder.expect_output(n, TensorElementType::Float32, &[1, 2, 3, 4, 5])?;
            }
            decoder.expect_output("pred_masks", TensorElementType::Float32, &[3, 4, 5])?;
            Outputs::Pred {
                presence: decoder.has_output("presence_logits"),
            }
        } else {
            for n in ["boxes", "scores"] {
                decoder.expect_output(n, TensorElementType::Float32, &[1, 2, 3, 4, 5])?;
            }
            decoder.expect_output_of(
                "masks",
                &[TensorElementType::Float32, TensorElementType::Bool],
                &[2, 3, 4, 5],
            )?;
            Outputs::Plain
        };

        // Decoder inputs.
        let mut wiring = Vec::new();
        for (name, vt) in &decoder.inputs {
            let alias = ALIASES
                .iter()
                .find(|(a, _)| a == name)
                .map(|(_, b)| *b)
                .filter(|b| language_encoder.has_output(b));
            let src = if image_encoder.has_output(name) {
                Source::Vision(name.clone())
            } else if language_encoder.has_output(name) {
                Source::Text(name.clone())
            } else if let Some(b) = alias {
                Source::Text(b.to_string())
            } else if let Some(p) = prompt_input(name, vt) {
                p
            } else {
                let avail: Vec<&str> = image_encoder
                    .outputs
                    .iter()
                    .chain(&language_encoder.outputs)
                    .map(|(n, _)| n.as_str())
                    .collect();
                return Err(decoder.err(format!(
                    "decoder input `{name}` ({vt}) is produced by neither encoder and is not a \
                     known prompt input (encoder outputs: {avail:?}; prompt inputs: box_coords, \
                     box_labels, box_masks, input_boxes, input_boxes_labels, original_height, \
                     original_width)"
                )));
            };
            wiring.push((name.clone(), src));
        }

        let tk_path = tokenizer_path(&cfg);
        let tokenizer = ClipTokenizer::from_path(&tk_path).map_err(|m| BackendError::Model {
            backend: NAME.into(),
            file: tk_path.clone(),
            message: format!(
                "{m} (looked for `tokenizer` in config, then {} in {})",
                TOKENIZERS.join(" or "),
                cfg.dir.display()
            ),
        })?;
        Ok(Sam3Onnx {
            cfg,
            image_encoder,
            language_encoder,
            decoder,
            tokenizer,
            image_input: (iname, kind),
            text_input,
            wiring,
            outputs,
            size,
            context,
        })
    }

    /// The tokenizer the language encoder is fed by.
    pub fn tokenizer(&self) -> &ClipTokenizer {
        &self.tokenizer
    }

    /// What was loaded, for `ras models check`.
    pub fn summary(&self) -> String {
        let f = |m: &OnnxModel| {
            m.file
                .file_name()
                .unwrap_or_default()
                .to_string_lossy()
                .into_owned()
        };
        let outs = match self.outputs {
            Outputs::Plain => "boxes/scores/masks",
            Outputs::Pred { .. } => "pred_boxes/pred_logits/pred_masks",
        };
        format!(
            "{} + {} + {} ({outs}), input {}x{}, {} text tokens, on {}",
            f(&self.image_encoder),
            f(&self.language_encoder),
            f(&self.decoder),
            self.size.1,
            self.size.0,
            self.context,
            self.image_encoder.provider
        )
    }

    fn encode_image(&self, image: &Image) -> Result<Vec<(String, DynValue)>, BackendError> {
        let (h, w) = self.size;
        let (name, kind) = &self.image_input;
        let input = match kind {
            ImageInput::U8Chw => {
                let r = image_util::resize_rgb(&image_util::to_rgb(image), w, h);
                let n = (w * h) as usize;
                let mut chw = vec![0u8; 3 * n];
                for (i, px) in r.pixels().enumerate() {
                    for c in 0..3 {
                        chw[c * n + i] = px.0[c];
                    }
                }
                u8_input(
                    &self.image_encoder,
                    name,
                    vec![3, h as usize, w as usize],
                    chw,
                )?
            }
            ImageInput::F32Nchw => {
                let mut chw = vec![0f32; 3 * (w * h) as usize];
                image_util::write_chw(image, w, h, &mut chw, |v| v as f32 / 127.5 - 1.0);
                f32_input(
                    &self.image_encoder,
                    name,
                    vec![1, 3, h as usize, w as usize],
                    chw,
                )?
            }
        };
        self.image_encoder.run_values(vec![input])
    }

    fn encode_text(&self, prompt: &str) -> Result<Vec<(String, DynValue)>, BackendError> {
        let m = &self.language_encoder;
        let c = self.context;
        let inputs = match self.text_input {
            TextInput::Tokens => {
                vec![i64_input(
                    m,
                    "tokens",
                    vec![1, c],
                    self.tokenizer.encode(prompt, c),
                )?]
            }
            TextInput::InputIds { attention_mask } => {
                let ids = self
                    .tokenizer
                    .encode_padded(prompt, c, self.tokenizer.eot());
                let mut v = vec![i64_input(m, "input_ids", vec![1, c], ids)?];
                if attention_mask {
                    let real = self.tokenizer.real_len(prompt, c);
                    let mask = (0..c).map(|i| (i < real) as i64).collect();
                    v.push(i64_input(m, "attention_mask", vec![1, c], mask)?);
                }
                v
            }
        };
        m.run_values(inputs)
    }
}

/// The value this backend gives a decoder prompt input for "text prompt, no box", shaped by
/// the input's declared rank.
fn prompt_input(name: &str, vt: &ValueType) -> Option<Source> {
    let ty = vt.tensor_type()?;
    let declared = shape_of(vt);
    let rank = declared.len();
    // Static axes keep their size (an exporter with a fixed box slot count, e.g. 16, gets 16
    // padded boxes); dynamic ones get 1 (one padded box), the coordinate axis 4.
    let shape: Vec<usize> = declared
        .iter()
        .enumerate()
        .map(|(i, &d)| {
            if d > 0 {
                d as usize
            } else if i == rank - 1 && rank == 3 {
                4
            } else {
                1
            }
        })
        .collect();
    let value = match name {
        "box_coords" | "input_boxes" if rank == 3 => 0.0,
        "box_labels" if rank == 2 => 1.0,
        "input_boxes_labels" if rank == 2 => -10.0,
        "box_masks" if rank == 2 => 1.0,
        "original_height" | "original_width" if rank <= 1 => {
            return Some(Source::FrameSize(ty, shape, name == "original_height"));
        }
        _ => return None,
    };
    Some(Source::Prompt(ty, shape, value))
}

fn prompt_value(
    m: &OnnxModel,
    name: &str,
    ty: TensorElementType,
    shape: &[usize],
    v: f64,
) -> Result<SessionInputValue<'static>, BackendError> {
    let n: usize = shape.iter().product();
    let shape = shape.to_vec();
    let e = |e: ort::Error| m.err(format!("input `{name}`: {e}"));
    let value: DynValue = match ty {
        TensorElementType::Float32 => ort::value::Tensor::from_array((shape, vec![v as f32; n]))
            .map_err(e)?
            .into_dyn(),
        TensorElementType::Int64 => ort::value::Tensor::from_array((shape, vec![v as i64; n]))
            .map_err(e)?
            .into_dyn(),
        TensorElementType::Int32 => ort::value::Tensor::from_array((shape, vec![v as i32; n]))
            .map_err(e)?
            .into_dyn(),
        TensorElementType::Bool => ort::value::Tensor::from_array((shape, vec![v != 0.0; n]))
            .map_err(e)?
            .into_dyn(),
        other => {
            return Err(m.err(format!(
                "prompt input `{name}` has element type {other}; expected f32, i64, i32 or bool"
            )))
        }
    };
    Ok(value.into())
}

fn find<'a>(values: &'a [(String, DynValue)], name: &str) -> Option<&'a DynValue> {
    values.iter().find(|(n, _)| n == name).map(|(_, v)| v)
}

fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

impl Segmenter for Sam3Onnx {
    fn name(&self) -> &str {
        NAME
    }

    fn segment(&self, image: &Image, prompts: &[String]) -> Result<Vec<Detection>, BackendError> {
        let (eh, ew) = self.size;
        let vis = self.encode_image(image)?;
        let mut out = Vec::new();
        for prompt in prompts {
            let txt = self.encode_text(prompt)?;
            let mut inputs: Vec<(String, SessionInputValue<'_>)> = Vec::new();
            for (name, src) in &self.wiring {
                let v = match src {
                    Source::Vision(n) => find(&vis, n).map(|v| v.view().into()),
                    Source::Text(n) => find(&txt, n).map(|v| v.view().into()),
                    Source::Prompt(ty, shape, v) => {
                        Some(prompt_value(&self.decoder, name, *ty, shape, *v)?)
                    }
                    Source::FrameSize(ty, shape, height) => {
                        let v = if *height { image.height } else { image.width };
                        Some(prompt_value(&self.decoder, name, *ty, shape, v as f64)?)
                    }
                };
                let v = v.ok_or_else(|| {
                    self.decoder
                        .err(format!("encoders produced no value for `{name}`"))
                })?;
                inputs.push((name.clone(), v));
            }
            let mut d = self.decoder.run(inputs)?;
            let (boxes, scores, masks): (OutTensor, Vec<f32>, OutTensor) = match self.outputs {
                Outputs::Plain => {
                    let boxes = take(&self.decoder, &mut d, "boxes")?;
                    let scores = take(&self.decoder, &mut d, "scores")?;
                    let masks = take(&self.decoder, &mut d, "masks")?;
                    let logits = scores.data.iter().any(|&s| !(0.0..=1.0).contains(&s));
                    let p = scores
                        .data
                        .iter()
                        .map(|&s| if logits { sigmoid(s) } else { s })
                        .collect();
                    (boxes, p, masks)
                }
                Outputs::Pred { presence } => {
                    let boxes = take(&self.decoder, &mut d, "pred_boxes")?;
                    let logits = take(&self.decoder, &mut d, "pred_logits")?;
                    let masks = take(&self.decoder, &mut d, "pred_masks")?;
                    let pres =
                        if presence {
                            let p = take(&self.decoder, &mut d, "presence_logits")?;
                            sigmoid(*p.data.first().ok_or_else(|| {
                                self.decoder.err("`presence_logits` is empty".into())
                            })?)
                        } else {
                            1.0
                        };
                    let p = logits.data.iter().map(|&l| sigmoid(l) * pres).collect();
                    (boxes, p, masks)
                }
            };
            detections(
                &self.decoder,
                prompt,
                image,
                (eh, ew),
                &boxes,
                &scores,
                &masks,
                self.cfg.score_threshold,
                &mut out,
            )?;
        }
        Ok(out)
    }
}

/// The tight xyxy box (pixel edges) of a mask's set pixels, if any.
fn mask_extent(m: &Mask) -> Option<[f32; 4]> {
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
    (x0 != u32::MAX).then_some([x0 as f32, y0 as f32, x1 as f32, y1 as f32])
}

/// Turns decoded boxes / probabilities / masks into [`Detection`]s in frame pixels.
#[allow(clippy::too_many_arguments)]
fn detections(
    m: &OnnxModel,
    prompt: &str,
    image: &Image,
    (eh, ew): (u32, u32),
    boxes: &OutTensor,
    scores: &[f32],
    masks: &OutTensor,
    threshold: f32,
    out: &mut Vec<Detection>,
) -> Result<(), BackendError> {
    let count = scores.len();
    if boxes.data.len() != count * 4 || masks.shape.len() < 2 {
        return Err(m.err(format!(
            "inconsistent outputs: boxes {:?}, {count} scores, masks {:?}",
            boxes.shape, masks.shape
        )));
    }
    let (mh, mw) = (
        masks.shape[masks.shape.len() - 2],
        masks.shape[masks.shape.len() - 1],
    );
    if masks.data.len() != count * mh * mw {
        return Err(m.err(format!("masks {:?} do not hold {count} masks", masks.shape)));
    }
    let mask_logits = masks.data.iter().any(|&s| !(0.0..=1.0).contains(&s));
    let thr = if mask_logits { 0.0 } else { 0.5 };
    // Pixel boxes are not trusted for their frame: the `sam3_*` exporter traces the box scaling
    // with the export-time image size baked in as a constant (measured: the boxes do not change
    // when `original_height` / `original_width` do), so they are replaced by the mask's extent.
    let normalised = boxes.data.iter().all(|&v| v <= 1.5);
    let (sx, sy) = if normalised {
        (image.width as f32, image.height as f32)
    } else {
        (
            image.width as f32 / ew as f32,
            image.height as f32 / eh as f32,
        )
    };
    for (k, &score) in scores.iter().enumerate() {
        if score < threshold {
            continue;
        }
        // Values are upsampled before thresholding, as SAM3's own post-processing does with its
        // low-resolution logits (thresholding first would make stair-stepped edges).
        let up = image_util::resize_f32(
            &masks.data[k * mh * mw..(k + 1) * mh * mw],
            mw as u32,
            mh as u32,
            image.width,
            image.height,
        );
        let mask = Mask {
            width: image.width,
            height: image.height,
            data: up.data.iter().map(|&v| (v > thr) as u8).collect(),
        };
        let b = &boxes.data[k * 4..k * 4 + 4];
        let clamp = |v: f32, hi: f32| v.clamp(0.0, hi);
        let bbox = match (normalised, mask_extent(&mask)) {
            (false, Some(e)) => e,
            _ => [
                clamp(b[0] * sx, image.width as f32),
                clamp(b[1] * sy, image.height as f32),
                clamp(b[2] * sx, image.width as f32),
                clamp(b[3] * sy, image.height as f32),
            ],
        };
        out.push(Detection {
            label: prompt.to_string(),
            mask,
            bbox,
            score,
        });
    }
    Ok(())
}
