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
use ras_render::{MeshHandle, RenderOptions, Renderer};
use ras_scene::{Camera, Image, Mesh, Sim3};
use rayon::prelude::*;
use serde::Serialize;

use crate::error::EvalError;
use crate::gt_figures::{load_images, save_images, FigureStore, KeyHasher};

/// Upper bound of a single view's PSNR (identical images have infinite PSNR).
pub const PSNR_CAP: f64 = 100.0;

/// The `unavailable` note when no LPIPS / MUSIQ model is configured (the values are then `null`, never estimated).
pub const LPIPS_MUSIQ_NOTE: &str =
    "LPIPS/MUSIQ need ONNX model files (none configured: --lpips-onnx, --musiq-onnx)";

/// Visual metrics (paper Table 1) over the held-out ground-truth views, objects only (see the module docs).
#[derive(Clone, Debug, Default, Serialize)]
pub struct VisualReport {
    /// False when nothing could be rendered (renderer unavailable, visual metrics off); see `unavailable`.
    pub available: bool,
    /// Indices of the ground-truth cameras used.
    pub views: Vec<usize>,
    /// Render width (pixels).
    pub width: u32,
    /// Render height (pixels).
    pub height: u32,
    /// Mean PSNR over the views (dB, each view capped at [`PSNR_CAP`]), aligned prediction.
    pub psnr: Option<f64>,
    /// Mean SSIM over the views, aligned prediction.
    pub ssim: Option<f64>,
    /// Whether the ground truth's renders came from a [`FigureStore`] (made by an earlier
    /// evaluation of the same content, bit-identical to rendering them now).
    pub ground_truth_cached: bool,
    /// Before alignment; `None` unless [`crate::EvalOptions::unaligned_visual`] asked for it.
    pub psnr_unaligned: Option<f64>,
    /// See `psnr_unaligned`.
    pub ssim_unaligned: Option<f64>,
    /// Mean LPIPS (lower is better), when a model is configured.
    pub lpips: Option<f64>,
    /// Mean MUSIQ of the aligned prediction's renders (higher is better), when a model is configured.
    pub musiq: Option<f64>,
    /// What could not be computed, and why.
    pub unavailable: Option<String>,
    /// The images PSNR/SSIM compared (not serialised; [`write_renders`] saves them).
    #[serde(skip)]
    pub renders: Option<Renders>,
}

/// The aligned prediction's and the ground truth's renders of each held-out view.
#[derive(Clone, Debug, Default)]
pub struct Renders {
    /// Ground-truth camera index of each pair.
    pub views: Vec<usize>,
    /// The aligned prediction's render of each view.
    pub prediction: Vec<Image>,
    /// The ground truth's render of each view.
    pub ground_truth: Vec<Image>,
    /// Bird's-eye views (looking down the ground truth's z over its objects' bounds) of the
    /// aligned prediction and of the ground truth, same size as the views.
    pub birds_eye: Option<(Image, Image)>,
}

/// Side by side, left to right (same height).
fn hconcat(a: &Image, b: &Image) -> Image {
    let c = a.channels as usize;
    let mut out = Image::new(a.width + b.width, a.height.min(b.height), a.channels);
    let ow = out.width as usize;
    for y in 0..out.height as usize {
        let (wa, wb) = (a.width as usize, b.width as usize);
        out.data[y * ow * c..(y * ow + wa) * c]
            .copy_from_slice(&a.data[y * wa * c..(y + 1) * wa * c]);
        out.data[(y * ow + wa) * c..(y + 1) * ow * c]
            .copy_from_slice(&b.data[y * wb * c..(y + 1) * wb * c]);
    }
    out
}

/// Top to bottom (same width).
fn vconcat(a: &Image, b: &Image) -> Image {
    let c = a.channels as usize;
    let w = a.width.min(b.width) as usize;
    let mut out = Image::new(w as u32, a.height + b.height, a.channels);
    for (k, img) in [a, b].into_iter().enumerate() {
        let y0 = if k == 0 { 0 } else { a.height as usize };
        let iw = img.width as usize;
        for y in 0..img.height as usize {
            out.data[(y0 + y) * w * c..(y0 + y + 1) * w * c]
                .copy_from_slice(&img.data[y * iw * c..(y * iw + w) * c]);
        }
    }
    out
}

/// Writes the renders under `dir`: `view<camera>_pred.png` and `view<camera>_gt.png` for every
/// compared view (lossless, so PSNR/SSIM can be recomputed from them),
/// `preview<k>.png` (prediction | ground truth) for three views spread over the sequence, and
/// `overview.png`: the prediction (top row) above the ground truth (bottom row), each row the
/// bird's-eye view of the room then those three views.
/// Each file is written under a temporary name and renamed.
pub fn write_renders(renders: &Renders, dir: &Path) -> Result<Vec<std::path::PathBuf>, EvalError> {
    std::fs::create_dir_all(dir).map_err(EvalError::io(dir))?;
    let save = |name: String, img: &Image| -> Result<std::path::PathBuf, EvalError> {
        let path = dir.join(name);
        let bytes = ras_backends::image_util::encode_png(img)
            .map_err(|e| EvalError::format(&path, format!("cannot encode PNG: {e}")))?;
        let tmp = path.with_extension("png.tmp");
        std::fs::write(&tmp, bytes).map_err(EvalError::io(&tmp))?;
        std::fs::rename(&tmp, &path).map_err(EvalError::io(&path))?;
        Ok(path)
    };
    let mut out = Vec::new();
    for ((v, p), g) in renders
        .views
        .iter()
        .zip(&renders.prediction)
        .zip(&renders.ground_truth)
    {
        out.push(save(format!("view{v:04}_pred.png"), p)?);
        out.push(save(format!("view{v:04}_gt.png"), g)?);
    }
    let n = renders.views.len();
    let mut picks: Vec<usize> = (0..3.min(n)).map(|k| k * n / 3.min(n)).collect();
    picks.dedup();
    for (k, &i) in picks.iter().enumerate() {
        out.push(save(
            format!("preview{k}.png"),
            &hconcat(&renders.prediction[i], &renders.ground_truth[i]),
        )?);
    }
    if let (Some((bp, bg)), false) = (&renders.birds_eye, picks.is_empty()) {
        let row = |first: &Image, views: &[Image]| {
            picks
                .iter()
                .fold(first.clone(), |acc, &i| hconcat(&acc, &views[i]))
        };
        out.push(save(
            "overview.png".into(),
            &vconcat(
                &row(bp, &renders.prediction),
                &row(bg, &renders.ground_truth),
            ),
        )?);
    }
    Ok(out)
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
    let per_view: Vec<(f64, f64)> = pred
        .par_iter()
        .zip(gt)
        .map(|(a, b)| Ok((psnr(a, b)?.min(PSNR_CAP), ssim(a, b)?)))
        .collect::<Result<_, ras_geometry::GeomError>>()?;
    let n = pred.len() as f64;
    let p: f64 = per_view.iter().map(|v| v.0).sum();
    let s: f64 = per_view.iter().map(|v| v.1).sum();
    Ok((p / n, s / n))
}

/// Every `stride`-th camera index.
pub fn held_out_views(count: usize, stride: usize) -> Vec<usize> {
    (0..count).step_by(stride.max(1)).collect()
}

/// Renders posed meshes from `cameras` (RGB only).
pub fn render(
    renderer: &Renderer,
    objects: &[(&Mesh, Sim3)],
    cameras: &[Camera],
    opts: &RenderOptions,
) -> Result<Vec<Image>, String> {
    let handles = upload(renderer, objects.iter().map(|(m, _)| *m))?;
    let poses: Vec<Sim3> = objects.iter().map(|(_, p)| *p).collect();
    render_rgb(renderer, &handles, &poses, cameras, opts)
}

/// Uploads meshes once, so one upload serves every render of them.
fn upload<'m>(
    renderer: &Renderer,
    meshes: impl Iterator<Item = &'m Mesh>,
) -> Result<Vec<MeshHandle>, String> {
    meshes
        .map(|m| renderer.upload(m).map_err(|e| e.to_string()))
        .collect()
}

/// Renders uploaded meshes at `poses` and keeps only the packed RGB of each view: the
/// metrics and the saved renders need nothing else, and reading frames straight from the
/// mapped readback skips building depth and id maps (two VGA float/u32 planes per view).
fn render_rgb(
    renderer: &Renderer,
    handles: &[MeshHandle],
    poses: &[Sim3],
    cameras: &[Camera],
    opts: &RenderOptions,
) -> Result<Vec<Image>, String> {
    let objs: Vec<(MeshHandle, Sim3, u32)> = handles
        .iter()
        .zip(poses)
        .enumerate()
        .map(|(i, (h, p))| (h.clone(), *p, i as u32 + 1))
        .collect();
    let mut out = vec![Image::default(); cameras.len()];
    renderer
        .render_stream(&objs, cameras, opts, |i, frame| frame.rgb_into(&mut out[i]))
        .map_err(|e| e.to_string())?;
    Ok(out)
}

/// The overview's bird's-eye camera over the ground truth's objects (`gt_bounds`, from
/// `posed_bounds`), at the size of the first view; `None` without objects or views.
fn bird_camera(gt_bounds: Option<([f64; 3], [f64; 3])>, views: &[Image]) -> Option<Camera> {
    match (gt_bounds, views.first()) {
        (Some((lo, hi)), Some(v)) => {
            Some(ras_render::preview::birds_eye(lo, hi, v.width, v.height))
        }
        _ => None,
    }
}

/// Bumped whenever the ground truth's renders change for the same inputs (part of their
/// [`FigureStore`] key).
pub const GROUND_TRUTH_RENDERS_VERSION: u32 = 1;

/// Inputs of the visual evaluation.
pub struct VisualInputs<'a> {
    /// Predicted canonical meshes with their canonical → room poses.
    pub pred: &'a [(&'a Mesh, Sim3)],
    /// Prediction → GT alignment.
    pub alignment: Sim3,
    /// Ground-truth meshes with their poses in the GT world.
    pub gt: &'a [(&'a Mesh, Sim3)],
    /// Ground-truth cameras (GT world).
    pub cameras: &'a [Camera],
    /// Use every n-th camera (held-out views).
    pub stride: usize,
    /// Render width; 0 = the cameras' own.
    pub width: u32,
    /// Render height; 0 = the cameras' own.
    pub height: u32,
    /// LPIPS / MUSIQ exports (see `ras_backends::perceptual_onnx` for the contracts).
    pub lpips_onnx: Option<&'a Path>,
    /// MUSIQ export.
    pub musiq_onnx: Option<&'a Path>,
    /// Also render and score the prediction before alignment (a diagnostic).
    pub unaligned: bool,
    /// Where the ground truth's renders are kept between evaluations, with the ground truth's
    /// content digest ([`crate::gt_figures::ground_truth_digest`]).
    pub reference: Option<(&'a dyn FigureStore, &'a [u8; 32])>,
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
    let device_started = std::time::Instant::now();
    let renderer = match Renderer::new() {
        Ok(r) => r,
        Err(e) => {
            rep.unavailable = Some(format!("renderer unavailable ({e}); {LPIPS_MUSIQ_NOTE}"));
            return rep;
        }
    };
    tracing::debug!(
        stage = "visual: renderer",
        seconds = device_started.elapsed().as_secs_f64()
    );
    let opts = RenderOptions {
        width: inp.width,
        height: inp.height,
        ..RenderOptions::default()
    };
    let aligned: Vec<Sim3> = inp
        .pred
        .iter()
        .map(|(_, p)| inp.alignment.compose(p))
        .collect();
    let unaligned: Vec<Sim3> = inp.pred.iter().map(|(_, p)| *p).collect();
    let gt_poses: Vec<Sim3> = inp.gt.iter().map(|(_, p)| *p).collect();
    let result = (|| -> Result<_, String> {
        let _span = tracing::info_span!("visual", views = cams.len()).entered();
        let render_started = std::time::Instant::now();
        let (g, a, u, birds_eye) = {
            let _render = tracing::info_span!("render").entered();
            let key = inp.reference.map(|(_, digest)| {
                let mut k = KeyHasher::new("ground-truth renders");
                k.part(&GROUND_TRUTH_RENDERS_VERSION.to_le_bytes())
                    .part(digest)
                    .json(&views)
                    .part(format!("{opts:?}").as_bytes())
                    .part(renderer.adapter_info().as_bytes());
                k.finish()
            });
            let store = inp.reference.map(|(s, _)| s);
            // Cached: the views, then the bird's-eye view when the ground truth has bounds.
            let gt_bounds = ras_render::preview::posed_bounds(inp.gt);
            let has_bird = gt_bounds.is_some();
            let cached = key
                .and_then(|k| load_images(store, &k))
                .filter(|imgs| imgs.len() == cams.len() + usize::from(has_bird));
            rep.ground_truth_cached = cached.is_some();
            let (g, gb) = match cached {
                Some(mut imgs) => {
                    let gb = has_bird.then(|| imgs.pop()).flatten();
                    (imgs, gb)
                }
                None => {
                    let started = std::time::Instant::now();
                    let gt = upload(&renderer, inp.gt.iter().map(|(m, _)| *m))?;
                    let g = render_rgb(&renderer, &gt, &gt_poses, &cams, &opts)?;
                    let gb = match bird_camera(gt_bounds, &g) {
                        Some(cam) => render_rgb(&renderer, &gt, &gt_poses, &[cam], &opts)?.pop(),
                        None => None,
                    };
                    if let Some(k) = key {
                        let mut all = g.clone();
                        all.extend(gb.clone());
                        save_images(store, &k, &all, started.elapsed().as_secs_f64());
                    }
                    (g, gb)
                }
            };
            let bird = bird_camera(gt_bounds, &g);
            // The prediction's meshes are uploaded once for all of its renders.
            let pred = upload(&renderer, inp.pred.iter().map(|(m, _)| *m))?;
            let a = render_rgb(&renderer, &pred, &aligned, &cams, &opts)?;
            let pb = match &bird {
                Some(cam) => render_rgb(&renderer, &pred, &aligned, &[*cam], &opts)?.pop(),
                None => None,
            };
            let birds_eye = pb.zip(gb);
            let u = if inp.unaligned {
                Some(render_rgb(&renderer, &pred, &unaligned, &cams, &opts)?)
            } else {
                None
            };
            (g, a, u, birds_eye)
        };
        tracing::debug!(
            stage = "visual: render",
            seconds = render_started.elapsed().as_secs_f64()
        );
        let metrics_started = std::time::Instant::now();
        let _metrics = tracing::info_span!("psnr_ssim").entered();
        let (pa, sa) = image_metrics(&a, &g).map_err(|e| e.to_string())?;
        tracing::debug!(
            stage = "visual: psnr/ssim",
            seconds = metrics_started.elapsed().as_secs_f64()
        );
        let (pu, su) = match &u {
            Some(u) => {
                let (p, s) = image_metrics(u, &g).map_err(|e| e.to_string())?;
                (Some(p), Some(s))
            }
            None => (None, None),
        };
        Ok((g[0].width, g[0].height, pa, sa, pu, su, a, g, birds_eye))
    })();
    match result {
        Ok((w, h, pa, sa, pu, su, a, g, birds_eye)) => {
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
            rep.psnr_unaligned = pu;
            rep.ssim_unaligned = su;
            rep.renders = Some(Renders {
                views: rep.views.clone(),
                prediction: a,
                ground_truth: g,
                birds_eye,
            });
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
    fn the_overview_puts_the_prediction_above_the_ground_truth() {
        let views: Vec<usize> = (0..6).collect();
        let renders = Renders {
            views: views.clone(),
            prediction: views.iter().map(|&v| constant(10 + v as u8)).collect(),
            ground_truth: views.iter().map(|&v| constant(100 + v as u8)).collect(),
            birds_eye: Some((constant(1), constant(2))),
        };
        let dir = tempfile::tempdir().unwrap();
        write_renders(&renders, dir.path()).unwrap();
        let bytes = std::fs::read(dir.path().join("overview.png")).unwrap();
        let img = ras_backends::image_util::decode_png(&bytes).unwrap();
        // Bird's-eye + the three preview views (0, 2, 4), 32 × 32 each, two rows.
        assert_eq!((img.width, img.height), (4 * 32, 2 * 32));
        let px = |x: u32, y: u32| img.data[((y * img.width + x) * 3) as usize];
        assert_eq!(
            [px(0, 0), px(40, 0), px(72, 0), px(104, 0)],
            [1, 10, 12, 14],
            "prediction row"
        );
        assert_eq!(
            [px(0, 40), px(40, 40), px(72, 40), px(104, 40)],
            [2, 100, 102, 104],
            "ground-truth row"
        );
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
