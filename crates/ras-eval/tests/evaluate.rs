//! End-to-end: a prediction equal to the ground truth up to a known similarity must score
//! perfectly after alignment, and the alignment must recover that similarity.

mod common;

use ras_eval::{evaluate, EvalOptions};

#[test]
fn ground_truth_through_a_similarity_scores_perfectly() {
    let tmp = tempfile::tempdir().unwrap();
    let (gt, pred) = (tmp.path().join("gt"), tmp.path().join("pred"));
    common::synth_scene(&gt);
    common::gt_as_prediction(&gt, &pred, &[], &[]);
    let opts = EvalOptions {
        view_stride: 6,
        ..EvalOptions::fast()
    };
    let r = evaluate(&pred, &gt, &opts).unwrap();
    let json = serde_json::to_value(&r).unwrap();
    assert_eq!(json["schema"], "ras.eval/3");

    // Alignment recovers room -> world = world_to_room⁻¹ (scale 1 / 1.25).
    let a = &r.alignment;
    assert!((a.transform.scale - 0.8).abs() < 0.01, "{a:?}");
    assert!(a.chamfer_final < a.chamfer_identity);

    assert_eq!(r.textual.category_recall, 1.0);
    assert_eq!(r.textual.instances.f1, 1.0, "{:?}", r.textual);
    let g = &r.geometric.scene.aligned;
    assert!(g.fscore > 0.99, "{g:?}");
    assert!(
        g.chamfer < 1.2 * r.geometric.scene.sampling_floor.chamfer,
        "{g:?} vs floor {:?}",
        r.geometric.scene.sampling_floor
    );
    // NC is limited by sampling density too: on parts thinner than the sample spacing (door
    // frames, shelf boards) a sample's nearest neighbour can lie on a perpendicular face.
    assert!(g.normal_consistency > 0.75, "{g:?}");
    assert!(r.geometric.scene.unaligned.chamfer > 10.0 * g.chamfer);
    assert_eq!(r.geometric.per_object.len(), r.textual.instances.matched);

    // Ground truth rests exactly on its supporters (within the generator's 1 mm), scaled by 1.25.
    let p = &r.physical;
    assert!(p.floating_gap.max < 0.005, "{:?}", p.support_gaps);
    assert!(p.floor_penetration.max < 0.005);
    assert!(p.canonical_tilt_degrees.max < 0.1);

    if r.visual.available {
        assert!(r.visual.psnr.unwrap() > 30.0, "{:?}", r.visual);
        assert!(r.visual.ssim.unwrap() > 0.9, "{:?}", r.visual);
    }
    assert!(r.visual.lpips.is_none() && json["visual"]["lpips"].is_null());

    let t = r.timings.as_ref().unwrap();
    assert_eq!(t.total_seconds, 3.5);
    let ag = &t.per_node_type["asset.generate"];
    assert_eq!(ag.runs, 2);
    assert!((ag.compute_seconds - 3.0).abs() < 1e-9);
}

#[test]
fn a_wrong_label_and_a_missed_object_give_the_exact_f1() {
    let tmp = tempfile::tempdir().unwrap();
    let (gt, pred) = (tmp.path().join("gt"), tmp.path().join("pred"));
    common::synth_scene(&gt);
    let n = ras_synth::load_scene(&gt).unwrap().gt.objects.len();
    // Drop object 0, rename object 1 to a label no GT category has.
    common::gt_as_prediction(&gt, &pred, &[0], &[(1, "spaceship")]);
    let opts = EvalOptions {
        visual: false,
        ..EvalOptions::fast()
    };
    let r = evaluate(&pred, &gt, &opts).unwrap();
    // matched = n - 2, predicted = n - 1, GT = n.
    let (m, p, g) = ((n - 2) as f64, (n - 1) as f64, n as f64);
    let expected = 2.0 * (m / p) * (m / g) / (m / p + m / g);
    assert_eq!(r.textual.instances.matched, n - 2);
    assert!(
        (r.textual.instances.f1 - expected).abs() < 1e-12,
        "{:?}",
        r.textual.instances
    );
    assert!(r.textual.discovery.names > 0);
}

#[test]
fn bad_inputs_are_errors_not_panics() {
    let tmp = tempfile::tempdir().unwrap();
    assert!(evaluate(tmp.path(), tmp.path(), &EvalOptions::fast()).is_err());
    std::fs::write(tmp.path().join("scene.json"), b"{\"objects\": [{\"id\": 1, \"label\": \"x\", \"file\": \"../../etc/passwd\", \"pose\": {\"scale\": 1, \"rotation_xyzw\": [0,0,0,1], \"translation\": [0,0,0]}}]}").unwrap();
    let e = evaluate(tmp.path(), tmp.path(), &EvalOptions::fast()).unwrap_err();
    assert!(e.to_string().contains("relative"), "{e}");
    let bad = EvalOptions {
        scene_samples: 0,
        ..EvalOptions::fast()
    };
    assert!(evaluate(tmp.path(), tmp.path(), &bad).is_err());
}

/// LPIPS and MUSIQ through the ONNX backends, on the tiny fixture exports of
/// scripts/make_onnx_fixtures.py (LPIPS = red-channel mean squared difference in [-1, 1],
/// MUSIQ = 100 · mean red in [0, 1]); a model with the wrong signature is reported, not fatal.
#[test]
fn lpips_and_musiq_run_through_configured_onnx_models() {
    let tmp = tempfile::tempdir().unwrap();
    let (gt, pred, fx) = (
        tmp.path().join("gt"),
        tmp.path().join("pred"),
        tmp.path().join("fx"),
    );
    let script = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../scripts/make_onnx_fixtures.py");
    let out = std::process::Command::new("python3")
        .arg(&script)
        .arg(&fx)
        .output()
        .expect("python3 is required to generate ONNX fixtures");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    common::synth_scene(&gt);
    common::gt_as_prediction(&gt, &pred, &[], &[]);
    let mut opts = EvalOptions {
        view_stride: 12,
        lpips_onnx: Some(fx.join("lpips.onnx")),
        musiq_onnx: Some(fx.join("musiq.onnx")),
        ..EvalOptions::fast()
    };
    let r = evaluate(&pred, &gt, &opts).unwrap();
    assert!(r.visual.available, "{:?}", r.visual);
    let (lpips, musiq) = (r.visual.lpips.unwrap(), r.visual.musiq.unwrap());
    assert!(r.visual.unavailable.is_none(), "{:?}", r.visual.unavailable);
    // Ground truth as the prediction renders (almost) identically after alignment.
    assert!((0.0..0.01).contains(&lpips), "{lpips}");
    assert!(musiq > 0.0 && musiq < 100.0, "{musiq}");

    // A model that is not an LPIPS export: LPIPS is null with the backend's error, MUSIQ stays.
    opts.lpips_onnx = Some(fx.join("wrong_names.onnx"));
    let r = evaluate(&pred, &gt, &opts).unwrap();
    assert!(r.visual.lpips.is_none());
    assert_eq!(r.visual.musiq, Some(musiq));
    let note = r.visual.unavailable.unwrap();
    assert!(
        note.contains("LPIPS") && note.contains("lpips-onnx") && note.contains("in0"),
        "{note}"
    );
}
