//! The simulated matcher (MASt3R stand-in on C3DR-Synth): true correspondences between a real
//! frame and a rendering of the current asset pose, with pixel noise and outliers.
//!
//! A rendered pixel `q` lifts (rendered depth) to a point on the asset at the current pose `T`;
//! `T⁻¹` takes it to the asset's canonical frame, the ground-truth pose takes it to where that
//! surface point really is, and projecting that into the real frame gives `p`, kept only if the
//! real depth there agrees (visible). That is what a perfect matcher would return; Gaussian
//! noise and a fraction of random outliers make it a realistic one.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use ras_backends::PixelMatch;
use ras_scene::{Camera, FloatMap, Sim3};
use serde::Deserialize;

use super::gaussian;

#[derive(Clone, Debug, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimMatcherConfig {
    pub backend: String,
    /// Standard deviation of the pixel error of inliers.
    pub noise_px: f64,
    /// Fraction of matches replaced by random pixels.
    pub outlier_rate: f64,
    /// Grid stride in pixels (MASt3R's sparse output uses 8).
    pub stride: u32,
    /// Relative depth tolerance of the visibility test.
    pub visibility_tolerance: f64,
}

impl Default for SimMatcherConfig {
    fn default() -> Self {
        SimMatcherConfig {
            backend: "sim".into(),
            noise_px: 1.0,
            outlier_rate: 0.15,
            stride: 8,
            visibility_tolerance: 0.05,
        }
    }
}

#[allow(clippy::too_many_arguments)]
pub fn simulate(
    cfg: &SimMatcherConfig,
    camera: &Camera,
    real_depth: &FloatMap,
    rendered_depth: &FloatMap,
    current: &Sim3,
    truth: &Sim3,
    rng: &mut ChaCha8Rng,
) -> Vec<PixelMatch> {
    let (w, h) = (rendered_depth.width, rendered_depth.height);
    let to_truth = truth.compose(&current.inverse());
    let mut out = Vec::new();
    let s = cfg.stride.max(1);
    let mut y = s / 2;
    while y < h {
        let mut x = s / 2;
        while x < w {
            let d = rendered_depth.get(x, y);
            if d > 0.0 {
                let q = (x as f64 + 0.5, y as f64 + 0.5);
                let world = camera.unproject(q.0, q.1, d as f64);
                let real = to_truth.apply(&world);
                let (u, v, z) = camera.project(&real);
                let (ui, vi) = (u.floor(), v.floor());
                if z > 0.0 && ui >= 3.0 && vi >= 3.0 && ui < (w - 3) as f64 && vi < (h - 3) as f64 {
                    let rd = real_depth.get(ui as u32, vi as u32) as f64;
                    if rd > 0.0 && (rd - z).abs() <= cfg.visibility_tolerance * z {
                        let p = if rng.random::<f64>() < cfg.outlier_rate {
                            [
                                rng.random_range(3.0..(w - 3) as f64) as f32,
                                rng.random_range(3.0..(h - 3) as f64) as f32,
                            ]
                        } else {
                            [
                                (u + cfg.noise_px * gaussian(rng)) as f32,
                                (v + cfg.noise_px * gaussian(rng)) as f32,
                            ]
                        };
                        out.push(PixelMatch {
                            a: p,
                            b: [q.0 as f32, q.1 as f32],
                            score: 1.0,
                        });
                    }
                }
            }
            x += s;
        }
        y += s;
    }
    out
}
