//! Backends apart from nodes: configs are checked before any node runs, the files a backend
//! reads enter cache keys by content, and the nodes know nothing of the simulation.

mod common;

use common::{ok, ras, root};

use std::path::{Path, PathBuf};

use serde_json::Value as Json;

fn run_json(out_dir: &Path) -> Json {
    serde_json::from_slice(&std::fs::read(out_dir.join("run.json")).unwrap()).unwrap()
}

/// Statuses of the nodes of type `ty` (every element of a map).
fn statuses(run: &Json, ty: &str) -> Vec<String> {
    run["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|n| n["type"] == ty)
        .map(|n| n["status"].as_str().unwrap().to_string())
        .collect()
}

fn synth(dir: &Path) -> PathBuf {
    let scene = dir.join("scene");
    ok(ras()
        .args([
            "synth",
            "--seed",
            "2",
            "--frames",
            "24",
            "--width",
            "160",
            "--height",
            "120",
            "--no-video",
            "--out",
        ])
        .arg(&scene)
        .output()
        .unwrap());
    scene
}

fn run(config: &Path, scene: &Path, cache: &Path, out: &Path) -> std::process::Output {
    ras()
        .arg("run")
        .arg(root().join("graphs/replicate.yaml"))
        .arg("-i")
        .arg(format!("video={}", scene.display()))
        .arg("-o")
        .arg(out)
        .arg("--config")
        .arg(config)
        .arg("--cache-dir")
        .arg(cache)
        .arg("--set")
        .arg("iterations=2")
        .output()
        .unwrap()
}

/// Each bad config is refused with exit 1 and `file:line: place` before any node runs (no
/// run.json, nothing in the cache).
#[test]
fn bad_configs_are_refused_before_any_node_runs_with_file_and_line() {
    let t = tempfile::tempdir().unwrap();
    let input = t.path().join("frames");
    std::fs::create_dir_all(&input).unwrap();
    let sim = |extra: &str, vlm: &str| {
        format!(
            "# a config\nbackends:\n  geometry: {{ backend: sim, ground_truth: s }}\n  vlm: {vlm}\n  segment: {{ backend: sim, ground_truth: s }}\n{extra}  asset: {{ backend: sim, ground_truth: s }}\n"
        )
    };
    let match_ok = "  match: { backend: classical }\n";
    let cases = [
        // A node needs `backends.match`: no default.
        (
            sim("", "{ backend: sim, ground_truth: s }"),
            "c.yaml:2: backends.match: missing: node `objects/render0` (render.views)",
        ),
        (
            sim(match_ok, "{ backend: gpt-17, ground_truth: s }"),
            "c.yaml:4: section `backends.vlm`, field `backend`: unknown vlm backend `gpt-17` (available: openai, sim, sim-inprocess)",
        ),
        (
            sim(match_ok, "{ backend: sim, ground_truth: s, miss_rat: 0.1 }"),
            "c.yaml:4: section `backends.vlm`, field `miss_rat`: unknown field `miss_rat`",
        ),
        (
            sim(match_ok, "{ backend: sim, ground_truth: s, miss_rate: 7.5 }"),
            "c.yaml:4: section `backends.vlm`, field `miss_rate`: 7.5 is out of range",
        ),
        (
            sim(
                "  match:\n    backend: sim\n    ground_truth: s\n    stride: 0\n",
                "{ backend: sim, ground_truth: s }",
            ),
            "c.yaml:9: section `backends.match`, field `stride`: 0 is out of range",
        ),
    ];
    for (text, want) in cases {
        let config = t.path().join("c.yaml");
        std::fs::write(&config, &text).unwrap();
        let out = t.path().join("out");
        let cache = t.path().join("cache");
        let o = run(&config, &input, &cache, &out);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{text}\n{err}");
        assert!(
            err.contains(want),
            "wanted `{want}` in:\n{err}\nconfig:\n{text}"
        );
        assert!(!out.join("run.json").exists(), "a node ran: {err}");
        assert!(
            !cache.exists() || std::fs::read_dir(&cache).unwrap().next().is_none(),
            "something was cached"
        );
    }
    // A simulated backend on an input that is not a synthetic scene has no ground truth.
    let config = t.path().join("s.yaml");
    std::fs::write(
        &config,
        "extends: ../../configs/synthetic.yaml\n".replace(
            "../../configs/synthetic.yaml",
            &root().join("configs/synthetic.yaml").display().to_string(),
        ),
    )
    .unwrap();
    let o = run(
        &config,
        &input,
        &t.path().join("cache"),
        &t.path().join("out"),
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("synthetic.yaml:") && err.contains("field `ground_truth`: missing"),
        "{err}"
    );
}

/// A graph that uses only some backends (here: stops after the tracks) runs on the simulated
/// config: the sections no node uses get the scene's ground truth too, so the whole config
/// still validates, and the note names only the sections used.
#[test]
fn a_partial_graph_runs_on_the_simulated_config() {
    let t = tempfile::tempdir().unwrap();
    let scene = synth(t.path());
    let graph = t.path().join("partial.yaml");
    std::fs::write(
        &graph,
        "version: 1\ninputs: { video: Path }\nnodes:\n  frames: { type: io.load_frames, inputs: { source: $video } }\n  geometry: { type: geometry.estimate, inputs: { frames: frames.frames } }\n  keyframes: { type: frames.space_aware_sample, inputs: { geometry: geometry.geometry }, params: { k: 4 } }\n  categories: { type: discovery.progressive, inputs: { frames: frames.frames, keyframes: keyframes.indices } }\n  tracks: { type: segment.track, inputs: { frames: frames.frames, categories: categories.categories } }\noutputs: { tracks: tracks.tracks }\n",
    )
    .unwrap();
    let o = ok(ras()
        .arg("run")
        .arg(&graph)
        .arg("-i")
        .arg(format!("video={}", scene.display()))
        .arg("-o")
        .arg(t.path().join("out"))
        .arg("--config")
        .arg(root().join("configs/synthetic.yaml"))
        .arg("--cache-dir")
        .arg(t.path().join("cache"))
        .output()
        .unwrap());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("simulated backends (geometry, segment, vlm)"),
        "only the used sections are named: {err}"
    );
    let r = run_json(&t.path().join("out"));
    assert_eq!(statuses(&r, "segment.track"), vec!["computed"], "{r}");
}

/// The matcher's model file is one of the files its backend declares, so replacing it in
/// place (same path, new bytes) recomputes the alignment and nothing upstream of it.
/// The simulated backends' ground truth is declared the same way and enters keys by content:
/// the same scene at another path reuses every model node's cache entry.
#[test]
fn backend_files_enter_cache_keys_by_content() {
    let t = tempfile::tempdir().unwrap();
    common::onnx_fixtures(&t.path().join("fx"));
    let scene = synth(t.path());
    let config = t.path().join("c.yaml");
    std::fs::write(
        &config,
        format!(
            "extends: {}\nbackends:\n  match: {{ backend: mast3r-onnx, model: fx/mast3r.onnx, input_width: 128 }}\n",
            root().join("configs/synthetic.yaml").display()
        ),
    )
    .unwrap();
    let cache = t.path().join("cache");
    let first = t.path().join("o1");
    let o = ok(run(&config, &scene, &cache, &first));
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(
        err.contains("simulated backends (") && err.contains("taken from --input video"),
        "the ground truth taken from -i must be said: {err}"
    );
    let r1 = run_json(&first);
    let aligned = statuses(&r1, "iterate");
    assert!(!aligned.is_empty(), "no object was aligned: {r1}");
    let s: Json =
        serde_json::from_slice(&std::fs::read(first.join("scene.json")).unwrap()).unwrap();
    let gt = &s["provenance"]["backends"]["segment"];
    assert_eq!(gt["simulated"], true, "{gt}");
    assert!(gt["ground_truth"]["blake3"].is_string(), "{gt}");
    assert_eq!(gt["ground_truth_from"], "--input video", "{gt}");
    assert!(!s["provenance"]["backends"]
        .to_string()
        .contains(&*scene.to_string_lossy()));

    // Same bytes: everything cached.
    let r2 = run_json(&{
        let o = t.path().join("o2");
        ok(run(&config, &scene, &cache, &o));
        o
    });
    assert!(statuses(&r2, "iterate").iter().all(|s| s == "cached"));

    // The model replaced in place by another export (same path, new bytes).
    std::fs::copy(
        t.path().join("fx/mast3r_community.onnx"),
        t.path().join("fx/mast3r.onnx"),
    )
    .unwrap();
    let r3 = run_json(&{
        let o = t.path().join("o3");
        ok(run(&config, &scene, &cache, &o));
        o
    });
    let re = statuses(&r3, "iterate");
    assert!(
        !re.is_empty() && re.iter().all(|s| s == "computed"),
        "alignment must recompute: {re:?}"
    );
    for ty in ["geometry.estimate", "segment.track", "asset.generate"] {
        assert!(
            statuses(&r3, ty).iter().all(|s| s == "cached"),
            "{ty} does not use the matcher: {r3}"
        );
    }

    // The scene copied elsewhere: the simulated backends' ground truth is the same content.
    let moved = t.path().join("elsewhere/scene");
    std::fs::create_dir_all(moved.parent().unwrap()).unwrap();
    let cp = std::process::Command::new("cp")
        .arg("-r")
        .arg(&scene)
        .arg(&moved)
        .status()
        .unwrap();
    assert!(cp.success());
    let r4 = run_json(&{
        let o = t.path().join("o4");
        ok(run(&config, &moved, &cache, &o));
        o
    });
    for ty in [
        "geometry.estimate",
        "segment.track",
        "discovery.progressive",
        "asset.generate",
        "iterate",
    ] {
        let st = statuses(&r4, ty);
        assert!(
            !st.is_empty() && st.iter().all(|s| s == "cached"),
            "{ty} after moving the scene: {st:?}"
        );
    }
}

/// `ras-nodes` depends on neither the synthetic benchmark nor the simulation, and no node
/// source names a simulator or ground truth.
#[test]
fn nodes_know_nothing_of_the_simulation() {
    let nodes = root().join("nodes/ras-nodes");
    let manifest = std::fs::read_to_string(nodes.join("Cargo.toml")).unwrap();
    for dep in ["ras-synth", "ras-sim"] {
        // The dependency itself, not a crate whose name starts the same (`ras-simready`).
        let depends = manifest.lines().any(|l| {
            let l = l.trim_start();
            l.strip_prefix(dep)
                .is_some_and(|rest| rest.starts_with(['.', ' ', '=']))
        });
        assert!(!depends, "ras-nodes depends on {dep}");
    }
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(dir).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(&p, out);
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
    }
    // Node files: one per node type in the stage folders, and the port types.
    let mut files = vec![nodes.join("src/data.rs")];
    for e in std::fs::read_dir(nodes.join("src")).unwrap().flatten() {
        if e.path().is_dir() {
            walk(&e.path(), &mut files);
        }
    }
    assert!(files.len() > 10);
    for f in files {
        let text = std::fs::read_to_string(&f).unwrap().to_lowercase();
        // (`ras_simready` and "simulator" are the physics-simulator export, not the simulated
        // models, so the crate is matched by its path separator and the word by "simulated".)
        for word in [
            "ras_sim::",
            "ras_sim;",
            "ras_synth",
            "simulated",
            "ground truth",
            "ground_truth",
            // A match on the simulated backend's name (the `sim` key of scene.json's physics
            // summary is no such thing).
            "\"sim\" =>",
            "== \"sim\"",
            "\"sim\" |",
        ] {
            assert!(!text.contains(word), "{} names `{word}`", f.display());
        }
    }
}

/// `extends:` overlays resolve, and `ras config show` prints every knob with its value.
#[test]
fn config_show_prints_the_resolved_overlay() {
    let out = ok(ras()
        .args(["config", "show"])
        .arg(root().join("configs/synthetic-classical-matcher.yaml"))
        .output()
        .unwrap());
    let text = String::from_utf8_lossy(&out.stdout);
    let v: serde_json::Value = serde_yaml_ng::from_str(&text).unwrap();
    assert_eq!(v["backends"]["match"]["backend"], "classical", "{text}");
    assert_eq!(v["backends"]["vlm"]["backend"], "sim", "{text}");
    assert_eq!(v["backends"]["vlm"]["miss_rate"], 0.15, "{text}");
    assert_eq!(v["backends"]["asset"]["rotation_error_deg"], 8.0, "{text}");
    assert!(
        v["backends"]["match"].get("max_features").is_some(),
        "{text}"
    );
}
