//! Visual metrics: render prediction and ground truth from the same held-out ground-truth
//! cameras with the same renderer, lighting and background, then PSNR / SSIM.
//!
//! Both sides render **objects only** (no room shell): the prediction has no room mesh, and
//! giving the ground truth its walls would score the missing shell rather than the objects.
//! PSNR per view is capped at [`PSNR_CAP`] dB so identical renders stay a finite JSON number.
//! LPIPS (aligned prediction vs ground truth) and MUSIQ (of the aligned prediction's renders)
//! need network weights: they run through `ras_backends::perceptual_onnx` when model files are
//! configured, and are otherwise `null` with a note, never a made-up value. A model that fails
//! to load or run is reported the same way, with the backend's error.

use std::path::Path;

use ras_backends::perceptual_onnx::{LpipsOnnx, MusiqOnnx};
use ras_geometry::metrics::{psnr, ssim};
use ras_render::{RenderObject, RenderOptions, Renderer};
use ras_scene::{Camera, Image, Mesh, Sim3};
use serde::Serialize;

use crate::error::EvalError;

/// Upper bound of a single view's PSNR (identical images have infinite PSNR).
pub const PSNR_CAP: f64 = 100.0;

pub const LPIPS_MUSIQ_NOTE: &str =
    "LPIPS/MUSIQ need ONNX model files (none configured: --lpips-onnx, --musiq-onnx)";

#[derive(Clone, Debug, Default, Serialize)]
pub struct VisualReport {
    pub available: bool,
    /// Indices of the ground-truth cameras used.
    pub views: Vec<usize>,
    pub width: u32,
    pub height: u32,
    pub psnr: Option<f64>,
    pub ssim: Option<f64>,
    pub psnr_unaligned: Option<f64>,
    pub ssim_unaligned: Option<f64>,
    pub lpips: Option<f64>,
    pub musiq: Option<f64>,
    /// What could not be computed, and why.
    pub unavailable: Option<String>,
}

/// Mean (capped) PSNR and mean SSIM over image pairs.
pub fn image_metrics(pred: &[Image], gt: &[Image]) -> Result<(f64, f64), EvalError> {
    if pred.is_empty() || pred.len() != gt.len() {
        return Err(EvalError::Empty(format!(
            "visual metrics need equally many renders ({} vs {})",
            pred.len(),
            gt.len()
        )));
    }
    let mut p = 0.0;
    let mut s = 0.0;
    for (a, b) in pred.iter().zip(gt) {
        p += psnr(a, b)?.min(PSNR_CAP);
        s += ssim(a, b)?;
    }
    let n = pred.len() as f64;
    Ok((p / n, s / n))
}

/// Every `stride`-th camera index.
pub fn held_out_views(count: usize, stride: usize) -> Vec<usize> {
    (0..count).step_by(stride.max(1)).collect()
}

/// Renders posed meshes from `cameras`.
pub fn render(
    renderer: &Renderer,
    objects: &[(&Mesh, Sim3)],
    cameras: &[Camera],
    opts: &RenderOptions,
) -> Result<Vec<Image>, String> {
    let objs: Vec<RenderObject> = objects
        .iter()
        .enumerate()
        .map(|(i, (m, p))| RenderObject {
            mesh: m,
            pose: *p,
            id: i as u32 + 1,
        })
        .collect();
    renderer
        .render(&objs, cameras, opts)
        .map(|v| v.into_iter().map(|o| o.rgb).collect())
        .map_err(|e| e.to_string())
}

/// Inputs of the visual evaluation.
pub struct VisualInputs<'a> {
    pub pred: &'a [(&'a Mesh, Sim3)],
    /// Prediction → GT alignment.
    pub alignment: Sim3,
    pub gt: &'a [(&'a Mesh, Sim3)],
    pub cameras: &'a [Camera],
    pub stride: usize,
    pub width: u32,
    pub height: u32,
    /// LPIPS / MUSIQ exports (see `ras_backends::perceptual_onnx` for the contracts).
    pub lpips_onnx: Option<&'a Path>,
    pub musiq_onnx: Option<&'a Path>,
}

/// Mean of a learned metric over views, or why it is unavailable.
fn learned_metric<M>(
    name: &str,
    file: Option<&Path>,
    load: impl FnOnce(&Path) -> Result<M, ras_backends::BackendError>,
    per_view: impl Fn(&M, usize) -> Result<f64, ras_backends::BackendError>,
    views: usize,
) -> Result<f64, String> {
    let file = file.ok_or_else(|| format!("{name}: no ONNX model configured"))?;
    let model = load(file).map_err(|e| format!("{name}: {e}"))?;
    let mut sum = 0.0;
    for v in 0..views {
        sum += per_view(&model, v).map_err(|e| format!("{name}: {e}"))?;
    }
    Ok(sum / views as f64)
}

/// Runs the visual evaluation; renderer problems become `available: false` with a reason.
pub fn evaluate_visual(inp: &VisualInputs<'_>) -> VisualReport {
    let mut rep = VisualReport {
        unavailable: (inp.lpips_onnx.is_none() && inp.musiq_onnx.is_none())
            .then(|| LPIPS_MUSIQ_NOTE.into()),
        ..VisualReport::default()
    };
    let views = held_out_views(inp.cameras.len(), inp.stride);
    if views.is_empty() {
        rep.unavailable = Some(format!("no ground-truth cameras; {LPIPS_MUSIQ_NOTE}"));
        return rep;
    }
    let cams: Vec<Camera> = views.iter().map(|&i| inp.cameras[i]).collect();
    let renderer = match Renderer::new() {
        Ok(r) => r,
        Err(e) => {
            rep.unavailable = Some(format!("renderer unavailable ({e}); {LPIPS_MUSIQ_NOTE}"));
            return rep;
        }
    };
    let opts = RenderOptions {
        width: inp.width,
        height: inp.height,
        ..RenderOptions::default()
    };
    let aligned: Vec<(&Mesh, Sim3)> = inp
        .pred
        .iter()
        .map(|(m, p)| (*m, inp.alignment.compose(p)))
        .collect();
    let result = (|| -> Result<_, String> {
        let g = render(&renderer, inp.gt, &cams, &opts)?;
        let a = render(&renderer, &aligned, &cams, &opts)?;
        let u = render(&renderer, inp.pred, &cams, &opts)?;
        let (pa, sa) = image_metrics(&a, &g).map_err(|e| e.to_string())?;
        let (pu, su) = image_metrics(&u, &g).map_err(|e| e.to_string())?;
        Ok((g[0].width, g[0].height, pa, sa, pu, su, a, g))
    })();
    match result {
        Ok((w, h, pa, sa, pu, su, a, g)) => {
            if inp.lpips_onnx.is_some() || inp.musiq_onnx.is_some() {
                let lpips = learned_metric(
                    "LPIPS",
                    inp.lpips_onnx,
                    |f| LpipsOnnx::new(f, None),
                    |m, v| m.distance(&a[v], &g[v]),
                    a.len(),
                );
                let musiq = learned_metric(
                    "MUSIQ",
                    inp.musiq_onnx,
                    |f| MusiqOnnx::new(f, None),
                    |m, v| m.score(&a[v]),
                    a.len(),
                );
                let notes: Vec<String> = [&lpips, &musiq]
                    .iter()
                    .filter_map(|r| r.as_ref().err().cloned())
                    .collect();
                rep.lpips = lpips.ok();
                rep.musiq = musiq.ok();
                rep.unavailable = (!notes.is_empty()).then(|| notes.join("; "));
            }
            rep.available = true;
            rep.views = views;
            rep.width = w;
            rep.height = h;
            rep.psnr = Some(pa);
            rep.ssim = Some(sa);
            rep.psnr_unaligned = Some(pu);
            rep.ssim_unaligned = Some(su);
        }
        Err(e) => rep.unavailable = Some(format!("render failed ({e}); {LPIPS_MUSIQ_NOTE}")),
    }
    rep
}

#[cfg(test)]
mod tests {
    use super::*;

    fn constant(v: u8) -> Image {
        let mut i = Image::new(32, 32, 3);
        i.data.iter_mut().for_each(|x| *x = v);
        i
    }

    #[test]
    fn constant_images_ten_levels_apart() {
        let (p, s) = image_metrics(&[constant(100)], &[constant(110)]).unwrap();
        let expected = 20.0 * (255.0f64 / 10.0).log10();
        assert!((p - expected).abs() < 1e-9, "{p} vs {expected}");
        assert!(s < 1.0);
        let (p, s) = image_metrics(&[constant(7)], &[constant(7)]).unwrap();
        assert_eq!(p, PSNR_CAP);
        assert!((s - 1.0).abs() < 1e-12);
        assert!(image_metrics(&[], &[]).is_err());
    }

    #[test]
    fn stride_picks_held_out_views() {
        assert_eq!(held_out_views(25, 10), vec![0, 10, 20]);
        assert!(held_out_views(0, 10).is_empty());
    }
}
