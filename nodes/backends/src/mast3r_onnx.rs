//! [`Mast3rOnnx`]: dense-descriptor matching (MASt3R) through ONNX Runtime.
//!
//! Contract: inputs `img1`, `img2` f32 (or f16) `[1,3,H,W]`, RGB normalised to [-1, 1]
//! (`x / 127.5 - 1`, MASt3R's ImgNorm with mean = std = 0.5); outputs `desc1`, `desc2`
//! `[1,H,W,D]`. The community exporter's layout is accepted unchanged too: its descriptor
//! outputs are `desc_1`, `desc_2` (beside `pts3d_*`, `conf_*`, unused here), and its extra
//! inputs `true_shape1`, `true_shape2` (i64 `[1,2]`) get `[H, W]`. Both images are
//! resized to `input_width` x (aspect-preserving height, a multiple of 16, MASt3R's patch size)
//! computed from image `a`; static export sizes override that. Matching follows MASt3R's
//! `fast_reciprocal_NNs` in spirit: L2-normalised descriptors sampled on a stride-8 grid, kept
//! when each is the other's nearest neighbour (cosine), then matches within 3 px of either image
//! border (in original pixels) are dropped, because descriptors there see padding.

use std::path::PathBuf;

use ort::value::TensorElementType;
use ras_scene::{Image, Mask};
use serde::{Deserialize, Serialize};

use crate::ort_runtime::{f32_input, i64_input, take, OnnxModel};
use crate::{image_util, BackendError, Matcher, PixelMatch};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Mast3rOnnxConfig {
    pub model: PathBuf,
    pub ort_dylib: Option<PathBuf>,
    /// Model input width (512 for MASt3R; tests use small sizes).
    pub input_width: u32,
    /// Grid stride in model pixels.
    pub stride: u32,
    /// Matches closer than this to a border (original pixels) are dropped.
    pub border_px: f32,
    pub threads: usize,
}

impl Default for Mast3rOnnxConfig {
    fn default() -> Self {
        Mast3rOnnxConfig {
            model: "models/mast3r.onnx".into(),
            ort_dylib: None,
            input_width: 512,
            stride: 8,
            border_px: 3.0,
            threads: 0,
        }
    }
}

pub struct Mast3rOnnx {
    cfg: Mast3rOnnxConfig,
    model: OnnxModel,
    static_hw: (Option<u32>, Option<u32>),
    /// Descriptor output names: `desc1`/`desc2` or `desc_1`/`desc_2`.
    desc: [&'static str; 2],
    true_shape: bool,
}

const NAME: &str = "mast3r-onnx";

impl Mast3rOnnx {
    pub fn new(cfg: Mast3rOnnxConfig) -> Result<Self, BackendError> {
        let model = OnnxModel::load(NAME, &cfg.model, cfg.ort_dylib.as_deref(), cfg.threads)?;
        let s = model.expect_input("img1", TensorElementType::Float32, 4, &[(0, 1), (1, 3)])?;
        model.expect_input("img2", TensorElementType::Float32, 4, &[(0, 1), (1, 3)])?;
        let desc = if model.has_output("desc_1") && !model.has_output("desc1") {
            ["desc_1", "desc_2"]
        } else {
            ["desc1", "desc2"]
        };
        for n in desc {
            model.expect_output(n, TensorElementType::Float32, &[4])?;
        }
        let true_shape = model.has_input("true_shape1");
        if true_shape {
            for n in ["true_shape1", "true_shape2"] {
                model.expect_input(n, TensorElementType::Int64, 2, &[(0, 1), (1, 2)])?;
            }
        }
        let extra: Vec<&str> = model
            .inputs
            .iter()
            .map(|(n, _)| n.as_str())
            .filter(|n| !["img1", "img2", "true_shape1", "true_shape2"].contains(n))
            .collect();
        if !extra.is_empty() {
            return Err(model.err(format!(
                "unexpected inputs {extra:?}; expected img1, img2 and optionally true_shape1, true_shape2"
            )));
        }
        let dim = |d: i64| (d > 0).then_some(d as u32);
        Ok(Mast3rOnnx {
            static_hw: (dim(s[2]), dim(s[3])),
            cfg,
            model,
            desc,
            true_shape,
        })
    }

    /// What was loaded, for `ras models check`.
    pub fn summary(&self) -> String {
        format!(
            "{}: {}, descriptors {}/{}{}",
            self.model
                .file
                .file_name()
                .unwrap_or_default()
                .to_string_lossy(),
            self.model.describe_input("img1"),
            self.desc[0],
            self.desc[1],
            if self.true_shape {
                ", true_shape inputs"
            } else {
                ""
            }
        )
    }

    pub fn input_size(&self, w: u32, h: u32) -> (u32, u32) {
        let iw = self.static_hw.1.unwrap_or(self.cfg.input_width);
        let ih = self.static_hw.0.unwrap_or_else(|| {
            (((h as f64 * iw as f64 / w as f64 / 16.0).round() as u32).max(1)) * 16
        });
        (iw, ih)
    }

    fn tensor(img: &Image, iw: u32, ih: u32) -> Vec<f32> {
        let mut out = vec![0f32; 3 * (iw * ih) as usize];
        image_util::write_chw(img, iw, ih, &mut out, |x| x as f32 / 127.5 - 1.0);
        out
    }
}

/// Grid samples: (model x, model y, normalised descriptor).
fn grid(
    desc: &[f32],
    iw: usize,
    ih: usize,
    d: usize,
    stride: usize,
    keep: impl Fn(usize, usize) -> bool,
) -> Vec<(usize, usize, Vec<f32>)> {
    let mut out = Vec::new();
    let off = stride / 2;
    for y in (off..ih).step_by(stride) {
        for x in (off..iw).step_by(stride) {
            if !keep(x, y) {
                continue;
            }
            let v = &desc[(y * iw + x) * d..(y * iw + x + 1) * d];
            let n = v.iter().map(|a| a * a).sum::<f32>().sqrt().max(1e-12);
            out.push((x, y, v.iter().map(|a| a / n).collect()));
        }
    }
    out
}

fn best(q: &[f32], set: &[(usize, usize, Vec<f32>)]) -> Option<(usize, f32)> {
    set.iter()
        .enumerate()
        .map(|(i, s)| (i, q.iter().zip(&s.2).map(|(a, b)| a * b).sum::<f32>()))
        .max_by(|a, b| a.1.total_cmp(&b.1))
}

impl Matcher for Mast3rOnnx {
    fn name(&self) -> &str {
        NAME
    }

    fn match_pair(
        &self,
        a: &Image,
        b: &Image,
        mask_b: Option<&Mask>,
    ) -> Result<Vec<PixelMatch>, BackendError> {
        let (iw, ih) = self.input_size(a.width, a.height);
        let (iwu, ihu) = (iw as usize, ih as usize);
        let m = &self.model;
        let mut inputs = vec![
            f32_input(m, "img1", vec![1, 3, ihu, iwu], Self::tensor(a, iw, ih))?,
            f32_input(m, "img2", vec![1, 3, ihu, iwu], Self::tensor(b, iw, ih))?,
        ];
        if self.true_shape {
            for n in ["true_shape1", "true_shape2"] {
                inputs.push(i64_input(m, n, vec![1, 2], vec![ih as i64, iw as i64])?);
            }
        }
        let mut outs = m.run(inputs)?;
        let [n1, n2] = self.desc;
        let d1 = take(m, &mut outs, n1)?;
        let d2 = take(m, &mut outs, n2)?;
        for (t, n) in [(&d1, n1), (&d2, n2)] {
            if t.shape.len() != 4 || t.shape[..3] != [1, ihu, iwu] || t.shape[3] != d1.shape[3] {
                return Err(m.err(format!(
                    "output `{n}` has shape {:?}; expected [1,{ihu},{iwu},D]",
                    t.shape
                )));
            }
        }
        let d = d1.shape[3];
        let mb = mask_b.map(|mk| image_util::resize_mask(mk, iw, ih));
        let stride = self.cfg.stride.max(1) as usize;
        let ga = grid(&d1.data, iwu, ihu, d, stride, |_, _| true);
        let gb = grid(&d2.data, iwu, ihu, d, stride, |x, y| {
            mb.as_ref().is_none_or(|mk| mk.get(x as u32, y as u32))
        });
        let (sax, say) = (a.width as f32 / iw as f32, a.height as f32 / ih as f32);
        let (sbx, sby) = (b.width as f32 / iw as f32, b.height as f32 / ih as f32);
        let bp = self.cfg.border_px;
        let inside = |x: f32, y: f32, w: u32, h: u32| {
            x >= bp && y >= bp && x <= w as f32 - bp && y <= h as f32 - bp
        };
        let mut out = Vec::new();
        for (ia, (xa, ya, da)) in ga.iter().enumerate() {
            let Some((ib, score)) = best(da, &gb) else {
                break;
            };
            if best(&gb[ib].2, &ga).map(|r| r.0) != Some(ia) {
                continue;
            }
            let pa = [(*xa as f32 + 0.5) * sax, (*ya as f32 + 0.5) * say];
            let pb = [(gb[ib].0 as f32 + 0.5) * sbx, (gb[ib].1 as f32 + 0.5) * sby];
            if inside(pa[0], pa[1], a.width, a.height) && inside(pb[0], pb[1], b.width, b.height) {
                out.push(PixelMatch {
                    a: pa,
                    b: pb,
                    score,
                });
            }
        }
        Ok(out)
    }
}
