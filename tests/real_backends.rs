//! The full graph with every model node on its real backend code instead of a simulation:
//! VGGT, SAM3 and MASt3R through ONNX Runtime (on the project's generated fixtures, each in a
//! public exporter's layout), SAM 3D Objects through `sam3d-http` (the service script in
//! `--fake` mode), and the VLM through the real OpenAI client (against the simulated server,
//! the only VLM that can run here). The fixtures' outputs are not meaningful reconstructions, so
//! this checks the wiring end to end: configs swap every backend with no graph edit, every node
//! runs, and the exports and provenance say which backends made them.

mod common;

use common::{ok, ras, root};

#[test]
fn the_full_graph_runs_on_real_backends_swapped_in_by_config() {
    let t = tempfile::tempdir().unwrap();
    common::onnx_fixtures(&t.path().join("fx"));
    let svc = common::FakeSam3d::start();
    let port = &svc.port;

    let scene = t.path().join("scene");
    ok(ras()
        .args(["synth", "--seed", "1", "--frames", "16", "--out"])
        .arg(&scene)
        .output()
        .unwrap());
    let config = t.path().join("real.yaml");
    // VGGT in chunks of 8 frames (2 shared), so the Sim3 chunk alignment runs too. The VLM client
    // does not retry: the simulated server cannot recognise frames highlighted with the
    // fixtures' arbitrary masks, and those relation queries must degrade to `none`.
    std::fs::write(
        &config,
        format!(
            "backends:\n  geometry: {{ backend: vggt-onnx, model: fx/vggt_pose_enc.onnx, input_width: 56, max_frames: 8, overlap: 2 }}\n  segment: {{ backend: sam3-onnx, dir: fx/sam3, image_size: 64, score_threshold: 0.3 }}\n  match: {{ backend: mast3r-onnx, model: fx/mast3r.onnx, input_width: 128 }}\n  asset: {{ backend: sam3d-http, url: \"http://127.0.0.1:{port}\" }}\n  vlm: {{ backend: sim, client: {{ max_retries: 0, timeout_s: 30 }} }}\nobjects: {{ concurrency: 2, on_failure: continue }}\n"
        ),
    )
    .unwrap();
    let out = t.path().join("out");
    ok(ras()
        .arg("run")
        .arg(root().join("graphs/replicate.yaml"))
        .arg("-i")
        .arg(format!("video={}", scene.display()))
        .arg("-o")
        .arg(&out)
        .arg("--config")
        .arg(&config)
        .arg("--cache-dir")
        .arg(t.path().join("cache"))
        .output()
        .unwrap());
    let run: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("run.json")).unwrap()).unwrap();
    // The relation queries the simulated VLM cannot answer fall back to `none`: the run
    // succeeds, says so (`degraded`), and does not cache that fallback as a good result.
    let degraded: Vec<&serde_json::Value> = run["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|n| n["status"] == "degraded")
        .collect();
    assert!(
        degraded
            .iter()
            .all(|n| n["type"] == "refine.infer_relations"),
        "{run}"
    );
    assert_eq!(
        run["status"],
        if degraded.is_empty() {
            "ok"
        } else {
            "degraded"
        },
        "{run}"
    );
    assert!(run["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .all(|n| n["status"] == "computed" || n["status"] == "degraded"));
    let s: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("scene.json")).unwrap()).unwrap();
    let b = &s["provenance"]["backends"];
    for (section, name) in [
        ("geometry", "vggt-onnx"),
        ("segment", "sam3-onnx"),
        ("match", "mast3r-onnx"),
        ("asset", "sam3d-http"),
    ] {
        assert_eq!(b[section]["backend"], name, "{b}");
    }
    let objects = s["objects"].as_array().unwrap();
    assert!(!objects.is_empty(), "SAM3 fixture masks gave no objects");
    for o in objects {
        assert!(out.join(o["file"].as_str().unwrap()).is_file(), "{o}");
    }
    assert_eq!(s["relations"].as_array().unwrap().len(), objects.len());
    assert!(out.join("scene.glb").is_file());
    // The same run again: everything is a cache hit except the degraded relations, which are
    // asked again.
    let out2 = t.path().join("out2");
    ok(ras()
        .arg("run")
        .arg(root().join("graphs/replicate.yaml"))
        .arg("-i")
        .arg(format!("video={}", scene.display()))
        .arg("-o")
        .arg(&out2)
        .arg("--config")
        .arg(&config)
        .arg("--cache-dir")
        .arg(t.path().join("cache"))
        .output()
        .unwrap());
    let rerun: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out2.join("run.json")).unwrap()).unwrap();
    for n in rerun["nodes"].as_array().unwrap() {
        let was_degraded = degraded.iter().any(|d| d["id"] == n["id"]);
        if was_degraded {
            assert_ne!(
                n["status"], "cached",
                "a degraded result was a cache hit: {n}"
            );
        } else if n["type"] != "scene.assemble"
            && n["type"] != "refine.apply_rules"
            && n["type"] != "export.scene"
            && n["type"] != "export.sim"
        {
            assert_eq!(n["status"], "cached", "{n}");
        }
    }
}
