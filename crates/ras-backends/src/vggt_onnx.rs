//! [`VggtOnnx`]: VGGT geometry (cameras, depth, world points) through ONNX Runtime.
//!
//! Contract (see DESIGN.md): input `images` f32 `[S,3,H,W]` in `[0, 1]`. Outputs either
//! `extrinsics` `[S,3,4]` (OpenCV camera-from-world) + `intrinsics` `[S,3,3]`, or `pose_enc`
//! / `pose_encoding` `[S,9]` (translation, quaternion xyzw, fov_h, fov_w; decoded with
//! fx = (W/2)/tan(fov_w/2), fy = (H/2)/tan(fov_h/2), principal point at the centre). Plus
//! `depth_map` `[S,H,W,1]` or `[S,H,W]`, `depth_confidence`, `point_map` `[S,H,W,3]`,
//! `point_confidence`. The variant is chosen from the session's output names; an export with
//! both (the common community exporter emits `pose_encoding`, `extrinsics`, `intrinsics` and
//! `unprojected_points` as well) uses the explicit matrices, and extra outputs are ignored.
//!
//! Preprocessing follows VGGT's own loader (`load_and_preprocess_images`). With dynamic spatial
//! axes it is the "crop" mode without a crop: resize to width `input_width` (518) and height
//! `round(h * 518 / w / 14) * 14`, a pure resize with a sub-14-pixel aspect change, so every
//! output pixel maps back by a plain rescale. An export with a static size (the community
//! exporter's default is 518x518) gets VGGT's "pad" mode instead of a squash: the frame is
//! resized so that it fills the side it is longest along (the other side rounded to a multiple
//! of 14) and centred on white (1.0), which is how VGGT itself feeds a square input; the
//! padding is cut off the outputs again. Intrinsics are shifted by the padding and rescaled to
//! the original frame size, and depth / confidences / points are bilinearly resized back.
//!
//! Long videos: frames go through in chunks of at most `max_frames` with `overlap` shared
//! frames; each chunk's world frame is aligned to the previous one by a Umeyama similarity fit
//! on the overlapping frames' confident world points (VGGT's scale is arbitrary per chunk).

use std::path::PathBuf;

use nalgebra::{Isometry3, Matrix3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use ort::value::TensorElementType;
use ras_scene::{Camera, FloatMap, Image, Intrinsics, Sim3};
use serde::{Deserialize, Serialize};

use crate::ort_runtime::{f32_input, take, OnnxModel, OutTensor, Provider};
use crate::{image_util, BackendError, GeometryBackend, GeometryEstimate};

/// Config of `vggt-onnx` (`backends.geometry`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VggtOnnxConfig {
    /// The ONNX export (contract in the module docs); relative paths resolve against the config file.
    pub model: PathBuf,
    /// ONNX Runtime library; see [`crate::ort_runtime`] for the fallbacks.
    pub ort_dylib: Option<PathBuf>,
    /// Model input width (518 for VGGT; tests use small sizes). Height follows the aspect.
    pub input_width: u32,
    /// Largest chunk of frames per inference (memory grows with S).
    pub max_frames: usize,
    /// Frames shared by consecutive chunks for Sim3 alignment (>= 1 when chunking).
    pub overlap: usize,
    /// ORT intra-op threads (0 = ORT default).
    pub threads: usize,
    /// Execution providers, tried in order (`cpu`, `cuda`, `cuda:N`, `tensorrt`); unset:
    /// env `RAS_ORT_PROVIDERS`, else `cpu` (see [`crate::ort_runtime`]).
    pub providers: Vec<Provider>,
}

impl Default for VggtOnnxConfig {
    fn default() -> Self {
        VggtOnnxConfig {
            model: "models/vggt-1b.onnx".into(),
            ort_dylib: None,
            input_width: 518,
            max_frames: 32,
            overlap: 4,
            threads: 0,
            providers: Vec::new(),
        }
    }
}

/// VGGT on an ONNX export (contract, preprocessing and chunking in the module docs).
pub struct VggtOnnx {
    cfg: VggtOnnxConfig,
    model: OnnxModel,
    /// The pose-encoding output's name when the export has no explicit matrices.
    pose_enc: Option<&'static str>,
    static_hw: (Option<u32>, Option<u32>),
    /// The export's frame count when its `images` axis 0 is static (see [`VggtOnnx::chunks`]).
    static_frames: Option<usize>,
}

/// Where a frame sits in the model input: a `content_width x content_height` resize of it at
/// (`left`, `top`) in a `width x height` tensor, the rest white.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct InputLayout {
    /// Tensor width (pixels).
    pub width: u32,
    /// Tensor height (pixels).
    pub height: u32,
    /// Width of the resized frame inside the tensor.
    pub content_width: u32,
    /// Height of the resized frame inside the tensor.
    pub content_height: u32,
    /// Left padding (pixels).
    pub left: u32,
    /// Top padding (pixels).
    pub top: u32,
}

const NAME: &str = "vggt-onnx";

impl VggtOnnx {
    /// Loads the export and picks its output variant (explicit matrices or pose encoding).
    pub fn new(cfg: VggtOnnxConfig) -> Result<Self, BackendError> {
        let model = OnnxModel::load(
            NAME,
            &cfg.model,
            cfg.ort_dylib.as_deref(),
            cfg.threads,
            &cfg.providers,
        )?;
        let shape = model.expect_input("images", TensorElementType::Float32, 4, &[(1, 3)])?;
        let explicit = model.has_output("extrinsics") && model.has_output("intrinsics");
        let pose_enc = ["pose_enc", "pose_encoding"]
            .into_iter()
            .find(|n| !explicit && model.has_output(n));
        if let Some(n) = pose_enc {
            model.expect_output(n, TensorElementType::Float32, &[2])?;
        } else {
            model.expect_output("extrinsics", TensorElementType::Float32, &[3])?;
            model.expect_output("intrinsics", TensorElementType::Float32, &[3])?;
        }
        model.expect_output("depth_map", TensorElementType::Float32, &[3, 4])?;
        model.expect_output("depth_confidence", TensorElementType::Float32, &[3, 4])?;
        model.expect_output("point_map", TensorElementType::Float32, &[4])?;
        model.expect_output("point_confidence", TensorElementType::Float32, &[3, 4])?;
        if cfg.max_frames == 0 || (cfg.overlap >= cfg.max_frames) {
            return Err(model.err(format!(
                "need 0 <= overlap ({}) < max_frames ({})",
                cfg.overlap, cfg.max_frames
            )));
        }
        let dim = |d: i64| (d > 0).then_some(d as u32);
        let static_frames = (shape[0] > 0).then_some(shape[0] as usize);
        if let Some(n) = static_frames {
            if n <= cfg.overlap {
                return Err(model.err(format!(
                    "the export takes exactly {n} frames, not more than `overlap` ({}): chunks \
                     could not be aligned",
                    cfg.overlap
                )));
            }
        }
        Ok(VggtOnnx {
            static_hw: (dim(shape[2]), dim(shape[3])),
            static_frames,
            cfg,
            model,
            pose_enc,
        })
    }

    /// What was loaded, for `ras models check`.
    pub fn summary(&self) -> String {
        format!(
            "{}: {}, cameras from {}, on {}",
            self.model
                .file
                .file_name()
                .unwrap_or_default()
                .to_string_lossy(),
            self.model.describe_input("images"),
            self.pose_enc.unwrap_or("extrinsics + intrinsics"),
            self.model.provider
        )
    }

    /// Model input size for a frame of `w x h`.
    pub fn input_size(&self, w: u32, h: u32) -> (u32, u32) {
        let l = self.layout(w, h);
        (l.width, l.height)
    }

    /// Where a `w x h` frame lands in the model input.
    pub fn layout(&self, w: u32, h: u32) -> InputLayout {
        let round14 = |v: f64| (((v / 14.0).round() as u32).max(1)) * 14;
        match self.static_hw {
            (Some(sh), Some(sw)) => {
                // VGGT's "pad" mode, generalised from a 518x518 square to any static size.
                let (cw, ch) = if w as f64 * sh as f64 >= h as f64 * sw as f64 {
                    (sw, round14(h as f64 * sw as f64 / w as f64).min(sh))
                } else {
                    (round14(w as f64 * sh as f64 / h as f64).min(sw), sh)
                };
                InputLayout {
                    width: sw,
                    height: sh,
                    content_width: cw,
                    content_height: ch,
                    left: (sw - cw) / 2,
                    top: (sh - ch) / 2,
                }
            }
            (sh, sw) => {
                let iw = sw.unwrap_or(self.cfg.input_width);
                let ih = sh.unwrap_or_else(|| round14(h as f64 * iw as f64 / w as f64));
                InputLayout {
                    width: iw,
                    height: ih,
                    content_width: iw,
                    content_height: ih,
                    left: 0,
                    top: 0,
                }
            }
        }
    }

    /// Frames per inference: the export's static frame count, else `max_frames`.
    pub fn frames_per_run(&self) -> usize {
        self.static_frames.unwrap_or(self.cfg.max_frames)
    }

    /// The frame ranges `[lo, hi)` inferred together for a video of `n` frames: chunks of
    /// `max_frames` where each starts `overlap` frames before the previous one ends. An export
    /// with a static frame count S takes exactly S frames per run: the chunk size is S, and the
    /// last chunk is moved back to end at the last frame (sharing more than `overlap` frames with
    /// the one before) rather than padded with invented frames, which would change every other
    /// frame's result through VGGT's global attention.
    pub fn chunks(&self, n: usize) -> Result<Vec<(usize, usize)>, BackendError> {
        let (maxf, ov) = (self.frames_per_run(), self.cfg.overlap);
        if let Some(s) = self.static_frames {
            if n < s {
                return Err(self.model.err(format!(
                    "the export takes exactly {s} frames (a static axis 0) and the video has {n}: \
                     export with fewer frames, or with a dynamic frame axis"
                )));
            }
        }
        if n <= maxf {
            return Ok(vec![(0, n)]);
        }
        if ov == 0 {
            return Err(self.model.err(format!(
                "{n} frames exceed max_frames {maxf} and overlap is 0"
            )));
        }
        let mut spans = vec![(0, maxf)];
        let mut end = maxf;
        while end < n {
            let mut lo = end - ov;
            if self.static_frames.is_some() {
                lo = lo.min(n - maxf);
            }
            let hi = (lo + maxf).min(n);
            spans.push((lo, hi));
            end = hi;
        }
        Ok(spans)
    }

    fn run_chunk(&self, frames: &[Image]) -> Result<GeometryEstimate, BackendError> {
        let (w, h) = (frames[0].width, frames[0].height);
        let l = self.layout(w, h);
        let (iw, ih) = (l.width, l.height);
        let (iwu, ihu) = (iw as usize, ih as usize);
        let (cwu, chu) = (l.content_width as usize, l.content_height as usize);
        let s = frames.len();
        // White padding, as VGGT pads (1.0 in [0, 1]).
        let mut data = vec![1f32; s * 3 * ihu * iwu];
        let mut content = vec![0f32; 3 * cwu * chu];
        for (f, out) in frames.iter().zip(data.chunks_mut(3 * ihu * iwu)) {
            image_util::write_chw(f, l.content_width, l.content_height, &mut content, |x| {
                x as f32 / 255.0
            });
            for c in 0..3 {
                for y in 0..chu {
                    let src = &content[(c * chu + y) * cwu..(c * chu + y + 1) * cwu];
                    let row = (c * ihu + y + l.top as usize) * iwu + l.left as usize;
                    out[row..row + cwu].copy_from_slice(src);
                }
            }
        }
        let mut outs = self.model.run(vec![f32_input(
            &self.model,
            "images",
            vec![s, 3, ihu, iwu],
            data,
        )?])?;
        let m = &self.model;
        let check = |t: &OutTensor, name: &str, want: &[usize]| -> Result<(), BackendError> {
            let ok = t.shape.len() >= want.len() && t.shape.iter().zip(want).all(|(a, b)| a == b);
            if ok && t.data.len() == t.shape.iter().product::<usize>() {
                Ok(())
            } else {
                Err(m.err(format!(
                    "output `{name}` has shape {:?}; expected {:?}",
                    t.shape, want
                )))
            }
        };
        // Model-input intrinsics -> the frame's: undo the padding, then the resize.
        let to_frame = |k: Intrinsics| {
            Intrinsics {
                width: l.content_width,
                height: l.content_height,
                cx: k.cx - l.left as f64,
                cy: k.cy - l.top as f64,
                ..k
            }
            .scaled(w, h)
        };
        let base = Intrinsics {
            width: iw,
            height: ih,
            fx: 1.0,
            fy: 1.0,
            cx: 0.0,
            cy: 0.0,
        };
        let mut cameras = Vec::with_capacity(s);
        if let Some(name) = self.pose_enc {
            let pe = take(m, &mut outs, name)?;
            check(&pe, name, &[s, 9])?;
            for k in 0..s {
                let p = &pe.data[k * 9..k * 9 + 9];
                let q = UnitQuaternion::from_quaternion(Quaternion::new(
                    p[6] as f64,
                    p[3] as f64,
                    p[4] as f64,
                    p[5] as f64,
                ));
                let (fov_h, fov_w) = (p[7] as f64, p[8] as f64);
                let k_in = Intrinsics {
                    fx: (iw as f64 / 2.0) / (fov_w / 2.0).tan(),
                    fy: (ih as f64 / 2.0) / (fov_h / 2.0).tan(),
                    cx: iw as f64 / 2.0,
                    cy: ih as f64 / 2.0,
                    ..base
                };
                let iso = Isometry3::from_parts(
                    Translation3::new(p[0] as f64, p[1] as f64, p[2] as f64),
                    q,
                );
                cameras.push(Camera {
                    intrinsics: to_frame(k_in),
                    world_to_camera: iso,
                });
            }
        } else {
            let ex = take(m, &mut outs, "extrinsics")?;
            let ki = take(m, &mut outs, "intrinsics")?;
            check(&ex, "extrinsics", &[s, 3, 4])?;
            check(&ki, "intrinsics", &[s, 3, 3])?;
            for k in 0..s {
                let e = &ex.data[k * 12..k * 12 + 12];
                let mut m34 = [[0f64; 4]; 3];
                for r in 0..3 {
                    for c in 0..4 {
                        m34[r][c] = e[r * 4 + c] as f64;
                    }
                }
                let kk = &ki.data[k * 9..k * 9 + 9];
                let k_in = Intrinsics {
                    fx: kk[0] as f64,
                    fy: kk[4] as f64,
                    cx: kk[2] as f64,
                    cy: kk[5] as f64,
                    ..base
                };
                cameras.push(Camera::from_extrinsics_3x4(to_frame(k_in), &m34));
            }
        }
        // The content box of one `[H, W]` plane, resized back to the frame.
        let unpad = |plane: &[f32]| {
            let mut c = Vec::with_capacity(cwu * chu);
            for y in 0..chu {
                let row = (y + l.top as usize) * iwu + l.left as usize;
                c.extend_from_slice(&plane[row..row + cwu]);
            }
            image_util::resize_f32(&c, l.content_width, l.content_height, w, h)
        };
        let mut maps = |name: &str| -> Result<Vec<FloatMap>, BackendError> {
            let t = take(m, &mut outs, name)?;
            check(&t, name, &[s, ihu, iwu])?;
            Ok((0..s)
                .map(|k| unpad(&t.data[k * ihu * iwu..(k + 1) * ihu * iwu]))
                .collect())
        };
        let depth = maps("depth_map")?;
        let depth_confidence = maps("depth_confidence")?;
        let point_confidence = maps("point_confidence")?;
        let pm = take(m, &mut outs, "point_map")?;
        check(&pm, "point_map", &[s, ihu, iwu, 3])?;
        let mut points = Vec::with_capacity(s);
        for k in 0..s {
            let chans: Vec<FloatMap> = (0..3)
                .map(|c| {
                    let plane: Vec<f32> = (0..ihu * iwu)
                        .map(|i| pm.data[(k * ihu * iwu + i) * 3 + c])
                        .collect();
                    unpad(&plane)
                })
                .collect();
            points.push(
                (0..(w * h) as usize)
                    .map(|i| [chans[0].data[i], chans[1].data[i], chans[2].data[i]])
                    .collect(),
            );
        }
        Ok(GeometryEstimate {
            cameras,
            depth,
            depth_confidence,
            points,
            point_confidence,
        })
    }
}

/// Least-squares similarity `dst ~ s R src + t` (Umeyama 1991). `None` if degenerate.
pub fn umeyama(src: &[Point3<f64>], dst: &[Point3<f64>]) -> Option<Sim3> {
    let n = src.len();
    if n < 3 || n != dst.len() {
        return None;
    }
    let mu_s = src.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n as f64;
    let mu_d = dst.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n as f64;
    let mut cov = Matrix3::zeros();
    let mut var_s = 0.0;
    for (s, d) in src.iter().zip(dst) {
        let (a, b) = (s.coords - mu_s, d.coords - mu_d);
        cov += b * a.transpose();
        var_s += a.norm_squared();
    }
    cov /= n as f64;
    var_s /= n as f64;
    if var_s < 1e-18 {
        return None;
    }
    let svd = cov.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let mut d = Matrix3::identity();
    if (u.determinant() * vt.determinant()) < 0.0 {
        d[(2, 2)] = -1.0;
    }
    let r = u * d * vt;
    let scale = (svd.singular_values.component_mul(&d.diagonal())).sum() / var_s;
    let rot = UnitQuaternion::from_matrix(&r);
    let t = mu_d - scale * (rot * mu_s);
    Some(Sim3::new(scale, rot, t))
}

/// Re-expresses a chunk's estimate in another world: `x_ref = T(x_chunk)`. Cameras stay rigid;
/// camera-space depth scales by `T.scale`.
pub fn transform_estimate(est: &mut GeometryEstimate, t: &Sim3) {
    let rinv = t.rotation.inverse();
    for cam in &mut est.cameras {
        let (rk, tk) = (
            cam.world_to_camera.rotation,
            cam.world_to_camera.translation.vector,
        );
        let r_new = rk * rinv;
        let t_new = t.scale * tk - (r_new * t.translation);
        cam.world_to_camera = Isometry3::from_parts(Translation3::from(t_new), r_new);
    }
    for d in &mut est.depth {
        d.data.iter_mut().for_each(|v| *v *= t.scale as f32);
    }
    for pts in &mut est.points {
        for p in pts.iter_mut() {
            let q = t.apply(&Point3::new(p[0] as f64, p[1] as f64, p[2] as f64));
            *p = [q.x as f32, q.y as f32, q.z as f32];
        }
    }
}

/// Sim3 taking `next`'s world to `prev`'s, from the first `overlap` frames of `next`, which are
/// the last `overlap` frames of `prev`. Uses every 4th pixel whose confidences are both above
/// their median.
pub fn align_chunks(
    prev: &GeometryEstimate,
    next: &GeometryEstimate,
    overlap: usize,
) -> Option<Sim3> {
    let (mut src, mut dst) = (Vec::new(), Vec::new());
    let base = prev.points.len() - overlap;
    for k in 0..overlap {
        let (pp, np) = (&prev.points[base + k], &next.points[k]);
        let (pc, nc) = (
            &prev.point_confidence[base + k].data,
            &next.point_confidence[k].data,
        );
        let med = |v: &[f32]| {
            let mut s: Vec<f32> = v.iter().step_by(4).copied().collect();
            s.sort_by(f32::total_cmp);
            s.get(s.len() / 2).copied().unwrap_or(0.0)
        };
        let (mp, mn) = (med(pc), med(nc));
        for i in (0..pp.len().min(np.len())).step_by(4) {
            if pc[i] >= mp && nc[i] >= mn {
                let (a, b) = (np[i], pp[i]);
                src.push(Point3::new(a[0] as f64, a[1] as f64, a[2] as f64));
                dst.push(Point3::new(b[0] as f64, b[1] as f64, b[2] as f64));
            }
        }
    }
    umeyama(&src, &dst)
}

impl GeometryBackend for VggtOnnx {
    fn name(&self) -> &str {
        NAME
    }

    fn estimate(&self, frames: &[Image]) -> Result<GeometryEstimate, BackendError> {
        let Some(first) = frames.first() else {
            return Ok(GeometryEstimate::default());
        };
        if let Some(f) = frames
            .iter()
            .find(|f| (f.width, f.height) != (first.width, first.height))
        {
            return Err(self.model.err(format!(
                "all frames must share one size: {}x{} vs {}x{}",
                f.width, f.height, first.width, first.height
            )));
        }
        let spans = self.chunks(frames.len())?;
        let (lo, hi) = spans[0];
        let mut out = self.run_chunk(&frames[lo..hi])?;
        for &(lo, hi) in &spans[1..] {
            // Frames lo..(end so far) are in both chunks: usually `overlap`, more for a last
            // chunk moved back to fill a static frame count.
            let ov = out.cameras.len() - lo;
            let mut next = self.run_chunk(&frames[lo..hi])?;
            let t = align_chunks(&out, &next, ov).ok_or_else(|| {
                self.model.err(format!(
                    "cannot align chunk at frame {lo}: degenerate overlap"
                ))
            })?;
            transform_estimate(&mut next, &t);
            out.cameras.extend(next.cameras.drain(ov..));
            out.depth.extend(next.depth.drain(ov..));
            out.depth_confidence
                .extend(next.depth_confidence.drain(ov..));
            out.points.extend(next.points.drain(ov..));
            out.point_confidence
                .extend(next.point_confidence.drain(ov..));
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn umeyama_recovers_a_similarity() {
        let t = Sim3::new(
            2.5,
            UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1),
            Vector3::new(1.0, -2.0, 0.5),
        );
        let src: Vec<Point3<f64>> = (0..20)
            .map(|i| Point3::new((i as f64).sin(), (i as f64 * 0.7).cos(), i as f64 * 0.1))
            .collect();
        let dst: Vec<Point3<f64>> = src.iter().map(|p| t.apply(p)).collect();
        let e = umeyama(&src, &dst).unwrap();
        assert!((e.scale - 2.5).abs() < 1e-9);
        assert!(e.rotation.angle_to(&t.rotation) < 1e-9);
        assert!((e.translation - t.translation).norm() < 1e-9);
    }

    #[test]
    fn chunk_alignment_undoes_a_known_transform() {
        let intr = Intrinsics::from_fov(8, 8, 60.0);
        let cam = |x: f64| {
            Camera::look_at(
                intr,
                Point3::new(x, -3.0, 1.0),
                Point3::new(0.0, 0.0, 1.0),
                Vector3::z(),
            )
        };
        let pts = |k: usize| -> Vec<[f32; 3]> {
            (0..64)
                .map(|i| {
                    [
                        (i % 8) as f32 * 0.1 + k as f32,
                        (i / 8) as f32 * 0.2,
                        ((i * 7) % 5) as f32 * 0.3,
                    ]
                })
                .collect()
        };
        let mk = |ks: &[usize]| GeometryEstimate {
            cameras: ks.iter().map(|&k| cam(k as f64)).collect(),
            depth: ks
                .iter()
                .map(|_| FloatMap {
                    width: 8,
                    height: 8,
                    data: vec![1.0; 64],
                })
                .collect(),
            depth_confidence: ks
                .iter()
                .map(|_| FloatMap {
                    width: 8,
                    height: 8,
                    data: vec![1.0; 64],
                })
                .collect(),
            points: ks.iter().map(|&k| pts(k)).collect(),
            point_confidence: ks
                .iter()
                .map(|_| FloatMap {
                    width: 8,
                    height: 8,
                    data: vec![1.0; 64],
                })
                .collect(),
        };
        let prev = mk(&[0, 1, 2]);
        let mut next = mk(&[1, 2, 3]);
        let truth = next.cameras[2];
        // `next` lives in a world scaled/rotated/shifted by `g`.
        let g = Sim3::new(
            0.5,
            UnitQuaternion::from_euler_angles(0.1, 0.2, -0.4),
            Vector3::new(3.0, 1.0, -1.0),
        );
        transform_estimate(&mut next, &g);
        let t = align_chunks(&prev, &next, 2).unwrap();
        transform_estimate(&mut next, &t);
        let c = next.cameras[2];
        assert!(
            (c.center() - truth.center()).norm() < 1e-4,
            "{:?} vs {:?}",
            c.center(),
            truth.center()
        );
        assert!(
            c.world_to_camera
                .rotation
                .angle_to(&truth.world_to_camera.rotation)
                < 1e-4
        );
        assert!((next.depth[0].data[0] - 1.0).abs() < 1e-4);
    }
}
