//! Global similarity alignment of the prediction's room frame onto the ground-truth world.
//!
//! Why: monocular reconstruction cannot observe absolute scale, and the pipeline's room frame
//! is only approximately the ground-truth frame (scale from a camera-height prior, yaw from the
//! walls, origin at the room centre estimate). Scoring geometry and renders without removing
//! one global similarity would measure that gauge freedom rather than reconstruction quality;
//! aligning with a single transform for the whole scene (never per object) is the standard
//! remedy and still penalises every relative error between objects. The unaligned numbers are
//! reported too.
//!
//! Steps:
//! 1. Seed matches: label-compatible Hungarian matching of object centres with no distance
//!    limit. With ≥ 3 matches, Umeyama (with scale) on the matched centres; then re-match with
//!    the usual distance limit in the aligned frame and refit if ≥ 3 matches remain (this
//!    drops wrong seed pairs).
//! 2. Refine with similarity point-to-point ICP of predicted surface samples onto ground-truth
//!    samples (correspondences within `icp_max_distance`).
//! 3. Keep each step only if it lowers the symmetric Chamfer distance of the subsamples, so a
//!    degenerate fit (collinear centres, ICP into a wrong basin) can never make the alignment
//!    worse than the identity.

use nalgebra::Point3;
use ras_geometry::icp::{icp, IcpMethod, IcpParams};
use ras_geometry::umeyama::umeyama;
use ras_scene::Sim3;
use serde::Serialize;

use crate::error::EvalError;
use crate::geometric::compare;
use crate::report::PoseOut;
use crate::sampling::Samples;
use crate::textual::{match_instances, GtInstance, PredInstance};

/// Alignment settings (part of [`crate::EvalOptions`]).
#[derive(Clone, Debug, PartialEq, Serialize, serde::Deserialize)]
pub struct AlignOptions {
    pub enabled: bool,
    /// Samples per side used by ICP and by the accept/reject Chamfer test.
    pub icp_samples: usize,
    pub icp_max_distance: f64,
    pub icp_iterations: usize,
}

impl Default for AlignOptions {
    fn default() -> Self {
        AlignOptions {
            enabled: true,
            icp_samples: 20_000,
            icp_max_distance: 0.3,
            icp_iterations: 40,
        }
    }
}

/// What the alignment did (`alignment` in the report).
#[derive(Clone, Debug, Serialize)]
pub struct AlignmentReport {
    /// `identity`, `umeyama`, `icp` or `umeyama+icp`.
    pub method: String,
    /// Prediction room frame → ground-truth world.
    pub transform: PoseOut,
    /// Object-centre matches the Umeyama fit used (0 when it was not used).
    pub centre_matches: usize,
    pub umeyama_accepted: bool,
    pub icp_accepted: bool,
    pub icp_iterations: usize,
    pub icp_rmse: Option<f64>,
    /// Chamfer (subsampled) before any alignment and with the final transform.
    pub chamfer_identity: f64,
    pub chamfer_final: f64,
    /// Why a step was skipped, when one was.
    pub notes: Vec<String>,
}

fn every_for(s: &Samples, n: usize) -> Samples {
    s.every(s.len().div_ceil(n.max(1)))
}

/// Estimates the prediction → GT similarity. `pred_centres` are in the prediction frame.
pub fn align(
    pred: &[PredInstance],
    gt: &[GtInstance],
    pred_samples: &Samples,
    gt_samples: &Samples,
    min_match_distance: f64,
    opts: &AlignOptions,
) -> Result<(Sim3, AlignmentReport), EvalError> {
    let p = every_for(pred_samples, opts.icp_samples);
    let g = every_for(gt_samples, opts.icp_samples);
    let chamfer_of = |t: &Sim3| compare(&p.transformed(t), &g, 0.05).map(|m| m.chamfer);
    let cd0 = chamfer_of(&Sim3::identity())?;
    let mut rep = AlignmentReport {
        method: "identity".into(),
        transform: PoseOut::from(&Sim3::identity()),
        centre_matches: 0,
        umeyama_accepted: false,
        icp_accepted: false,
        icp_iterations: 0,
        icp_rmse: None,
        chamfer_identity: cd0,
        chamfer_final: cd0,
        notes: Vec::new(),
    };
    if !opts.enabled {
        rep.notes.push("alignment disabled by options".into());
        return Ok((Sim3::identity(), rep));
    }
    let mut best = Sim3::identity();
    let mut best_cd = cd0;

    // 1. Umeyama on matched centres.
    let fit = |pairs: &[crate::textual::InstancePair], pred_c: &[PredInstance]| -> Option<Sim3> {
        if pairs.len() < 3 {
            return None;
        }
        let src: Vec<Point3<f64>> = pairs.iter().map(|m| pred_c[m.pred].centre).collect();
        let dst: Vec<Point3<f64>> = pairs.iter().map(|m| gt[m.gt].centre).collect();
        umeyama(&src, &dst, true).ok()
    };
    let seed = match_instances(pred, gt, f64::INFINITY)?;
    match fit(&seed, pred) {
        None => rep.notes.push(format!(
            "umeyama skipped: {} label-compatible centre matches (need 3, non-collinear)",
            seed.len()
        )),
        Some(t0) => {
            let moved: Vec<PredInstance> = pred
                .iter()
                .map(|p| PredInstance {
                    label: p.label.clone(),
                    centre: t0.apply(&p.centre),
                })
                .collect();
            let refined = match_instances(&moved, gt, min_match_distance)?;
            let (t, used) = match fit(&refined, pred) {
                Some(t1) => (t1, refined.len()),
                None => (t0, seed.len()),
            };
            let cd = chamfer_of(&t)?;
            if cd < best_cd {
                best = t;
                best_cd = cd;
                rep.umeyama_accepted = true;
                rep.centre_matches = used;
            } else {
                rep.notes.push(format!(
                    "umeyama rejected: chamfer {cd:.4} not below {best_cd:.4}"
                ));
            }
        }
    }

    // 2. Similarity ICP of surface samples.
    let params = IcpParams {
        method: IcpMethod::PointToPoint,
        with_scale: true,
        max_iterations: opts.icp_iterations,
        tolerance: 1e-6,
        max_correspondence_distance: opts.icp_max_distance,
    };
    match icp(&p.points, &g.points, None, &best, &params) {
        Err(e) => rep.notes.push(format!("icp failed: {e}")),
        Ok(r) => {
            rep.icp_iterations = r.iterations;
            rep.icp_rmse = Some(r.rmse);
            let cd = chamfer_of(&r.transform)?;
            if cd < best_cd && r.transform.scale.is_finite() && r.transform.scale > 0.0 {
                best = r.transform;
                best_cd = cd;
                rep.icp_accepted = true;
            } else {
                rep.notes.push(format!(
                    "icp rejected: chamfer {cd:.4} not below {best_cd:.4}"
                ));
            }
        }
    }
    rep.method = match (rep.umeyama_accepted, rep.icp_accepted) {
        (true, true) => "umeyama+icp",
        (true, false) => "umeyama",
        (false, true) => "icp",
        (false, false) => "identity",
    }
    .into();
    rep.transform = PoseOut::from(&best);
    rep.chamfer_final = best_cd;
    Ok((best, rep))
}
