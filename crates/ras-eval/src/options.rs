//! Evaluation settings. Defaults follow the C3DR protocol; tests shrink sample counts and
//! render sizes so they run in seconds.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::align::AlignOptions;
use crate::error::EvalError;

/// Settings of one evaluation ([`crate::evaluate`]); written back into the report so a number
/// carries the settings it was measured with. Missing fields take the C3DR defaults; ranges are
/// checked before any work starts.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct EvalOptions {
    /// Surface samples over each whole scene (MonoSDF: 200k).
    pub scene_samples: usize,
    /// Surface samples per object for per-object geometry and plausibility checks.
    pub object_samples: usize,
    /// F-score distance threshold in metres (MonoSDF: 5 cm).
    pub fscore_threshold: f64,
    /// Instance match radius floor: centre distance < max(this, half GT bbox diagonal).
    pub match_min_distance: f64,
    /// Seed of every sampling stream (see [`crate::sampling::stream_seed`]): same seed, same numbers.
    pub seed: u64,
    /// Prediction → ground-truth alignment (see [`crate::align`]).
    pub align: AlignOptions,
    /// Render every n-th ground-truth camera for the visual metrics.
    pub view_stride: usize,
    /// Render size; 0 = the cameras' own intrinsics size (intrinsics are rescaled otherwise).
    pub render_width: u32,
    /// Render height; 0 = the cameras' own (see `render_width`).
    pub render_height: u32,
    /// Compute the visual metrics (needs a GPU adapter; reported unavailable without one).
    pub visual: bool,
    /// Also render the prediction *before* alignment and report `psnr_unaligned` /
    /// `ssim_unaligned`. A diagnostic of what the alignment contributes, off by default: it
    /// is a third render pass and a second SSIM pass, about a third of the evaluation's time.
    pub unaligned_visual: bool,
    /// Run the rigid-body settle test (needs the `physics` feature).
    pub settle: bool,
    /// Simulated seconds of the settle test (0..=60).
    pub settle_seconds: f64,
    /// Category names from the caller; overrides a `categories.*` file in the prediction.
    pub categories: Option<Vec<String>>,
    /// Optional ONNX exports for LPIPS / MUSIQ (contracts in `ras_backends::perceptual_onnx`).
    pub lpips_onnx: Option<PathBuf>,
    /// MUSIQ ONNX export (see `lpips_onnx`).
    pub musiq_onnx: Option<PathBuf>,
    /// The SSIM convention (a statement for the report, not a setting: read back, it is
    /// always the implemented one).
    #[serde(skip_deserializing)]
    pub ssim_convention: String,
    /// How PSNR is computed and averaged (a statement, like `ssim_convention`).
    #[serde(skip_deserializing)]
    pub psnr_convention: String,
}

/// What [`ras_geometry::metrics::ssim`] computes, as written into every report.
pub const SSIM_CONVENTION: &str = "Wang et al. 2004 on 8-bit RGB: Gaussian window sigma = 1.5, 11x11 (truncate 3.5), K1 = 0.01, K2 = 0.03, data range 255, population covariances, per channel then averaged, 5-pixel border cropped; equals skimage structural_similarity(gaussian_weights=True, sigma=1.5, use_sample_covariance=False, data_range=255, channel_axis=-1); mean over views";

/// What [`crate::visual::image_metrics`] computes for PSNR.
pub const PSNR_CONVENTION: &str = "10 log10(255^2 / MSE) over all RGB values of a view, capped at 100 dB per view, mean over views";

impl Default for EvalOptions {
    fn default() -> Self {
        EvalOptions {
            scene_samples: 200_000,
            object_samples: 20_000,
            fscore_threshold: 0.05,
            match_min_distance: 0.5,
            seed: 0,
            align: AlignOptions::default(),
            view_stride: 10,
            render_width: 0,
            render_height: 0,
            visual: true,
            unaligned_visual: false,
            settle: true,
            settle_seconds: 2.0,
            categories: None,
            lpips_onnx: None,
            musiq_onnx: None,
            ssim_convention: SSIM_CONVENTION.into(),
            psnr_convention: PSNR_CONVENTION.into(),
        }
    }
}

impl EvalOptions {
    /// Small settings for tests and smoke runs (seconds, not minutes).
    pub fn fast() -> Self {
        EvalOptions {
            scene_samples: 20_000,
            object_samples: 3_000,
            align: AlignOptions {
                icp_samples: 5_000,
                ..AlignOptions::default()
            },
            view_stride: 40,
            render_width: 160,
            render_height: 120,
            settle_seconds: 1.0,
            ..EvalOptions::default()
        }
    }

    pub(crate) fn validate(&self) -> Result<(), EvalError> {
        let bad = |name, reason: &str| {
            Err(EvalError::Option {
                name,
                reason: reason.into(),
            })
        };
        if self.scene_samples == 0 {
            return bad("scene_samples", "must be > 0");
        }
        if self.object_samples == 0 {
            return bad("object_samples", "must be > 0");
        }
        if !(self.fscore_threshold.is_finite() && self.fscore_threshold > 0.0) {
            return bad("fscore_threshold", "must be positive");
        }
        if !(self.match_min_distance.is_finite() && self.match_min_distance >= 0.0) {
            return bad("match_min_distance", "must be >= 0");
        }
        if self.view_stride == 0 {
            return bad("view_stride", "must be > 0");
        }
        if !(self.settle_seconds.is_finite() && (0.0..=60.0).contains(&self.settle_seconds)) {
            return bad("settle_seconds", "must be in 0..=60");
        }
        if !(self.align.icp_max_distance.is_finite() && self.align.icp_max_distance > 0.0) {
            return bad("align.icp_max_distance", "must be positive");
        }
        Ok(())
    }
}
