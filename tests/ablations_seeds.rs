//! What this proves: over several seeds of the small preset under the `realistic` simulation
//! (seeds used nowhere in development), each of the paper's ablations loses to the full graph on
//! the metrics of [`EXPECTED`] (those the paper names for it), by more than the 95% confidence
//! interval of the paired per-scene difference. Claims that do not hold here are [`OPEN`]. The numbers come from `ras bench run`'s `paired.json`, the same cells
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
/// Measured with these seeds (release, 2026-12-17, before the settle test collided meshes):
/// Rec -40.4 ± 24.8, SRR +0.34 ± 0.06, F1 -48.4 ± 10.0, CD +0.011 ± 0.004 (no-align) and
/// +0.009 ± 0.002 (icp), PSNR -2.07 ± 0.91. Measured 2026-12-18 with mesh colliders (report
/// schema 3) and the refiner's support-surface contact, base levelling and separation
/// (`ras bench run ... --graphs replicate no-refine sg-only-refine no-dedup`, README):
/// no-refine settle +120.5 ± 79.8 mm, moved +80 ± 26 points, MuJoCo moved +69 ± 43 points;
/// sg-only MuJoCo moved +69 ± 43 points; no-dedup MuJoCo settle +3564 ± 2283 mm.
const EXPECTED: [(&str, &[&str]); 7] = [
    // Table 2: global video inference misses categories; single-frame merging repeats them.
    ("global-video", &["Rec"]),
    ("single-frame-merge", &["SRR"]),
    // Stage 2: duplicates lower instance precision, and interpenetrating duplicates explode
    // in the simulator (issue 14).
    ("no-dedup", &["F1", "MuJoCo settle (mm)"]),
    // Stage 4: no alignment or ICP leaves scale and position errors.
    ("no-align", &["CD", "PSNR"]),
    ("icp-align", &["CD"]),
    // Stage 5: without the rules objects move when simulated, in rapier and in MuJoCo;
    // scene-graph-only placement (no levelling, no axes) leaves objects moving in MuJoCo.
    (
        "no-refine",
        &["Settle (mm)", "Moved (%)", "MuJoCo moved (%)"],
    ),
    ("sg-only-refine", &["MuJoCo moved (%)"]),
];

/// What the paper claims and this benchmark does not (yet) show beyond the interval: printed
/// with its numbers on every run, not asserted, and open in the project's issues. Measured with
/// these seeds (2026-12-18): max-pixel-view CD +0.000 ± 0.005 (before); sg-only CD
/// +0.001 ± 0.003; no-refine PSNR +0.06 ± 0.65 and CD +0.002 ± 0.007 (refinement no longer
/// costs reprojection, but does not improve it either); no-refine MuJoCo settle (largest
/// displacement) +215 ± 405 mm: one scene (501) moves more with refinement in MuJoCo.
const OPEN: [(&str, &str); 6] = [
    ("max-pixel-view", "CD"),
    ("max-pixel-view", "PSNR"),
    ("sg-only-refine", "CD"),
    ("no-refine", "PSNR"),
    ("no-refine", "CD"),
    ("no-refine", "MuJoCo settle (mm)"),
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
    for g in [
        "global-video",
        "single-frame-merge",
        "no-dedup",
        "max-pixel-view",
        "no-align",
        "icp-align",
        "no-refine",
        "sg-only-refine",
    ] {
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
    for (graph, metric) in OPEN {
        if let Some(c) = cells
            .iter()
            .find(|c| c["graph"] == graph && c["metric"] == metric)
        {
            eprintln!(
                "open: {graph} on {metric}: {:+.4} ± {:.4} ({})",
                c["mean"].as_f64().unwrap_or(f64::NAN),
                c["ci95"].as_f64().unwrap_or(f64::NAN),
                c["verdict"].as_str().unwrap_or("no verdict")
            );
        }
    }
    eprintln!("{table}");
    assert!(failures.is_empty(), "{}\n{table}", failures.join("\n"));
}
