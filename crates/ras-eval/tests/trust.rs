//! Properties an evaluation must have to be trusted: invariance to the room frame's 90° yaw
//! ambiguity and to the order objects are listed in, a perfect prediction scoring at the
//! sampling floor, physical metrics that catch what refinement did not fix, and clear errors
//! on ambiguous input.

mod common;

use common::small_opts as opts;

use common::{write_prediction, PredSpec};
use nalgebra::Vector3;
use ras_eval::{evaluate, EvalOptions, EvalReport};
use ras_synth::Preset;

/// The metrics every invariance test compares, with a name for the failure message.
fn headline(r: &EvalReport) -> Vec<(&'static str, f64)> {
    let g = &r.geometric.scene.aligned;
    let p = &r.physical;
    let mut v = vec![
        ("rec", r.textual.category_recall),
        ("f1", r.textual.instances.f1),
        ("accuracy", g.accuracy),
        ("completeness", g.completeness),
        ("chamfer", g.chamfer),
        ("fscore", g.fscore),
        ("nc", g.normal_consistency),
        ("gap max", p.floating_gap.max),
        ("sinking max", p.sinking_depth.max),
        ("canonical tilt max", p.canonical_tilt_degrees.max),
        ("tip max", p.settle.tip_degrees.max),
        ("penetration max", p.interpenetration_per_object.max),
        ("penetration mean", p.interpenetration_per_object.mean),
        ("settle max", p.settle.displacement.max),
        ("moved share", p.settle.moved_share),
    ];
    if let Some(m) = &r.geometric.per_object_mean {
        v.push(("per-object chamfer", m.chamfer));
    }
    if let (Some(psnr), Some(ssim)) = (r.visual.psnr, r.visual.ssim) {
        v.push(("psnr", psnr));
        v.push(("ssim", ssim));
    }
    v
}

/// Asserts two reports agree on every headline metric within `rel` (relative, with an
/// absolute floor of `abs` for values near zero).
fn assert_same(a: &EvalReport, b: &EvalReport, rel: f64, abs: f64, what: &str) {
    let (ha, hb) = (headline(a), headline(b));
    assert_eq!(ha.len(), hb.len(), "{what}: metric sets differ");
    for ((name, x), (_, y)) in ha.iter().zip(&hb) {
        let tol = abs.max(rel * x.abs().max(y.abs()));
        assert!(
            (x - y).abs() <= tol,
            "{what}: {name} {x} vs {y} (tolerance {tol})\nalignment a: {:?}\nalignment b: {:?}",
            a.alignment,
            b.alignment
        );
    }
}

/// A prediction with errors worth measuring: a few objects displaced by 3–8 cm.
fn imperfect(yaw: f64) -> PredSpec {
    PredSpec {
        world_to_room: common::world_to_room_yawed(yaw),
        offsets: vec![
            (0, Vector3::new(0.05, 0.0, 0.0)),
            (2, Vector3::new(0.0, -0.08, 0.0)),
            (3, Vector3::new(0.03, 0.03, 0.02)),
        ],
        ..PredSpec::default()
    }
}

#[test]
fn rotating_the_prediction_by_90_180_270_degrees_changes_no_metric() {
    let tmp = tempfile::tempdir().unwrap();
    let gt = tmp.path().join("gt");
    // The hard preset has repeated labels (chairs, books), where a yaw-blind seed match pairs
    // the wrong objects.
    common::synth_scene_seeded(&gt, 5, Preset::Hard);
    let mut reports = Vec::new();
    for yaw in [0.0, 90.0, 180.0, 270.0] {
        let pred = tmp.path().join(format!("pred{yaw}"));
        write_prediction(&gt, &pred, &imperfect(yaw));
        let r = evaluate(&pred, &gt, &opts()).unwrap();
        reports.push((yaw, r));
    }
    let (_, base) = &reports[0];
    // Sanity: the displaced objects cost something, the rest is matched.
    assert_eq!(base.textual.instances.f1, 1.0, "{:?}", base.textual);
    assert!(
        base.geometric.scene.aligned.chamfer > base.geometric.scene.sampling_floor.chamfer,
        "{:?}",
        base.geometric.scene
    );
    for (yaw, r) in &reports[1..] {
        // The samples are drawn from the same meshes with the same streams, so only
        // floating-point rounding of the rotated coordinates differs.
        assert_same(base, r, 2e-3, 1e-4, &format!("yaw {yaw}"));
        assert!(
            r.geometric.scene.unaligned.chamfer > 5.0 * r.geometric.scene.aligned.chamfer,
            "yaw {yaw}: the rotation should matter before alignment"
        );
        assert_eq!(r.alignment.hypotheses.len(), 4);
    }
}

#[test]
fn reordering_the_objects_changes_no_metric() {
    let tmp = tempfile::tempdir().unwrap();
    let (gt, a, b) = (
        tmp.path().join("gt"),
        tmp.path().join("a"),
        tmp.path().join("b"),
    );
    common::synth_scene_seeded(&gt, 3, Preset::Medium);
    write_prediction(&gt, &a, &imperfect(0.0));
    write_prediction(
        &gt,
        &b,
        &PredSpec {
            reverse: true,
            ..imperfect(0.0)
        },
    );
    let (ra, rb) = (
        evaluate(&a, &gt, &opts()).unwrap(),
        evaluate(&b, &gt, &opts()).unwrap(),
    );
    // Streams are keyed by object id, not position: the sample sets are the same sets, so
    // only the order of floating-point sums differs.
    assert_same(&ra, &rb, 1e-6, 1e-9, "reversed object list");
}

#[test]
fn ground_truth_as_prediction_scores_at_the_sampling_floor() {
    let tmp = tempfile::tempdir().unwrap();
    let (gt, pred) = (tmp.path().join("gt"), tmp.path().join("pred"));
    common::synth_scene_seeded(&gt, 3, Preset::Medium);
    write_prediction(
        &gt,
        &pred,
        &PredSpec {
            world_to_room: common::world_to_room_yawed(180.0),
            ..PredSpec::default()
        },
    );
    let r = evaluate(&pred, &gt, &opts()).unwrap();
    assert_eq!(r.textual.instances.f1, 1.0, "{:?}", r.textual);
    assert_eq!(r.textual.category_recall, 1.0);
    let (g, floor) = (
        &r.geometric.scene.aligned,
        &r.geometric.scene.sampling_floor,
    );
    // At the floor: neither above it (a real error) nor below it (shared sample streams).
    assert!(
        g.chamfer > 0.85 * floor.chamfer && g.chamfer < 1.15 * floor.chamfer,
        "{g:?} vs floor {floor:?}"
    );
    assert!(
        (g.normal_consistency - floor.normal_consistency).abs() < 0.02,
        "{g:?} vs floor {floor:?}"
    );
    assert!(
        floor.estimate > 0.3 * floor.chamfer && floor.estimate < 3.0 * floor.chamfer,
        "{floor:?}"
    );
    let p = &r.physical;
    // Ground truth rests within the generator's 1 mm (room frame scale 1.25).
    assert!(p.floating_gap.max < 0.005, "{:?}", p.support_gaps);
    assert!(p.sinking_depth.max < 0.005, "{:?}", p.support_gaps);
    assert!(
        p.support_gaps.len() >= r.textual.instances.matched / 2,
        "gaps measured on every resting object: {:?}",
        p.support_gaps
    );
    assert!(p.canonical_tilt_degrees.max < 0.1);
    assert_eq!(p.canonical_tilts.len(), r.textual.instances.predicted);
    if p.settle.available {
        // Colliders from the posed meshes: the ground truth stands still and upright.
        assert!(p.settle.displacement.max < 0.005, "{:?}", p.settle);
        assert_eq!(p.settle.moved_share, 0.0);
        assert!(p.settle.tip_degrees.max < 1.0, "{:?}", p.settle);
        assert!(
            p.settle.objects.iter().any(|o| o.parts > 1),
            "furniture made of parts collides as its parts: {:?}",
            p.settle.objects
        );
    }
    let json = serde_json::to_value(&r).unwrap();
    assert_eq!(json["schema"], "ras.eval/3");
    assert!(json["options"]["ssim_convention"]
        .as_str()
        .unwrap()
        .contains("sigma = 1.5, 11x11"));
    assert!(json["alignment"]["yaw_degrees"].is_u64());
}

/// A floor object lifted 15 cm. Refinement snaps exactly the objects it labelled, so the gap
/// metric must not depend on the prediction's own labels: unlabelled, or labelled as
/// wall-mounted (a wrong relation that would have exempted it), it is still caught, because
/// the matched ground-truth object says it rests on the floor.
#[test]
fn a_floating_object_is_caught_by_the_gap_metric_even_when_refinement_ran() {
    let tmp = tempfile::tempdir().unwrap();
    let gt = tmp.path().join("gt");
    common::synth_scene_seeded(&gt, 3, Preset::Medium);
    let scene = ras_synth::load_scene(&gt).unwrap();
    let (k, lifted) = scene
        .gt
        .objects
        .iter()
        .enumerate()
        .find(|(_, o)| {
            o.mount == "floor"
                && o.relations.iter().any(|r| {
                    matches!(
                        r,
                        ras_synth::Relation::SupportedBy {
                            target: ras_synth::SupportTarget::Floor
                        }
                    )
                })
                && !scene.gt.objects.iter().any(|p| {
                    p.relations.iter().any(|r| {
                        *r == ras_synth::Relation::SupportedBy {
                            target: ras_synth::SupportTarget::Object(o.id),
                        }
                    })
                })
        })
        .expect("a floor object with nothing on it");
    let lift = 0.15;
    let scale = common::world_to_room().scale;
    for wrong_relation in [false, true] {
        let pred = tmp.path().join(format!("pred{wrong_relation}"));
        write_prediction(
            &gt,
            &pred,
            &PredSpec {
                offsets: vec![(k, Vector3::new(0.0, 0.0, lift))],
                unlabelled: vec![k],
                ..PredSpec::default()
            },
        );
        if wrong_relation {
            let path = pred.join("scene.json");
            let mut s: serde_json::Value =
                serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
            s["relations"].as_array_mut().unwrap().push(serde_json::json!({
                "object": lifted.id, "relation": "attached_to", "target_object": null, "target": "wall" }));
            std::fs::write(&path, serde_json::to_vec(&s).unwrap()).unwrap();
        }
        let r = evaluate(
            &pred,
            &gt,
            &EvalOptions {
                visual: false,
                ..opts()
            },
        )
        .unwrap();
        let p = &r.physical;
        let gap = p
            .support_gaps
            .iter()
            .find(|g| g.object == u64::from(lifted.id))
            .unwrap_or_else(|| panic!("no gap for the lifted object: {:?}", p.support_gaps));
        assert!(
            (gap.gap - lift * scale).abs() < 0.01,
            "{gap:?} (expected {})",
            lift * scale
        );
        assert_eq!(gap.supporter, "floor");
        assert!((p.floating_gap.max - lift * scale).abs() < 0.01);
        let others = p
            .support_gaps
            .iter()
            .filter(|g| g.object != u64::from(lifted.id))
            .map(|g| g.gap.abs())
            .fold(0.0, f64::max);
        assert!(others < 0.005, "{:?}", p.support_gaps);
        if p.settle.available {
            assert!(p.settle.displacement.max > 0.1, "{:?}", p.settle);
            assert!(p.settle.moved_share > 0.0);
        }
    }
}

#[test]
fn duplicate_ids_in_a_prediction_are_an_error() {
    let tmp = tempfile::tempdir().unwrap();
    let (gt, pred) = (tmp.path().join("gt"), tmp.path().join("pred"));
    common::synth_scene(&gt);
    write_prediction(
        &gt,
        &pred,
        &PredSpec {
            duplicate_id: true,
            ..PredSpec::default()
        },
    );
    let e = evaluate(&pred, &gt, &opts()).unwrap_err().to_string();
    assert!(
        e.contains("more than once") && e.contains("scene.json"),
        "{e}"
    );
}
