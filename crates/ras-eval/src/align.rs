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
//! **Yaw ambiguity.** The room frame is defined only up to a multiple of 90° of yaw (its walls
//! are axis-aligned, so `refine.room_frame` may legitimately come out rotated by 90°, 180° or
//! 270°). A local method started in the wrong quadrant pairs the wrong chairs and books and
//! never recovers, so every hypothesis is tried:
//!
//! 1. For each yaw `k · 90°` about z: a coarse similarity that rotates by that yaw and matches
//!    the centroid and RMS radius of the two surface samples.
//! 2. In that frame, label-consistent Hungarian matching of object centres (a predicted
//!    object pairs only with a ground-truth object of its label or a synonym), then Umeyama
//!    with scale (proper rotations only: the SVD determinant correction excludes reflections).
//!    Re-matching with the usual distance limit and refitting drops wrong seed pairs.
//! 3. A short similarity ICP of subsampled surface points from the best of those.
//! 4. The hypothesis with the lowest symmetric Chamfer distance wins and is refined by full
//!    ICP. Each step is kept only if it lowers the Chamfer distance, and the identity is a
//!    candidate too, so a degenerate fit can never make the alignment worse than none.
//!
//! The report says which yaw won and what every hypothesis scored.

use nalgebra::{Point3, UnitQuaternion, Vector3};
use ras_geometry::icp::{icp, IcpMethod, IcpParams};
use ras_geometry::spatial_index::KdTree;
use ras_geometry::umeyama::umeyama;
use ras_scene::Sim3;
use rayon::prelude::*;
use serde::Serialize;

use crate::error::EvalError;
use crate::report::PoseOut;
use crate::sampling::Samples;
use crate::textual::{match_instances, GtInstance, InstancePair, PredInstance};

/// Alignment settings (part of [`crate::EvalOptions`]).
#[derive(Clone, Debug, PartialEq, Serialize, serde::Deserialize)]
#[serde(default)]
pub struct AlignOptions {
    /// Off: the identity transform (metrics in the prediction's own frame, as if it were the GT world).
    pub enabled: bool,
    /// Try the four 90° yaw hypotheses (off: only the prediction's own yaw).
    pub yaw_search: bool,
    /// Samples per side used by ICP and by the accept/reject Chamfer test.
    pub icp_samples: usize,
    /// ICP correspondence cut-off (metres): pairs farther apart are ignored, so clutter the other side lacks does not drag the fit.
    pub icp_max_distance: f64,
    /// ICP iteration cap of the final refinement (the per-hypothesis screening ICP runs shorter).
    pub icp_iterations: usize,
}

impl Default for AlignOptions {
    fn default() -> Self {
        AlignOptions {
            enabled: true,
            yaw_search: true,
            icp_samples: 20_000,
            icp_max_distance: 0.3,
            icp_iterations: 40,
        }
    }
}

/// One yaw hypothesis as tried.
#[derive(Clone, Debug, Serialize)]
pub struct YawHypothesis {
    /// Rotation about +z (0, 90, 180 or 270) applied to the prediction before fitting.
    pub yaw_degrees: u32,
    /// Label-consistent centre matches of its Umeyama fit (0 when the fit was not possible).
    pub centre_matches: usize,
    /// Best step: `identity`, `coarse`, `umeyama` or `icp` (the short screening ICP).
    pub step: String,
    /// Symmetric Chamfer distance of the subsamples after its best step.
    pub chamfer: f64,
}

/// What the alignment did (`alignment` in the report).
#[derive(Clone, Debug, Serialize)]
pub struct AlignmentReport {
    /// `identity`, or `yaw<deg>:` followed by the steps kept (`coarse`, `umeyama`, `icp`).
    pub method: String,
    /// Prediction room frame → ground-truth world.
    pub transform: PoseOut,
    /// The yaw hypothesis (degrees about z, applied to the prediction) that won.
    pub yaw_degrees: u32,
    /// Every hypothesis tried, in yaw order (the evidence for `yaw_degrees`).
    pub hypotheses: Vec<YawHypothesis>,
    /// Object-centre matches the winning Umeyama fit used (0 when it was not used).
    pub centre_matches: usize,
    /// Whether the Umeyama centre fit lowered the Chamfer distance and was kept.
    pub umeyama_accepted: bool,
    /// Whether the ICP refinement lowered the Chamfer distance and was kept.
    pub icp_accepted: bool,
    /// ICP iterations the final refinement ran.
    pub icp_iterations: usize,
    /// Final ICP residual (metres); `None` when ICP did not run.
    pub icp_rmse: Option<f64>,
    /// Chamfer (subsampled) before any alignment and with the final transform.
    pub chamfer_identity: f64,
    /// Chamfer (subsampled, metres) with the final transform: never above `chamfer_identity`, since a step is kept only when it lowers it.
    pub chamfer_final: f64,
    /// Why a step was skipped, when one was.
    pub notes: Vec<String>,
}

fn every_for(s: &Samples, n: usize) -> Samples {
    s.every(s.len().div_ceil(n.max(1)))
}

/// Symmetric Chamfer distance between `src` mapped by a transform and a fixed target.
struct ChamferProbe<'a> {
    dst: &'a [Point3<f32>],
    dst_tree: KdTree,
}

impl ChamferProbe<'_> {
    fn chamfer(&self, src: &[Point3<f32>], t: &Sim3) -> Result<f64, EvalError> {
        let moved: Vec<Point3<f32>> = src
            .par_iter()
            .map(|p| t.apply(&p.cast::<f64>()).cast::<f32>())
            .collect();
        let tree = KdTree::new(&moved)?;
        let one = |pts: &[Point3<f32>], tree: &KdTree| -> f64 {
            pts.par_iter()
                .map(|p| {
                    tree.nearest(p)
                        .map_or(f64::INFINITY, |n| f64::from(n.distance()))
                })
                .sum::<f64>()
                / pts.len().max(1) as f64
        };
        Ok(0.5 * (one(&moved, &self.dst_tree) + one(self.dst, &tree)))
    }
}

/// Centroid and RMS radius of a point set.
fn spread(points: &[Point3<f32>]) -> (Point3<f64>, f64) {
    let n = points.len().max(1) as f64;
    let c = points
        .iter()
        .fold(Vector3::<f64>::zeros(), |a, p| a + p.coords.cast::<f64>())
        / n;
    let r = (points
        .iter()
        .map(|p| (p.coords.cast::<f64>() - c).norm_squared())
        .sum::<f64>()
        / n)
        .sqrt();
    (Point3::from(c), r)
}

fn fit(pairs: &[InstancePair], pred: &[PredInstance], gt: &[GtInstance]) -> Option<Sim3> {
    if pairs.len() < 3 {
        return None;
    }
    let src: Vec<Point3<f64>> = pairs.iter().map(|m| pred[m.pred].centre).collect();
    let dst: Vec<Point3<f64>> = pairs.iter().map(|m| gt[m.gt].centre).collect();
    umeyama(&src, &dst, true)
        .ok()
        .filter(|t| t.scale.is_finite() && t.scale > 0.0)
}

fn moved(pred: &[PredInstance], t: &Sim3) -> Vec<PredInstance> {
    pred.iter()
        .map(|p| PredInstance {
            label: p.label.clone(),
            centre: t.apply(&p.centre),
        })
        .collect()
}

/// The best transform one hypothesis found.
struct Candidate {
    t: Sim3,
    chamfer: f64,
    step: &'static str,
    centre_matches: usize,
    umeyama: bool,
}

/// Estimates the prediction → GT similarity. `pred` centres are in the prediction frame.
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
    if p.is_empty() || g.is_empty() {
        return Err(EvalError::Empty(
            "alignment needs samples on both surfaces".into(),
        ));
    }
    let probe = ChamferProbe {
        dst: &g.points,
        dst_tree: KdTree::new(&g.points)?,
    };
    let cd0 = probe.chamfer(&p.points, &Sim3::identity())?;
    let mut rep = AlignmentReport {
        method: "identity".into(),
        transform: PoseOut::from(&Sim3::identity()),
        yaw_degrees: 0,
        hypotheses: Vec::new(),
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
    let icp_params = |iterations: usize| IcpParams {
        method: IcpMethod::PointToPoint,
        with_scale: true,
        max_iterations: iterations,
        tolerance: 1e-6,
        max_correspondence_distance: opts.icp_max_distance,
    };
    // Screening ICP on a quarter of the points, with fewer iterations.
    let screen = every_for(&p, (opts.icp_samples / 4).max(500));
    let (cp, rp) = spread(&p.points);
    let (cg, rg) = spread(&g.points);
    let s0 = if rp > 0.0 && rg > 0.0 { rg / rp } else { 1.0 };
    let yaws: &[u32] = if opts.yaw_search {
        &[0, 90, 180, 270]
    } else {
        &[0]
    };
    let mut best: Option<(u32, Candidate)> = None;
    for &yaw in yaws {
        let r = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), f64::from(yaw).to_radians());
        let coarse = Sim3::new(s0, r, cg.coords - s0 * (r * cp.coords));
        let mut cands: Vec<Candidate> = Vec::new();
        if yaw == 0 {
            cands.push(Candidate {
                t: Sim3::identity(),
                chamfer: cd0,
                step: "identity",
                centre_matches: 0,
                umeyama: false,
            });
        }
        cands.push(Candidate {
            t: coarse,
            chamfer: probe.chamfer(&p.points, &coarse)?,
            step: "coarse",
            centre_matches: 0,
            umeyama: false,
        });
        // Label-consistent matches in the coarse frame, then Umeyama, then re-match with the
        // distance limit and refit (twice) to drop wrong seed pairs.
        let seed = match_instances(&moved(pred, &coarse), gt, f64::INFINITY)?;
        let mut centre_matches = 0;
        if let Some(mut t) = fit(&seed, pred, gt) {
            centre_matches = seed.len();
            for _ in 0..2 {
                let refined = match_instances(&moved(pred, &t), gt, min_match_distance)?;
                match fit(&refined, pred, gt) {
                    Some(t1) => {
                        t = t1;
                        centre_matches = refined.len();
                    }
                    None => break,
                }
            }
            cands.push(Candidate {
                t,
                chamfer: probe.chamfer(&p.points, &t)?,
                step: "umeyama",
                centre_matches,
                umeyama: true,
            });
        }
        let start = cands
            .iter()
            .min_by(|a, b| a.chamfer.total_cmp(&b.chamfer))
            .map(|c| (c.t, c.centre_matches, c.umeyama))
            .expect("at least one candidate");
        if let Ok(r) = icp(
            &screen.points,
            &g.points,
            None,
            &start.0,
            &icp_params(opts.icp_iterations.min(15)),
        ) {
            if r.transform.scale.is_finite() && r.transform.scale > 0.0 {
                cands.push(Candidate {
                    t: r.transform,
                    chamfer: probe.chamfer(&p.points, &r.transform)?,
                    step: "icp",
                    centre_matches: start.1,
                    umeyama: start.2,
                });
            }
        }
        let c = cands
            .into_iter()
            .min_by(|a, b| a.chamfer.total_cmp(&b.chamfer))
            .expect("at least one candidate");
        rep.hypotheses.push(YawHypothesis {
            yaw_degrees: yaw,
            centre_matches,
            step: c.step.into(),
            chamfer: c.chamfer,
        });
        if best.as_ref().is_none_or(|(_, b)| c.chamfer < b.chamfer) {
            best = Some((yaw, c));
        }
    }
    let (yaw, c) = best.expect("at least one hypothesis");
    let mut t_best = c.t;
    let mut cd_best = c.chamfer;
    rep.yaw_degrees = yaw;
    rep.centre_matches = if c.umeyama { c.centre_matches } else { 0 };
    rep.umeyama_accepted = c.umeyama;
    let mut steps: Vec<&str> = Vec::new();
    if c.step != "identity" {
        steps.push("coarse");
    }
    if c.umeyama {
        steps.push("umeyama");
    }
    if c.step == "icp" {
        rep.icp_accepted = true;
    }
    if c.step == "identity" && !opts.yaw_search {
        rep.notes.push("yaw search disabled by options".into());
    }
    // Full similarity ICP of surface samples from the winner.
    match icp(
        &p.points,
        &g.points,
        None,
        &t_best,
        &icp_params(opts.icp_iterations),
    ) {
        Err(e) => rep.notes.push(format!("icp failed: {e}")),
        Ok(r) => {
            rep.icp_iterations = r.iterations;
            rep.icp_rmse = Some(r.rmse);
            let cd = probe.chamfer(&p.points, &r.transform)?;
            if cd < cd_best && r.transform.scale.is_finite() && r.transform.scale > 0.0 {
                t_best = r.transform;
                cd_best = cd;
                rep.icp_accepted = true;
            } else {
                rep.notes.push(format!(
                    "full icp rejected: chamfer {cd:.4} not below {cd_best:.4}"
                ));
            }
        }
    }
    if rep.icp_accepted {
        steps.push("icp");
    }
    rep.method = if steps.is_empty() {
        "identity".into()
    } else {
        format!("yaw{yaw}:{}", steps.join("+"))
    };
    rep.transform = PoseOut::from(&t_best);
    rep.chamfer_final = cd_best;
    Ok((t_best, rep))
}
