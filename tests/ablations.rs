//! What this shows, and only this: on one small scene of the `easy` simulation (seed 2, the kind
//! of scene the simulator was developed with), the pipeline reproduces each of the paper's
//! ablation claims, and the full graph's `sim/` export stands still in MuJoCo. It is a
//! regression check of the wiring, not evidence that the method earns the claims: one seed
//! tuned together with the simulator can encode them. That evidence is
//! `tests/ablations_seeds.rs` (several seeds, `realistic`, paired intervals).

mod common;

use common::{ok, ras, run_graph, synth_small};

use std::collections::BTreeMap;

use serde_json::Value as Json;

fn f(r: &Json, path: &[&str]) -> f64 {
    let mut v = r;
    for p in path {
        v = &v[*p];
    }
    v.as_f64()
        .unwrap_or_else(|| panic!("{path:?} is not a number in the report"))
}

#[test]
fn one_easy_scene_reproduces_the_papers_ablation_claims() {
    let t = tempfile::tempdir().unwrap();
    let scene = t.path().join("scene");
    synth_small(&scene, 2, 90);
    let cache = t.path().join("cache");
    let mut reports: BTreeMap<String, Json> = BTreeMap::new();
    let graphs = [
        "replicate",
        "single-frame-merge",
        "global-video",
        "no-dedup",
        "max-pixel-view",
        "no-align",
        "icp-align",
        "no-refine",
        "sg-only-refine",
    ];
    for g in graphs {
        let file = if g == "replicate" {
            "graphs/replicate.yaml".to_string()
        } else {
            format!("graphs/ablations/{g}.yaml")
        };
        let out = t.path().join(g);
        run_graph(&file, &scene, &cache, &out, &[]);
        let report = out.join("report.json");
        ok(ras()
            .args(["eval", "--fast", "--pred"])
            .arg(&out)
            .arg("--gt")
            .arg(&scene)
            .arg("--out")
            .arg(&report)
            .output()
            .unwrap());
        reports.insert(
            g.to_string(),
            serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap(),
        );
    }
    let full = &reports["replicate"];
    let cd = |r: &Json| f(r, &["geometric", "scene", "aligned", "chamfer"]);
    let table: Vec<String> = graphs
        .iter()
        .map(|g| {
            let r = &reports[*g];
            format!(
                "{g}: rec {:.3} f1 {:.3} srr {:.3} cd {:.4} psnr {:.2} gap {:.4} canonical tilt {:.2} settle {:.4}",
                f(r, &["textual", "category_recall"]),
                f(r, &["textual", "instances", "f1"]),
                f(r, &["textual", "discovery", "srr"]),
                cd(r),
                f(r, &["visual", "psnr"]),
                f(r, &["physical", "floating_gap", "max"]),
                f(r, &["physical", "canonical_tilt_degrees", "max"]),
                f(r, &["physical", "settle", "displacement", "max"])
            )
        })
        .collect();
    let table = table.join("\n");
    // The rigid-body settle test is part of every report (rapier3d is a default feature).
    assert_eq!(full["physical"]["settle"]["available"], true, "{table}");
    // Stage 1: global video inference misses categories; single-frame merging repeats synonyms.
    assert!(
        f(&reports["global-video"], &["textual", "category_recall"])
            < f(full, &["textual", "category_recall"]),
        "{table}"
    );
    assert!(
        f(
            &reports["single-frame-merge"],
            &["textual", "discovery", "srr"]
        ) > f(full, &["textual", "discovery", "srr"]),
        "{table}"
    );
    // Stage 2: without deduplication, fragments become duplicate instances.
    assert!(
        f(&reports["no-dedup"], &["textual", "instances", "f1"])
            < f(full, &["textual", "instances", "f1"]),
        "{table}"
    );
    // In MuJoCo too (the `sim/` export settled for 1 s): without the relation rules objects
    // float or sink and fall, and duplicates left by no deduplication interpenetrate and fly
    // apart, while the full method's scene stays put.
    let mujoco = |r: &Json| f(r, &["mujoco", "prediction", "max_displacement"]);
    assert_eq!(full["mujoco"]["available"], true, "{}", full["mujoco"]);
    eprintln!(
        "MuJoCo max displacement (m): full {:.4}, no-refine {:.4}, no-dedup {:.4}",
        mujoco(full),
        mujoco(&reports["no-refine"]),
        mujoco(&reports["no-dedup"])
    );
    assert!(mujoco(full) < 0.005, "{}", full["mujoco"]);
    for g in ["no-refine", "no-dedup"] {
        assert!(
            mujoco(&reports[g]) > mujoco(full) + 0.005,
            "{g}: {}",
            reports[g]["mujoco"]
        );
    }
    // Stage 4: no alignment, or ICP instead of visual alignment, leaves worse geometry.
    for g in ["no-align", "icp-align"] {
        assert!(cd(&reports[g]) > cd(full), "{g}\n{table}");
    }
    assert!(
        f(&reports["no-align"], &["visual", "psnr"]) < f(full, &["visual", "psnr"]),
        "{table}"
    );
    // Stage 3: the largest-pixel-area view is often a truncating close-up, so the generated
    // asset guesses the parts it did not see (the simulated generator models exactly that):
    // worse geometry and worse renders.
    assert!(cd(&reports["max-pixel-view"]) > cd(full), "{table}");
    assert!(
        f(&reports["max-pixel-view"], &["visual", "psnr"]) < f(full, &["visual", "psnr"]),
        "{table}"
    );
    // Stage 5: without rules objects float and tilt; scene-graph-only placement keeps tilts;
    // both leave worse geometry and worse renders than the full rules.
    for g in ["no-refine", "sg-only-refine"] {
        assert!(cd(&reports[g]) > cd(full), "{g}\n{table}");
        assert!(
            f(&reports[g], &["visual", "psnr"]) < f(full, &["visual", "psnr"]),
            "{g}\n{table}"
        );
    }
    assert!(
        f(full, &["physical", "floating_gap", "max"]) < 1e-6,
        "{table}"
    );
    // Under `easy` the asset's canonical axes are its geometry's, so the canonical tilt is the
    // geometry's tilt: refinement stands objects upright (base levelling turns an object onto
    // a hull face within 10° of down, here the canonical base itself).
    assert!(
        f(full, &["physical", "canonical_tilt_degrees", "max"]) < 0.1,
        "{table}"
    );
    assert!(
        f(&reports["no-refine"], &["physical", "floating_gap", "max"]) > 1e-4,
        "{table}"
    );
    assert!(
        f(
            &reports["no-refine"],
            &["physical", "canonical_tilt_degrees", "max"]
        ) > 0.1,
        "{table}"
    );
    assert!(
        f(
            &reports["sg-only-refine"],
            &["physical", "canonical_tilt_degrees", "max"]
        ) > 0.1,
        "{table}"
    );
    eprintln!("{table}");
}
