//! Simulated matcher (MASt3R stand-in): true correspondences between a real frame and a
//! rendering of the current asset pose, with pixel noise and outliers.
//!
//! A rendered pixel `q` lifts (rendered depth) to a point on the asset at the current pose `T`;
//! `T⁻¹` takes it to the asset's canonical frame, the ground-truth pose takes it to where that
//! surface point really is, and projecting that into the real frame gives `p`, kept only if the
//! real depth there agrees (visible). That is what a perfect matcher would return; Gaussian
//! noise and a fraction of random outliers make it a realistic one.
//!
//! Which object: the one the asset was generated from, found as the simulated asset generator
//! finds it (the ground-truth ids under the object's mask in its conditioning view).

use std::path::PathBuf;
use std::sync::Arc;

use rand::Rng;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use ras_backends::registry::{non_negative, positive, unit, Entry, FieldError, Knobs, Role};
use ras_backends::{BackendError, BackendRegistry, Built, MatchRequest, Matcher, PixelMatch};
use ras_scene::{Camera, FloatMap, Image, Mask, Sim3};
use serde::{Deserialize, Serialize};

use crate::{fail, gaussian, model_world, object_under, require_ground_truth, scene};

/// `backends.match` with `backend: sim`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimMatcherConfig {
    /// The C3DR-Synth scene whose ground truth is simulated.
    pub ground_truth: PathBuf,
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
            ground_truth: PathBuf::new(),
            noise_px: 1.0,
            outlier_rate: 0.15,
            stride: 8,
            visibility_tolerance: 0.05,
        }
    }
}

impl Knobs for SimMatcherConfig {
    fn check(&self) -> Result<(), FieldError> {
        require_ground_truth(&self.ground_truth)?;
        non_negative("noise_px", self.noise_px)?;
        unit("outlier_rate", self.outlier_rate)?;
        positive("stride", self.stride.into())?;
        non_negative("visibility_tolerance", self.visibility_tolerance)
    }
}

pub(crate) fn register(reg: &mut BackendRegistry) {
    reg.register(
        Entry::new::<SimMatcherConfig, _>(
            Role::Match,
            crate::NAME,
            "simulated MASt3R: true correspondences from a C3DR-Synth scene's ground truth, with noise and outliers",
            &["ground_truth"],
            |c| Ok(Built::Match(Arc::new(SimMatcher { cfg: c }))),
        )
        .simulated(),
    );
}

/// The simulated matcher: correspondences from the ground-truth pose, with noise and outliers.
pub struct SimMatcher {
    /// Its knobs.
    pub cfg: SimMatcherConfig,
}

impl Matcher for SimMatcher {
    fn name(&self) -> &str {
        "sim-match"
    }

    /// It works from the rendering's depth and pose, not its pixels.
    fn uses_images(&self) -> bool {
        false
    }

    fn match_pair(
        &self,
        _a: &Image,
        _b: &Image,
        _mask_b: Option<&Mask>,
    ) -> Result<Vec<PixelMatch>, BackendError> {
        Err(fail(
            "sim-match",
            "the simulated matcher needs the rendering's depth and pose (match_views)",
        ))
    }

    fn match_views(&self, req: &MatchRequest<'_>) -> Result<Vec<Vec<PixelMatch>>, BackendError> {
        let scene = scene(&self.cfg.ground_truth)?;
        let (gid, _) =
            object_under(&scene, req.object_frame, req.object_mask)?.ok_or_else(|| {
                fail(
                    "sim-match",
                    "the object's mask covers no ground-truth object",
                )
            })?;
        let o = scene
            .gt
            .objects
            .iter()
            .find(|o| o.id == gid)
            .ok_or_else(|| fail("sim-match", format!("unknown ground-truth id {gid}")))?;
        let truth = model_world(&scene).compose(&o.pose.to_sim3());
        // One random stream per iteration, drawn view after view.
        let mut rng = ChaCha8Rng::seed_from_u64(req.seed);
        Ok(req
            .pairs
            .iter()
            .map(|p| {
                simulate(
                    &self.cfg,
                    p.camera,
                    p.real_depth,
                    p.rendered_depth,
                    &req.pose,
                    &truth,
                    &mut rng,
                )
            })
            .collect())
    }
}

/// Matches for one view: every `stride`-th rendered pixel, moved by the true correction
/// `truth ∘ current⁻¹`, kept where the real depth sees it (within `visibility_tolerance`), with
/// pixel noise and a fraction of random outliers.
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
