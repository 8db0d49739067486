//! `ras eval` against an independent reference implementation (`scripts/c3dr_reference.py`:
//! trimesh + scipy + scikit-image, written from the metric definitions) on three synthetic
//! scenes whose predictions come out at 90°, 180° and 270° of yaw with displaced, dropped and
//! relabelled objects: scene geometry within 2 % (scored by the reference at the alignment ras
//! chose, so sampling and metric code are compared; the reference's own four-yaw search must
//! not find a better fit than ras's), PSNR/SSIM within 1 % on the renders ras saved, Rec/F1
//! exact under both alignments.
//!
//! Skipped with a message when the Python packages are missing, except under CI (`CI` set),
//! where `scripts/setup` installs them and a skip would hide a regression.

mod common;

use std::process::Command;

use common::{write_prediction, PredSpec};
use nalgebra::Vector3;
use ras_eval::{evaluate, EvalOptions};
use ras_synth::Preset;

fn script() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scripts/c3dr_reference.py")
}

fn python() -> String {
    std::env::var("PYTHON").unwrap_or_else(|_| "python3".into())
}

/// Whether the reference can run here; panics under CI when it cannot.
fn reference_available() -> bool {
    let ok = Command::new(python())
        .args(["-c", "import numpy, scipy, trimesh, skimage"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        let msg = "the reference needs Python 3 with numpy, scipy, trimesh and scikit-image \
                   (scripts/setup installs them: pip install trimesh scipy scikit-image)";
        assert!(std::env::var_os("CI").is_none(), "{msg}");
        eprintln!("SKIPPED python reference cross-check: {msg}");
    }
    ok
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / a.abs().max(b.abs()).max(1e-12)
}

#[test]
fn ras_eval_agrees_with_an_independent_python_reference() {
    if !reference_available() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    // RAS_KEEP_REFERENCE_CASES=DIR keeps the scenes, predictions and renders for inspection.
    let keep = std::env::var_os("RAS_KEEP_REFERENCE_CASES").map(std::path::PathBuf::from);
    let root = keep.clone().unwrap_or_else(|| tmp.path().to_path_buf());
    let samples = 50_000;
    let opts = EvalOptions {
        scene_samples: samples,
        view_stride: 4,
        render_width: 128,
        render_height: 96,
        ..EvalOptions::fast()
    };
    let cases: [(u64, Preset, PredSpec); 3] = [
        (
            1,
            Preset::Small,
            PredSpec {
                world_to_room: common::world_to_room_yawed(180.0),
                offsets: vec![(1, Vector3::new(0.04, 0.0, 0.0))],
                ..PredSpec::default()
            },
        ),
        (
            2,
            Preset::Small,
            PredSpec {
                world_to_room: common::world_to_room_yawed(90.0),
                // A small object: dropping a large one far from the rest (the door) makes
                // the completeness side of NC hinge on the few predicted samples nearest to
                // it, and NC then varies by ±3 % between independent samplings, whatever the
                // implementation (measured with the reference alone over three seeds).
                drop: vec![6],
                relabel: vec![(2, "spaceship".into())],
                offsets: vec![(3, Vector3::new(0.0, 0.06, 0.0))],
                ..PredSpec::default()
            },
        ),
        (
            4,
            Preset::Medium,
            PredSpec {
                world_to_room: common::world_to_room_yawed(270.0),
                offsets: vec![
                    (0, Vector3::new(0.05, 0.0, 0.0)),
                    (4, Vector3::new(0.0, -0.03, 0.02)),
                    // Far beyond the match radius: a wrong placement F1 must count.
                    (5, Vector3::new(1.5, 0.0, 0.0)),
                ],
                ..PredSpec::default()
            },
        ),
    ];
    let mut table = Vec::new();
    for (seed, preset, spec) in cases {
        let case = root.join(format!("{preset}-{seed}"));
        let (gt, pred, renders) = (case.join("gt"), case.join("pred"), case.join("eval"));
        common::synth_scene_seeded(&gt, seed, preset);
        write_prediction(&gt, &pred, &spec);
        let r = evaluate(&pred, &gt, &opts).unwrap();
        let report = case.join("report.json");
        std::fs::write(&report, serde_json::to_vec_pretty(&r).unwrap()).unwrap();
        let rr = r.visual.renders.as_ref().expect("renders");
        ras_eval::visual::write_renders(rr, &renders).unwrap();
        let out = Command::new(python())
            .arg(script())
            .arg("--pred")
            .arg(&pred)
            .arg("--gt")
            .arg(&gt)
            .arg("--renders")
            .arg(&renders)
            .arg("--samples")
            .arg(samples.to_string())
            .arg("--transform")
            .arg(&report)
            .output()
            .expect("run the reference");
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success(),
            "{preset}-{seed}: reference failed: {stdout}\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let py: serde_json::Value = serde_json::from_str(&stdout).unwrap();
        let f = |k: &str| py[k].as_f64().unwrap_or_else(|| panic!("{k} in {py}"));
        let name = format!("{preset}-{seed}");
        let at_ras = &py["at_ras_transform"];
        // Textual: exact, under the reference's own alignment and under ras's.
        for (which, v) in [("own alignment", &py), ("ras alignment", at_ras)] {
            assert_eq!(
                r.textual.instances.matched as u64,
                v["matched"].as_u64().unwrap(),
                "{name} ({which}): {py}\n{:?}",
                r.textual.matches
            );
            assert_eq!(r.textual.instances.f1, v["f1"].as_f64().unwrap(), "{name}");
            assert_eq!(
                r.textual.category_recall,
                v["category_recall"].as_f64().unwrap(),
                "{name}"
            );
        }
        // Alignment: the reference's own search over the four yaws must not find a better
        // fit (by its own Chamfer measure) than the one ras chose. Two searches can stop in
        // different local optima of ICP; ras's may be the better one.
        let (own, ras_fit) = (
            f("alignment_chamfer"),
            at_ras["alignment_chamfer"].as_f64().unwrap(),
        );
        assert!(
            ras_fit <= 1.02 * own,
            "{name}: the reference aligned better (chamfer {own} vs ras's {ras_fit})\n{:?}",
            r.alignment
        );
        // Geometry: within 2 % (at ras's alignment, so this checks sampling and metrics; the
        // reference's own alignment is printed beside it).
        let g = &r.geometric.scene.aligned;
        for (k, v) in [
            ("accuracy", g.accuracy),
            ("completeness", g.completeness),
            ("chamfer", g.chamfer),
            ("precision", g.precision),
            ("recall", g.recall),
            ("fscore", g.fscore),
            ("normal_consistency", g.normal_consistency),
        ] {
            let p = at_ras["scene"][k].as_f64().unwrap();
            assert!(
                rel(v, p) < 0.02,
                "{name}: {k} ras {v} reference {p}\nras alignment {:?}\nreference {py}",
                r.alignment
            );
        }
        // Visual: within 1 %, on the very renders ras compared.
        let (psnr, ssim) = (r.visual.psnr.unwrap(), r.visual.ssim.unwrap());
        assert_eq!(py["views"].as_u64().unwrap() as usize, r.visual.views.len());
        assert!(rel(psnr, f("psnr")) < 0.01, "{name}: psnr {psnr} vs {py}");
        assert!(rel(ssim, f("ssim")) < 0.01, "{name}: ssim {ssim} vs {py}");
        table.push(format!(
            "{name}: yaw ras {} / ref {}; f1 {:.4}; cd ras {:.5} / ref at ras's alignment {:.5} / ref own alignment {:.5}; F {:.4} / {:.4}; nc {:.4} / {:.4}; psnr {psnr:.3} / {:.3}; ssim {ssim:.4} / {:.4}",
            r.alignment.yaw_degrees,
            py["yaw_degrees"],
            r.textual.instances.f1,
            g.chamfer,
            at_ras["scene"]["chamfer"].as_f64().unwrap(),
            py["scene"]["chamfer"].as_f64().unwrap(),
            g.fscore,
            at_ras["scene"]["fscore"].as_f64().unwrap(),
            g.normal_consistency,
            at_ras["scene"]["normal_consistency"].as_f64().unwrap(),
            f("psnr"),
            f("ssim"),
        ));
    }
    eprintln!("{}", table.join("\n"));
}
