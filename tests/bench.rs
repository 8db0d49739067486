//! `ras bench run`: graphs × scenes through one cache, one mean row per graph.

mod common;

use common::{ok, ras, root};

use std::path::Path;

use serde_json::Value as Json;

#[test]
fn bench_run_writes_mean_and_per_scene_tables_and_shares_upstream_work() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("bench");
    let run = ok(ras()
        .current_dir(root())
        .args([
            "bench", "run", "--scenes", "2", "--frames", "40", "--width", "192", "--height", "144",
            "--fast", "--graphs",
        ])
        .arg(root().join("graphs/replicate.yaml"))
        .arg(root().join("graphs/ablations/no-refine.yaml"))
        .arg("--cache-dir")
        .arg(t.path().join("cache"))
        .arg("-o")
        .arg(&out)
        .output()
        .unwrap());
    let stdout = String::from_utf8_lossy(&run.stdout);
    let mean = std::fs::read_to_string(out.join("table.md")).unwrap();
    let per_scene = std::fs::read_to_string(out.join("table-per-scene.md")).unwrap();
    let rows = |md: &str| -> Vec<Vec<String>> {
        md.lines()
            .filter(|l| l.starts_with("| ") && !l.starts_with("| Graph") && !l.contains("---"))
            .map(|l| l.split('|').map(|c| c.trim().to_string()).collect())
            .collect()
    };
    let (m, s) = (rows(&mean), rows(&per_scene));
    assert_eq!(m.len(), 2, "{mean}");
    assert_eq!(s.len(), 4, "{per_scene}");
    assert!(mean.starts_with("Mean over 2 small scene(s)"), "{mean}");
    assert!(stdout.contains("| replicate |"), "{stdout}");
    // Each mean cell is the mean of that graph's per-scene cells (F1, column 3), to rounding.
    for (row, name) in m.iter().zip(["replicate", "no-refine"]) {
        assert_eq!(row[1], name);
        let scenes: Vec<f64> = s
            .iter()
            .filter(|r| r[1].starts_with(&format!("{name} (scene")))
            .map(|r| r[3].parse().unwrap())
            .collect();
        assert_eq!(scenes.len(), 2);
        let want = (scenes[0] + scenes[1]) / 2.0;
        let got: f64 = row[3].parse().unwrap();
        assert!((got - want).abs() <= 0.006, "{name}: {got} vs {want}");
    }
    assert!(out.join("table.csv").is_file() && out.join("timings.csv").is_file());
    // table-ci.md: the same means, each with its 95% CI half-width, and n = 2 scenes per row.
    let ci = std::fs::read_to_string(out.join("table-ci.md")).unwrap();
    let c = rows(&ci);
    assert_eq!(c.len(), 2, "{ci}");
    for (ci_row, mean_row) in c.iter().zip(&m) {
        let f1 = &ci_row[3];
        let (mean_f1, half) = f1.split_once(" ± ").expect("F1 cell is mean ± half-width");
        assert_eq!(mean_f1, mean_row[3], "{ci}");
        assert!(half.parse::<f64>().unwrap() >= 0.0, "{ci}");
        assert_eq!(ci_row[ci_row.len() - 2], "2", "{ci}");
    }
    // table-paired.md: no-refine minus replicate on the same scene; its F1 difference is
    // the mean of the per-scene differences.
    let paired = std::fs::read_to_string(out.join("table-paired.md")).unwrap();
    assert!(paired.starts_with("Each graph minus replicate"), "{paired}");
    let p = rows(&paired);
    assert_eq!(p.len(), 1, "{paired}");
    assert_eq!(p[0][1], "no-refine");
    let f1 = |name: &str| -> Vec<f64> {
        s.iter()
            .filter(|r| r[1].starts_with(&format!("{name} (scene")))
            .map(|r| r[3].parse().unwrap())
            .collect()
    };
    let (a, b) = (f1("no-refine"), f1("replicate"));
    let want = ((a[0] - b[0]) + (a[1] - b[1])) / 2.0;
    let (got, _) = p[0][3]
        .split_once(" ± ")
        .expect("paired cell is mean ± half-width");
    let got: f64 = got.parse().unwrap();
    assert!(
        (got - want).abs() <= 0.011,
        "paired F1 {got} vs {want}\n{paired}"
    );
    // paired.json holds the same cell as data, unrounded.
    let pj: Json =
        serde_json::from_slice(&std::fs::read(out.join("paired.json")).unwrap()).unwrap();
    assert_eq!(pj["schema"], "ras.paired/1", "{pj}");
    assert_eq!(pj["reference"], "replicate", "{pj}");
    assert_eq!(pj["seeds"], serde_json::json!([0, 1]), "{pj}");
    let cell = pj["differences"]
        .as_array()
        .unwrap()
        .iter()
        .find(|d| d["graph"] == "no-refine" && d["metric"] == "F1")
        .unwrap_or_else(|| panic!("no F1 cell for no-refine in {pj}"));
    assert_eq!(cell["n"], 2, "{cell}");
    assert!(
        (cell["mean"].as_f64().unwrap() - want).abs() <= 0.011,
        "{cell} vs {want}"
    );
    // no-refine differs from the full graph only downstream of alignment: everything the two
    // graphs share was computed by the first and is a cache hit for the second.
    // runs/ is a `ras batch` folder: batch.json names every run's output folder.
    let batch: Json =
        serde_json::from_slice(&std::fs::read(out.join("runs/batch.json")).unwrap()).unwrap();
    let items = batch["items"].as_array().unwrap();
    assert_eq!(items.len(), 4, "{batch}");
    assert!(items.iter().all(|i| i["status"] == "done"), "{batch}");
    let no_refine_0 = items
        .iter()
        .find(|i| {
            i["graph"].as_str().unwrap().ends_with("no-refine.yaml")
                && i["input"].as_str().unwrap().ends_with("small-0")
        })
        .unwrap();
    let report: Json = serde_json::from_slice(
        &std::fs::read(Path::new(no_refine_0["output"].as_str().unwrap()).join("run.json"))
            .unwrap(),
    )
    .unwrap();
    let nodes = report["nodes"].as_array().unwrap();
    let status = |id: &str| {
        nodes
            .iter()
            .find(|n| n["id"] == id)
            .unwrap_or_else(|| panic!("no node {id} in run.json"))["status"]
            .as_str()
            .unwrap()
            .to_string()
    };
    assert_eq!(status("frames"), "cached");
    assert!(
        nodes.iter().filter(|n| n["status"] == "cached").count() >= 5,
        "{report}"
    );
}

#[test]
fn bench_demo_help_teaches() {
    let out = ok(ras().args(["bench", "demo", "--help"]).output().unwrap());
    let help = String::from_utf8_lossy(&out.stdout);
    assert!(help.contains("--runs") && help.contains("cold"), "{help}");
}
