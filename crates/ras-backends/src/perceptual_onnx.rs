//! Learned image-quality metrics through ONNX Runtime: [`LpipsOnnx`] (full-reference perceptual
//! distance, lower is better) and [`MusiqOnnx`] (no-reference quality score, higher is better).
//!
//! Both need network weights that cannot be downloaded here, so the evaluation runs them only
//! when the user points config at exported files, and otherwise reports them as unavailable.
//!
//! Contracts (what an export must look like; `scripts/make_onnx_fixtures.py` writes tiny models
//! with the same signatures for the tests):
//!
//! - **LPIPS** (`lpips-onnx`): inputs `in0`, `in1` f32 `[N,3,H,W]`, RGB scaled to [-1, 1]
//!   (`x / 127.5 - 1`, the `lpips` package's convention with `normalize=False`); output
//!   `distance` f32 `[N,1,1,1]` or `[N]`. Export the `lpips.LPIPS(net="alex")` module with
//!   `torch.onnx.export(m, (x0, x1), "lpips.onnx", input_names=["in0", "in1"],
//!   output_names=["distance"], dynamic_axes={"in0": {0: "n", 2: "h", 3: "w"}, ...})`.
//! - **MUSIQ** (`musiq-onnx`): input `image` f32 `[N,3,H,W]`, RGB in [0, 1]; output `score` f32
//!   `[N]` or `[N,1]` on the model's native scale (0–100 for the KonIQ checkpoint the paper
//!   reports). MUSIQ's multi-scale patch extraction must be inside the export (wrap the
//!   metric so that `forward` takes the whole image).
//!
//! Static spatial axes are honoured by resizing (bilinear); dynamic ones take the image as is.

use std::path::{Path, PathBuf};

use ort::value::TensorElementType;
use ras_scene::Image;

use crate::ort_runtime::{f32_input, take, OnnxModel};
use crate::{image_util, BackendError};

const LPIPS: &str = "lpips-onnx";
const MUSIQ: &str = "musiq-onnx";

/// Declared static `(height, width)` of an NCHW input, where fixed.
fn static_hw(shape: &[i64]) -> (Option<u32>, Option<u32>) {
    let dim = |d: i64| (d > 0).then_some(d as u32);
    (dim(shape[2]), dim(shape[3]))
}

/// NCHW f32 planes of `img` at the model's size (its own size on dynamic axes), each value
/// `x * scale + offset`.
fn planes(
    img: &Image,
    hw: (Option<u32>, Option<u32>),
    scale: f32,
    offset: f32,
) -> (u32, u32, Vec<f32>) {
    let (w, h) = (hw.1.unwrap_or(img.width), hw.0.unwrap_or(img.height));
    let mut out = vec![0.0f32; 3 * (w * h) as usize];
    image_util::write_chw(img, w, h, &mut out, |x| f32::from(x) * scale + offset);
    (w, h, out)
}

/// LPIPS distance between two images of the same size.
pub struct LpipsOnnx {
    model: OnnxModel,
    hw: (Option<u32>, Option<u32>),
}

impl LpipsOnnx {
    /// Loads an LPIPS export and checks it against the contract (module docs).
    pub fn new(file: &Path, ort_dylib: Option<&Path>) -> Result<Self, BackendError> {
        let model = OnnxModel::load(LPIPS, file, ort_dylib, 0, &[])?;
        let s = model.expect_input("in0", TensorElementType::Float32, 4, &[(1, 3)])?;
        model.expect_input("in1", TensorElementType::Float32, 4, &[(1, 3)])?;
        model.expect_output("distance", TensorElementType::Float32, &[1, 4])?;
        Ok(LpipsOnnx {
            hw: static_hw(&s),
            model,
        })
    }

    /// The export loaded.
    pub fn file(&self) -> &PathBuf {
        &self.model.file
    }

    /// LPIPS distance of `a` to `b` (same size; resized to a static export size).
    pub fn distance(&self, a: &Image, b: &Image) -> Result<f64, BackendError> {
        if (a.width, a.height) != (b.width, b.height) {
            return Err(self.model.err(format!(
                "images differ in size ({}x{} vs {}x{})",
                a.width, a.height, b.width, b.height
            )));
        }
        let (w, h, pa) = planes(a, self.hw, 1.0 / 127.5, -1.0);
        let (_, _, pb) = planes(b, self.hw, 1.0 / 127.5, -1.0);
        let shape = vec![1, 3, h as usize, w as usize];
        let mut outs = self.model.run(vec![
            f32_input(&self.model, "in0", shape.clone(), pa)?,
            f32_input(&self.model, "in1", shape, pb)?,
        ])?;
        let d = take(&self.model, &mut outs, "distance")?;
        match d.data.as_slice() {
            [v] if v.is_finite() => Ok(f64::from(*v)),
            other => Err(self.model.err(format!(
                "`distance` should hold one finite value per image pair, got {other:?} (shape {:?})",
                d.shape
            ))),
        }
    }
}

/// MUSIQ no-reference quality of one image.
pub struct MusiqOnnx {
    model: OnnxModel,
    hw: (Option<u32>, Option<u32>),
}

impl MusiqOnnx {
    /// Loads a MUSIQ export and checks it against the contract (module docs).
    pub fn new(file: &Path, ort_dylib: Option<&Path>) -> Result<Self, BackendError> {
        let model = OnnxModel::load(MUSIQ, file, ort_dylib, 0, &[])?;
        let s = model.expect_input("image", TensorElementType::Float32, 4, &[(1, 3)])?;
        model.expect_output("score", TensorElementType::Float32, &[1, 2])?;
        Ok(MusiqOnnx {
            hw: static_hw(&s),
            model,
        })
    }

    /// The export loaded.
    pub fn file(&self) -> &PathBuf {
        &self.model.file
    }

    /// MUSIQ score of `img` on the model's own scale (higher is better).
    pub fn score(&self, img: &Image) -> Result<f64, BackendError> {
        let (w, h, p) = planes(img, self.hw, 1.0 / 255.0, 0.0);
        let mut outs = self.model.run(vec![f32_input(
            &self.model,
            "image",
            vec![1, 3, h as usize, w as usize],
            p,
        )?])?;
        let s = take(&self.model, &mut outs, "score")?;
        match s.data.as_slice() {
            [v] if v.is_finite() => Ok(f64::from(*v)),
            other => Err(self.model.err(format!(
                "`score` should hold one finite value per image, got {other:?} (shape {:?})",
                s.shape
            ))),
        }
    }
}
