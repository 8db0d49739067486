//! MuJoCo settle test: the prediction's own `sim/scene.xml` (written by `export.sim`) and the
//! ground truth's, exported the same way (`ras-simready`), simulated for `settle_seconds` in
//! MuJoCo through `scripts/sim_check.py` (embedded here, run with `python3` or `RAS_PYTHON`).
//!
//! Like the rapier test in [`crate::settle`] it collides the predicted geometry (there: the
//! convex hulls of each mesh's connected components, unit density); this one collides the
//! exported convex decomposition with the exported masses and friction, in the simulator users
//! will load. It runs only when the prediction has `sim/scene.xml`; where Python or the `mujoco`
//! package is missing the report says so (`available: false`) instead of failing the
//! evaluation. Ground-truth objects hung on or built into walls are static, like the
//! prediction's `attached_to` / `embedded_in` objects.
//!
//! The ground truth's figures depend on nothing the prediction gives, but exporting it (a
//! convex decomposition of every object) is most of an evaluation's time: about 35 s of a hard
//! scene's 50 s on 2 cores. A [`FigureStore`] (see [`crate::gt_figures`]) keeps them between
//! evaluations under a key of the ground truth's content, the export settings, the check
//! script and the simulator's version, so a bench that scores several graphs on one scene, or
//! a re-evaluation, exports it once. [`GROUND_TRUTH_SETTLE_VERSION`] is part of the key: bump
//! it whenever the export or the figures change for the same inputs.

use std::path::Path;
use std::process::Command;

use serde::{Deserialize, Serialize};

pub use crate::gt_figures::FigureStore;
use crate::gt_figures::{load_json, save_json, KeyHasher};

const SCRIPT: &str = include_str!("../../../scripts/sim_check.py");

/// Settle numbers of one scene in MuJoCo.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MujocoScene {
    /// Bodies MuJoCo let move (not static wall-mounted ones).
    pub dynamic_bodies: usize,
    /// Largest centre-of-mass displacement (metres).
    pub max_displacement: f64,
    /// Mean centre-of-mass displacement (metres).
    pub mean_displacement: f64,
    /// Largest tilt of a body's up direction (degrees).
    pub max_tilt_degrees: f64,
    /// Share of dynamic bodies that moved more than 1 cm (0..1; `None` from a script that
    /// does not report it).
    pub moved_share: Option<f64>,
    /// Objects over the limits (2 cm, 5°).
    pub over_limits: Vec<String>,
    /// Compile-time plus run-time MuJoCo warnings.
    pub warnings: usize,
}

/// The MuJoCo settle column: the prediction's and the ground truth's scenes side by side, so a
/// displacement reads against what the ground truth's own export does in the same simulator.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct MujocoReport {
    /// False when the test did not run (no `sim/scene.xml`, no Python or no `mujoco`); `note` says why.
    pub available: bool,
    /// Simulated seconds ([`crate::EvalOptions::settle_seconds`]).
    pub seconds: f64,
    /// The prediction's `sim/` export, when it ran.
    pub prediction: Option<MujocoScene>,
    /// The ground truth exported by `ras-simready` the same way, when it ran.
    pub ground_truth: Option<MujocoScene>,
    /// Whether `ground_truth` came from a [`FigureStore`] (an earlier evaluation of the same
    /// ground-truth content with the same settings and simulator) instead of being simulated now.
    #[serde(default)]
    pub ground_truth_cached: bool,
    /// Why the test did not run, or what failed.
    pub note: Option<String>,
}

/// Bumped whenever the ground-truth export or its settle figures change for the same inputs
/// (part of the [`FigureStore`] key).
pub const GROUND_TRUTH_SETTLE_VERSION: u32 = 1;

/// The store key of the ground truth's settle figures: its content (`digest`, from
/// [`crate::gt_figures::ground_truth_digest`]), the export settings, the check script and
/// `simulator` (the version string the script reports, e.g. `mujoco 3.3.0`).
pub fn ground_truth_key(
    digest: &[u8; 32],
    settings: &ras_simready::ExportSettings,
    seconds: f64,
    simulator: &str,
) -> [u8; 32] {
    let mut h = KeyHasher::new("mujoco settle");
    h.part(&GROUND_TRUTH_SETTLE_VERSION.to_le_bytes())
        .part(digest)
        .json(settings)
        .part(&seconds.to_le_bytes())
        .part(simulator.as_bytes())
        .part(SCRIPT.as_bytes());
    h.finish()
}

impl MujocoReport {
    /// A report of a test that did not run, with the reason (`available: false`).
    pub fn not_run(note: impl Into<String>) -> Self {
        MujocoReport {
            note: Some(note.into()),
            ..Default::default()
        }
    }
}

fn python() -> String {
    std::env::var("RAS_PYTHON").unwrap_or_else(|_| "python3".into())
}

/// Runs the check script on `sim_dir`: the scene's figures and the simulator's version string.
fn run_check(sim_dir: &Path, seconds: f64, work: &Path) -> Result<(MujocoScene, String), String> {
    let script = work.join("sim_check.py");
    if !script.exists() {
        std::fs::write(&script, SCRIPT).map_err(|e| e.to_string())?;
    }
    let out_json = work.join(format!(
        "{}.json",
        sim_dir
            .file_name()
            .and_then(|n| n.to_str())
            .unwrap_or("sim")
    ));
    let out = Command::new(python())
        .arg(&script)
        .args(["mujoco"])
        .arg(sim_dir)
        .args(["--seconds", &seconds.to_string(), "--json"])
        .arg(&out_json)
        .output()
        .map_err(|e| format!("cannot run {}: {e}", python()))?;
    if !out.status.success() {
        return Err(String::from_utf8_lossy(&out.stderr).trim().to_string());
    }
    let text = std::fs::read_to_string(&out_json).map_err(|e| e.to_string())?;
    let j: serde_json::Value = serde_json::from_str(&text).map_err(|e| e.to_string())?;
    let m = &j["mujoco"];
    if let Some(u) = m["unavailable"].as_str().or(m["error"].as_str()) {
        return Err(u.to_string());
    }
    let simulator = m["simulator"]
        .as_str()
        .unwrap_or("mujoco (version unknown)");
    let runtime: u64 = m["runtime_warnings"]
        .as_object()
        .map(|o| o.values().filter_map(|v| v.as_u64()).sum())
        .unwrap_or(0);
    let scene = MujocoScene {
        dynamic_bodies: m["dynamic_bodies"].as_u64().unwrap_or(0) as usize,
        max_displacement: m["max_displacement"].as_f64().unwrap_or(f64::NAN),
        mean_displacement: m["mean_displacement"].as_f64().unwrap_or(f64::NAN),
        max_tilt_degrees: m["max_tilt_degrees"].as_f64().unwrap_or(f64::NAN),
        moved_share: m["moved_share"].as_f64(),
        over_limits: m["over_limits"]
            .as_array()
            .map(|a| {
                a.iter()
                    .filter_map(|v| v.as_str().map(String::from))
                    .collect()
            })
            .unwrap_or_default(),
        warnings: m["warnings"].as_array().map_or(0, Vec::len) + runtime as usize,
    };
    Ok((scene, simulator.to_string()))
}

/// Exports the ground-truth scene with `settings` into `dir`.
pub fn export_ground_truth(
    gt: &ras_synth::loader::LoadedScene,
    settings: &ras_simready::ExportSettings,
    dir: &Path,
) -> Result<(), String> {
    let poses = gt.poses();
    let objects: Vec<ras_simready::ObjectInput<'_>> = gt
        .gt
        .objects
        .iter()
        .zip(&gt.meshes)
        .zip(&poses)
        .map(|((o, m), p)| ras_simready::ObjectInput {
            id: o.id as usize,
            label: &o.label,
            mesh: m,
            pose: *p,
            fixed: o.mount == "wall" || o.mount == "embedded",
            material: None,
        })
        .collect();
    let room = ras_simready::RoomInput {
        walls: gt
            .gt
            .room
            .walls
            .iter()
            .map(|w| (w.normal, w.offset))
            .collect(),
    };
    let scene = ras_simready::build(&objects, &room, settings, dir).map_err(|e| e.to_string())?;
    for (rel, bytes) in ras_simready::write_files(&scene) {
        let p = dir.join(rel);
        if let Some(parent) = p.parent() {
            std::fs::create_dir_all(parent).map_err(|e| e.to_string())?;
        }
        std::fs::write(&p, bytes).map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// The MuJoCo settle test of a prediction folder and its ground truth. The ground truth's
/// figures come from `store` when it has them for this content, and are saved there otherwise.
pub fn settle(
    pred_dir: &Path,
    gt: &ras_synth::loader::LoadedScene,
    gt_digest: &[u8; 32],
    seconds: f64,
    store: Option<&dyn FigureStore>,
) -> MujocoReport {
    let sim = pred_dir.join("sim");
    if !sim.join("scene.xml").exists() {
        return MujocoReport::not_run(
            "the prediction has no sim/scene.xml (graph without export.sim)",
        );
    }
    let work = match tempfile::tempdir() {
        Ok(w) => w,
        Err(e) => return MujocoReport::not_run(format!("no temporary folder: {e}")),
    };
    let (prediction, simulator) = match run_check(&sim, seconds, work.path()) {
        Ok(p) => p,
        Err(e) => return MujocoReport::not_run(format!("MuJoCo check unavailable: {e}")),
    };
    let settings = ras_simready::ExportSettings::default();
    let key = ground_truth_key(gt_digest, &settings, seconds, &simulator);
    let stored: Option<MujocoScene> = load_json(store, &key);
    let (ground_truth, cached, note) = match stored {
        Some(g) => (Some(g), true, None),
        None => {
            let started = std::time::Instant::now();
            let gt_dir = work.path().join("gt-sim");
            match export_ground_truth(gt, &settings, &gt_dir)
                .and_then(|_| run_check(&gt_dir, seconds, work.path()))
            {
                Ok((g, _)) => {
                    save_json(store, &key, &g, started.elapsed().as_secs_f64());
                    (Some(g), false, None)
                }
                Err(e) => (
                    None,
                    false,
                    Some(format!("ground-truth settle failed: {e}")),
                ),
            }
        }
    };
    MujocoReport {
        available: true,
        seconds,
        prediction: Some(prediction),
        ground_truth,
        ground_truth_cached: cached,
        note,
    }
}
