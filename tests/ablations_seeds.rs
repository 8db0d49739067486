//! What this proves: over several seeds of the small preset under the `realistic` simulation
//! (seeds used nowhere in development), each of the paper's ablations loses to the full graph on
//! the metric the paper names for it, by more than the 95% confidence interval of the paired
//! per-scene difference. The numbers come from `ras bench run`'s `paired.json`, the same cells
//! as `table-paired.md`.
//!
//! Why several seeds and an interval: one seed, tuned together with the simulator, shows that
//! the simulator encodes the paper's claims, not that the method earns them; scenes of a preset
//! differ more from each other than two graphs on one scene, so the paired difference is the
//! test. `tests/ablations.rs` keeps the single-seed physical checks of the `easy` preset.

mod common;

use common::{ok, ras, root};

use serde_json::Value as Json;

/// Graphs after the reference, and what each must lose on (column of the paired table, as the
/// paper's tables name it; the direction is the column's own, e.g. SRR lower is better).
const EXPECTED: [(&str, &[&str]); 8] = [
    // Table 2: global video inference misses categories; single-frame merging repeats them.
    ("global-video", &["Rec"]),
    ("single-frame-merge", &["SRR"]),
    // Stage 2: duplicates lower instance precision.
    ("no-dedup", &["F1"]),
    // Stage 3: a truncating close-up gives a worse asset.
    ("max-pixel-view", &["CD"]),
    // Stage 4: no alignment or ICP leaves scale and position errors.
    ("no-align", &["CD"]),
    ("icp-align", &["CD"]),
    // Stage 5: without the rules objects float and tilt; scene-graph-only placement misplaces.
    ("no-refine", &["Gap (mm)", "Tilt (°)"]),
    ("sg-only-refine", &["CD"]),
];

/// Seeds of the small preset this test runs (none was used to tune the method or simulator).
const FIRST_SEED: u64 = 500;
const SCENES: u64 = 5;

#[test]
fn each_ablation_loses_on_its_metric_beyond_the_paired_ci_over_seeds() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("bench");
    let mut cmd = ras();
    cmd.current_dir(root()).args([
        "bench",
        "run",
        "--preset",
        "small",
        "--first-seed",
        &FIRST_SEED.to_string(),
        "--scenes",
        &SCENES.to_string(),
        "--frames",
        "90",
        "--width",
        "320",
        "--height",
        "240",
        "--fast",
        "--graphs",
    ]);
    cmd.arg(root().join("graphs/replicate.yaml"));
    for (g, _) in EXPECTED {
        cmd.arg(root().join(format!("graphs/ablations/{g}.yaml")));
    }
    cmd.arg("--config")
        .arg(root().join("configs/synthetic-realistic.yaml"))
        .arg("--cache-dir")
        .arg(t.path().join("cache"))
        .arg("-o")
        .arg(&out);
    ok(cmd.output().unwrap());
    let table = std::fs::read_to_string(out.join("table-paired.md")).unwrap();
    let pj: Json =
        serde_json::from_slice(&std::fs::read(out.join("paired.json")).unwrap()).unwrap();
    assert_eq!(pj["reference"], "replicate", "{table}");
    let cells = pj["differences"].as_array().unwrap();
    let mut failures = Vec::new();
    for (graph, metrics) in EXPECTED {
        for metric in metrics {
            let cell = cells
                .iter()
                .find(|c| c["graph"] == graph && c["metric"] == *metric)
                .unwrap_or_else(|| panic!("no {metric} cell for {graph}\n{table}"));
            assert_eq!(cell["n"], SCENES, "{cell}");
            if cell["verdict"] != "worse" {
                failures.push(format!(
                    "{graph} does not lose on {metric} beyond the CI: {:+.4} ± {:.4}",
                    cell["mean"].as_f64().unwrap(),
                    cell["ci95"].as_f64().unwrap_or(f64::NAN)
                ));
            }
        }
    }
    eprintln!("{table}");
    assert!(failures.is_empty(), "{}\n{table}", failures.join("\n"));
}
