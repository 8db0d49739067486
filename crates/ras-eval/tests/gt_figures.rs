//! The ground truth's reference figures (renders, sampling floor, MuJoCo settle) kept in a
//! store: a warm evaluation reports exactly what a cold one does, and any change to the
//! ground truth's content misses.

mod common;

use common::small_opts as opts;

use std::time::Instant;

use common::{write_prediction, PredSpec};
use ras_eval::gt_figures::{ground_truth_digest, FigureStore, MemoryFigureStore};
use ras_eval::{evaluate_loaded_with, evaluate_with, EvalOptions, EvalReport};
use ras_synth::Preset;

/// The report as JSON without what may differ between a cold and a warm run: timings and the
/// flags saying where the reference figures came from.
fn figures(r: &EvalReport) -> serde_json::Value {
    let mut j = serde_json::to_value(r).unwrap();
    let o = j.as_object_mut().unwrap();
    o.remove("eval_seconds");
    o.remove("eval_stage_seconds");
    o["visual"]
        .as_object_mut()
        .unwrap()
        .remove("ground_truth_cached");
    o["geometric"]["scene"]["sampling_floor"]
        .as_object_mut()
        .unwrap()
        .remove("cached");
    o["mujoco"]
        .as_object_mut()
        .unwrap()
        .remove("ground_truth_cached");
    j
}

#[test]
fn a_warm_evaluation_reports_exactly_what_a_cold_one_does() {
    let tmp = tempfile::tempdir().unwrap();
    let (gt, pred) = (tmp.path().join("gt"), tmp.path().join("pred"));
    common::synth_scene_seeded(&gt, 2, Preset::Small);
    write_prediction(&gt, &pred, &PredSpec::default());
    let store = MemoryFigureStore::default();
    let cold = evaluate_with(&pred, &gt, &opts(), Some(&store)).unwrap();
    assert!(!cold.geometric.scene.sampling_floor.cached);
    assert!(!cold.visual.ground_truth_cached);
    let kept = store.len();
    assert!(kept >= 1, "the cold run keeps the floor at least");
    let warm = evaluate_with(&pred, &gt, &opts(), Some(&store)).unwrap();
    assert!(warm.geometric.scene.sampling_floor.cached);
    if cold.visual.available {
        assert!(warm.visual.ground_truth_cached);
        assert_eq!(
            warm.visual.renders.as_ref().unwrap().ground_truth,
            cold.visual.renders.as_ref().unwrap().ground_truth,
            "stored renders come back bit for bit"
        );
    }
    assert_eq!(store.len(), kept, "a warm run adds nothing");
    assert_eq!(figures(&cold), figures(&warm));
    // Without a store: the same figures again, nothing cached.
    let none = evaluate_with(&pred, &gt, &opts(), None).unwrap();
    assert!(!none.geometric.scene.sampling_floor.cached);
    assert_eq!(figures(&cold), figures(&none));
}

#[test]
fn changing_the_ground_truth_or_the_settings_misses() {
    let tmp = tempfile::tempdir().unwrap();
    let (gt_dir, pred_dir) = (tmp.path().join("gt"), tmp.path().join("pred"));
    common::synth_scene_seeded(&gt_dir, 4, Preset::Small);
    write_prediction(&gt_dir, &pred_dir, &PredSpec::default());
    let gt = ras_synth::load_scene(&gt_dir).unwrap();
    let pred = ras_eval::prediction::load_prediction(&pred_dir).unwrap();
    let store = MemoryFigureStore::default();
    let store: &dyn FigureStore = &store;
    let run = |gt: &ras_synth::loader::LoadedScene, o: &EvalOptions| {
        let d = ground_truth_digest(gt);
        evaluate_loaded_with(&pred, gt, o, Instant::now(), Some((store, &d))).unwrap()
    };
    let first = run(&gt, &opts());
    assert!(!first.geometric.scene.sampling_floor.cached);
    assert!(run(&gt, &opts()).geometric.scene.sampling_floor.cached);

    // One object moved by 5 cm: new content, new floor, new renders.
    let mut moved = gt.clone();
    moved.gt.objects[0].pose.translation[0] += 0.05;
    assert_ne!(ground_truth_digest(&moved), ground_truth_digest(&gt));
    let r = run(&moved, &opts());
    assert!(!r.geometric.scene.sampling_floor.cached);
    assert!(!r.visual.ground_truth_cached);

    // One vertex of one mesh nudged: the digest sees mesh content, not only poses.
    let mut reshaped = gt.clone();
    reshaped.meshes[0].positions[0][1] += 1e-3;
    assert_ne!(ground_truth_digest(&reshaped), ground_truth_digest(&gt));

    // Other sample counts or another render size: their own entries.
    let more = EvalOptions {
        scene_samples: opts().scene_samples + 1,
        ..opts()
    };
    assert!(!run(&gt, &more).geometric.scene.sampling_floor.cached);
    let larger = EvalOptions {
        render_width: 128,
        render_height: 96,
        ..opts()
    };
    let r = run(&gt, &larger);
    assert!(r.geometric.scene.sampling_floor.cached);
    assert!(!r.visual.ground_truth_cached);
}

#[test]
fn the_settle_key_holds_the_settings_the_simulator_and_the_content() {
    let tmp = tempfile::tempdir().unwrap();
    let gt_dir = tmp.path().join("gt");
    common::synth_scene_seeded(&gt_dir, 0, Preset::Small);
    let gt = ras_synth::load_scene(&gt_dir).unwrap();
    let d = ground_truth_digest(&gt);
    let s = ras_simready::ExportSettings::default();
    let key = |d: &[u8; 32], s: &ras_simready::ExportSettings, secs: f64, sim: &str| {
        ras_eval::mujoco::ground_truth_key(d, s, secs, sim)
    };
    let base = key(&d, &s, 2.0, "mujoco 3.3.0");
    assert_eq!(base, key(&d, &s, 2.0, "mujoco 3.3.0"));
    assert_ne!(base, key(&d, &s, 1.0, "mujoco 3.3.0"));
    assert_ne!(base, key(&d, &s, 2.0, "mujoco 3.3.1"));
    let mut finer = s.clone();
    finer.hulls.resolution *= 2;
    assert_ne!(base, key(&d, &finer, 2.0, "mujoco 3.3.0"));
    let mut other = d;
    other[0] ^= 1;
    assert_ne!(base, key(&other, &s, 2.0, "mujoco 3.3.0"));
}
