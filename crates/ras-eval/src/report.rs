//! The evaluation report (`ras.eval/1`) and the timing summary read from `run.json`.
//!
//! Schema (every length in metres of the ground-truth world unless stated; `null` where a
//! value cannot be computed):
//! ```json
//! { "schema": "ras.eval/3",
//!   "prediction": "/path/pred", "ground_truth": "/path/scene",
//!   "options": { EvalOptions, with "ssim_convention" and "psnr_convention" stated },
//!   "textual": {
//!     "gt_categories": 8, "category_recall": 0.875, "categories_found": [..], "categories_missed": [..],
//!     "instances": { "matched": 6, "predicted": 8, "ground_truth": 8, "precision": .., "recall": .., "f1": .. },
//!     "instances_unaligned": { same },
//!     "matches": [ { "pred_id": 1, "pred_label": "work desk", "gt_id": 3, "gt_label": "desk", "distance": 0.12 } ],
//!     "discovery": { "source": "categories.rasv", "names": 9, "distinct_concepts": 9, "recall": ..,
//!                    "srr": 0.0, "dgr": 1.125, "queries": 20, "concepts_per_query": 0.45 },
//!     "match_threshold": "centre distance < max(0.5, half GT bbox diagonal), label or synonym equal" },
//!   "geometric": {
//!     "scene": { "aligned": M, "unaligned": M, "samples": 200000,
//!                "sampling_floor": { "chamfer": 0.0016, "fscore": 1.0, "normal_consistency": 0.93, "estimate": 0.0016 },
//!                "threshold": 0.05 },
//!     "per_object": [ { "pred_id": 1, "gt_id": 3, "label": "desk", "metrics": M, "sampling_floor": .. } ],
//!     "per_object_mean": M | null }
//!     // M = { "accuracy", "completeness", "chamfer", "precision", "recall", "fscore", "normal_consistency" }
//!   "visual": { "available": true, "views": [0, 10, ..], "width": 160, "height": 120,
//!               "psnr": .., "ssim": .., "psnr_unaligned": null, "ssim_unaligned": null,
//!               // *_unaligned: before alignment, only with --unaligned-visual (null otherwise)
//!               "lpips": null, "musiq": null, "unavailable": "LPIPS/MUSIQ need ONNX model files (none configured: --lpips-onnx, --musiq-onnx)" },
//!   "physical": { "floating_gap": S, "sinking_depth": S, "support_gaps": [..], "interpenetration": S,
//!                 "interpenetration_per_object": S, "penetrating_pairs": [..], "floor_penetration": S,
//!                 "wall_penetration": S,
//!                 "canonical_tilt_degrees": S, "canonical_tilts": [..],   // the asset frame's up vs +z, not the geometry's
//!                 "settle": { "available": true, "seconds": 2,
//!                             "collider": "convex hull of each connected component of the posed mesh ...",
//!                             "displacement": S, "rotation_degrees": S,
//!                             "tip_degrees": S,     // how far each body's up direction turned: the tables' Tip column
//!                             "objects": [ { "object": 3, "label": "chair", "displacement": .., "tip_degrees": .., "parts": 5 } ],
//!                             "dynamic_bodies": 7, "moved_share": 0.0, "moving_threshold": 0.01, "note": null },
//!                 "contact_tolerance": 0.01 },   // S = { "count", "mean", "max" }; see physical.rs, settle.rs
//!   "alignment": { "method": "yaw180:coarse+umeyama+icp", "transform": { "scale", "rotation_xyzw", "translation", "matrix" },
//!                  "yaw_degrees": 180, "hypotheses": [ { "yaw_degrees": 0, "centre_matches": 5, "step": "icp", "chamfer": 0.41 }, .. ],
//!                  "centre_matches": 6, "umeyama_accepted": true, "icp_accepted": true, "icp_iterations": 12,
//!                  "icp_rmse": .., "chamfer_identity": .., "chamfer_final": .., "notes": [..] },
//!   "timings": { "graph": "graphs/replicate.yaml", "status": "ok", "total_seconds": 22.3,
//!                "per_node_type": { "asset.generate": { "runs": 8, "seconds": 3.1, "compute_seconds": 3.1 } } } | null,
//!   "mujoco": { "available": true, "seconds": 2.0, "note": null,
//!               "prediction": { "dynamic_bodies": 7, "max_displacement": .., "mean_displacement": ..,
//!                               "max_tilt_degrees": .., "moved_share": 0.14, "over_limits": [..], "warnings": 0 },
//!               "ground_truth": { same } | null,
//!               "ground_truth_cached": false },
//!   "eval_seconds": 1.9, "eval_stage_seconds": [ { "stage": "scene sampling", "seconds": 0.1 }, .. ] }
//! ```
//! `compute_seconds` counts a cached node at its original compute time (`saved_seconds`), so a
//! warm-cache rerun still reports what the method costs.

use std::collections::BTreeMap;

use ras_scene::Sim3;
use serde::Serialize;

use crate::align::AlignmentReport;
use crate::geometric::{ObjectGeometry, SceneGeometry};
use crate::options::EvalOptions;
use crate::physical::PhysicalReport;
use crate::prediction::RunFile;
use crate::textual::{DiscoveryScores, InstanceScores};
use crate::visual::VisualReport;
use ras_geometry::metrics::GeometryMetrics;

/// Version 3: the settle test collides the posed meshes (convex hulls of their connected
/// components) instead of canonical-bbox boxes and reports each body's tip; the canonical-axis
/// tilt is renamed `canonical_tilt_degrees`; MuJoCo's moved share.
/// Version 2: gap and tilt on every object, independent sample streams, yaw search, measured
/// sampling floor, per-object interpenetration, settle moved share, stage timings.
pub const SCHEMA: &str = "ras.eval/3";

/// Wall-clock seconds of one evaluation stage.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StageTime {
    /// Stage name (`scene sampling`, `alignment`, `matching`, ...).
    pub stage: String,
    /// Wall seconds.
    pub seconds: f64,
}

/// A similarity as written in reports (same layout as `scene.json` poses).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PoseOut {
    /// Uniform scale.
    pub scale: f64,
    /// Unit quaternion, `[x, y, z, w]`.
    pub rotation_xyzw: [f64; 4],
    /// Translation (metres, target frame).
    pub translation: [f64; 3],
    /// Row-major 4×4.
    pub matrix: [[f64; 4]; 4],
}

impl From<&Sim3> for PoseOut {
    fn from(p: &Sim3) -> Self {
        let q = p.rotation.coords;
        let m = p.to_matrix();
        let mut matrix = [[0.0; 4]; 4];
        for (r, row) in matrix.iter_mut().enumerate() {
            for (c, v) in row.iter_mut().enumerate() {
                *v = m[(r, c)];
            }
        }
        PoseOut {
            scale: p.scale,
            rotation_xyzw: [q.x, q.y, q.z, q.w],
            translation: [p.translation.x, p.translation.y, p.translation.z],
            matrix,
        }
    }
}

/// One accepted instance match.
#[derive(Clone, Debug, Serialize)]
pub struct MatchOut {
    /// Object id in the prediction's `scene.json`.
    pub pred_id: u64,
    /// The prediction's label.
    pub pred_label: String,
    /// Ground-truth object id.
    pub gt_id: u32,
    /// Ground-truth label.
    pub gt_label: String,
    /// Aligned centre distance (metres).
    pub distance: f64,
}

/// Textual metrics (paper Table 1, Rec and instance F1) and the discovery columns (Table 2).
#[derive(Clone, Debug, Serialize)]
pub struct TextualReport {
    /// Number of ground-truth categories.
    pub gt_categories: usize,
    /// Rec: share of GT categories named by the discovered list.
    pub category_recall: f64,
    /// GT categories that were named.
    pub categories_found: Vec<String>,
    /// GT categories that were not named.
    pub categories_missed: Vec<String>,
    /// Instance precision / recall / F1 with centres in the GT world (after alignment).
    pub instances: InstanceScores,
    /// The same in the prediction's own frame (what alignment contributed).
    pub instances_unaligned: InstanceScores,
    /// Every accepted aligned match.
    pub matches: Vec<MatchOut>,
    /// SRR / DGR of the category list.
    pub discovery: DiscoveryScores,
    /// The match rule in words (radius and label rule), so a report says what it counted.
    pub match_threshold: String,
}

/// Geometric metrics (MonoSDF protocol) of the scene and of each matched object.
#[derive(Clone, Debug, Serialize)]
pub struct GeometricReport {
    /// The whole scene, aligned and unaligned.
    pub scene: SceneGeometry,
    /// Every matched object pair, in the aligned frame.
    pub per_object: Vec<ObjectGeometry>,
    /// Mean over `per_object`; `None` without matches.
    pub per_object_mean: Option<GeometryMetrics>,
}

/// Time of one node type over a run, summed over its node runs.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct NodeTypeTime {
    /// Node runs of the type (`map` items each count).
    pub runs: usize,
    /// Wall seconds the run spent (cache lookups count as their lookup time).
    pub seconds: f64,
    /// Seconds with cached nodes counted at their original compute time.
    pub compute_seconds: f64,
}

/// The prediction run's own timing (`run.json`), per node type: the cost columns of the tables.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Timings {
    /// Graph file of the run.
    pub graph: String,
    /// The run's final status.
    pub status: String,
    /// Wall seconds of the whole run.
    pub total_seconds: f64,
    /// Per node type name.
    pub per_node_type: BTreeMap<String, NodeTypeTime>,
}

impl From<&RunFile> for Timings {
    fn from(r: &RunFile) -> Self {
        let mut per: BTreeMap<String, NodeTypeTime> = BTreeMap::new();
        for n in &r.nodes {
            let e = per.entry(n.type_name.clone()).or_default();
            e.runs += 1;
            let s = if n.seconds.is_finite() {
                n.seconds
            } else {
                0.0
            };
            e.seconds += s;
            e.compute_seconds += if n.status == "cached" {
                n.saved_seconds.filter(|v| v.is_finite()).unwrap_or(s)
            } else {
                s
            };
        }
        Timings {
            graph: r.graph.clone(),
            status: r.status.clone(),
            total_seconds: r.seconds,
            per_node_type: per,
        }
    }
}

/// The whole evaluation of one prediction (serialise with `serde_json`).
#[derive(Clone, Debug, Serialize)]
pub struct EvalReport {
    /// [`SCHEMA`].
    pub schema: String,
    /// Prediction folder, as given.
    pub prediction: String,
    /// Ground-truth scene folder, as given.
    pub ground_truth: String,
    /// The settings the numbers were measured with.
    pub options: EvalOptions,
    /// Rec, instance F1, SRR, DGR.
    pub textual: TextualReport,
    /// MonoSDF surface metrics.
    pub geometric: GeometricReport,
    /// PSNR / SSIM / LPIPS / MUSIQ.
    pub visual: VisualReport,
    /// Plausibility in the prediction's own frame.
    pub physical: PhysicalReport,
    /// The prediction → ground-truth transform and how it was found.
    pub alignment: AlignmentReport,
    /// The run's timing, when `run.json` is present.
    pub timings: Option<Timings>,
    /// Settle test of the `sim/` export in MuJoCo, beside the ground truth's (see `mujoco.rs`).
    pub mujoco: crate::mujoco::MujocoReport,
    /// Wall seconds of this evaluation.
    pub eval_seconds: f64,
    /// Where the evaluation's time went, stage by stage.
    pub eval_stage_seconds: Vec<StageTime>,
}
