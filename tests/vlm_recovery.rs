//! A VLM server that fails and then recovers, and ground truth edited in place, end to end
//! through `ras run` and its cache.
//!
//! The VLM is the real OpenAI client (`backend: openai`) talking to a protocol-faithful server
//! that this test hosts: the simulated VLM behind `ras_sim::vlm_server`, wrapped so that it
//! answers HTTP 500 to relation queries while it is "down". Discovery queries always succeed, so
//! only the relation stage is hurt, as when a server falls over halfway through a batch.

mod common;

use std::collections::BTreeSet;
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;

use common::{ok, ras, root};
use ras_backends::vlm_prompts::{parse_prompt, PromptKind};
use ras_sim::vlm::{SimVlm, SimVlmConfig};
use ras_sim::vlm_server::{SimAnswerer, SimFaults, SimRequest, SimVlmServer};

fn run_json(out: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(out.join("run.json")).unwrap()).unwrap()
}

/// `id -> status` of every node record in `run.json`.
fn statuses(run: &serde_json::Value) -> Vec<(String, String)> {
    run["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| {
            (
                n["id"].as_str().unwrap().to_string(),
                n["status"].as_str().unwrap().to_string(),
            )
        })
        .collect()
}

/// Relation of every edge the VLM itself gave (no `reason`: the refiner inferred none of it).
fn vlm_relation_kinds(out: &Path) -> Vec<String> {
    relations(out)
        .into_iter()
        .filter(|(_, _, reason)| reason.is_empty())
        .map(|(kind, _, _)| kind)
        .collect()
}

/// `(relation, target, reason)` of every edge of the exported scene graph; `reason` is
/// non-empty where the refiner inferred the edge from geometry.
fn relations(out: &Path) -> Vec<(String, String, String)> {
    let s: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("scene.json")).unwrap()).unwrap();
    s["relations"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            (
                r["relation"].as_str().unwrap().to_string(),
                r["target"].as_str().unwrap_or("").to_string(),
                r["reason"].as_str().unwrap_or("").to_string(),
            )
        })
        .collect()
}

#[test]
fn a_vlm_outage_degrades_the_run_and_the_next_run_recovers_only_what_it_lost() {
    let t = tempfile::tempdir().unwrap();
    let scene = t.path().join("scene");
    ok(ras()
        .args(["synth", "--seed", "2", "--frames", "24", "--out"])
        .arg(&scene)
        .output()
        .unwrap());

    let sim = Arc::new(
        SimVlm::new(
            ras_sim::scene(&scene).unwrap(),
            SimVlmConfig {
                ground_truth: scene.clone(),
                ..SimVlmConfig::default()
            },
        )
        .unwrap(),
    );
    let down = Arc::new(AtomicBool::new(true));
    let refused = Arc::new(AtomicUsize::new(0));
    let answerer = {
        let (down, refused) = (down.clone(), refused.clone());
        move |req: &SimRequest| -> Result<String, String> {
            let is_relation = matches!(parse_prompt(&req.text), Some(PromptKind::Relation { .. }));
            if is_relation && down.load(Ordering::SeqCst) {
                refused.fetch_add(1, Ordering::SeqCst);
                return Err("upstream model worker crashed".into());
            }
            sim.answer(req)
        }
    };
    let server = SimVlmServer::start(Arc::new(answerer), "sim-vlm", SimFaults::default()).unwrap();

    let config = t.path().join("cfg.yaml");
    std::fs::write(
        &config,
        format!(
            "extends: {}\nbackends:\n  vlm: {{ backend: openai, base_url: \"{}\", model: sim-vlm, max_retries: 0, timeout_s: 30 }}\n",
            root().join("configs/synthetic.yaml").display(),
            server.base_url()
        ),
    )
    .unwrap();
    let cache = t.path().join("cache");
    let run = |out: &Path| {
        ras()
            .arg("run")
            .arg(root().join("graphs/replicate.yaml"))
            .arg("-i")
            .arg(format!("video={}", scene.display()))
            .arg("-o")
            .arg(out)
            .arg("--config")
            .arg(&config)
            .arg("--cache-dir")
            .arg(&cache)
            .output()
            .unwrap()
    };

    // 1. The server refuses every relation query: the run completes, degraded.
    let out1 = t.path().join("out1");
    let o = ok(run(&out1));
    let r1 = run_json(&out1);
    assert_eq!(
        r1["status"],
        "degraded",
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(refused.load(Ordering::SeqCst) > 0);
    let s1 = statuses(&r1);
    let degraded: BTreeSet<&str> = s1
        .iter()
        .filter(|(_, s)| s == "degraded")
        .map(|(id, _)| id.as_str())
        .collect();
    assert_eq!(degraded, BTreeSet::from(["relations"]), "{s1:?}");
    // No answer from the VLM: every edge is the refiner's, inferred from geometry
    // (`refine.apply_rules`: wall mounts for thin objects flat against a wall, the surface
    // under the footprint or the floor for the rest), and says why.
    let rels1 = relations(&out1);
    assert!(!rels1.is_empty());
    assert!(
        rels1
            .iter()
            .all(|(k, _, reason)| k != "none" && !reason.is_empty()),
        "{rels1:?}"
    );

    // 2. The server is back: the relations are asked again and answered, the run is ok, and
    //    nothing upstream of the relation stage is recomputed.
    down.store(false, Ordering::SeqCst);
    let out2 = t.path().join("out2");
    let o = ok(run(&out2));
    let r2 = run_json(&out2);
    assert_eq!(r2["status"], "ok", "{}", String::from_utf8_lossy(&o.stderr));
    let s2 = statuses(&r2);
    let downstream = ["relations", "layout", "scene", "export", "previews", "sim"];
    for (id, status) in &s2 {
        if downstream.contains(&id.as_str()) {
            assert_ne!(status, "degraded", "{id} still degraded: {s2:?}");
        } else {
            assert_eq!(status, "cached", "{id} was recomputed: {s2:?}");
        }
    }
    assert!(s2
        .iter()
        .any(|(id, s)| id == "relations" && s == "computed"));
    let kinds = vlm_relation_kinds(&out2);
    assert!(
        kinds.iter().filter(|k| *k != "none").count() * 2 > rels1.len(),
        "most objects should now have a relation from the VLM: {kinds:?}"
    );

    // 3. The same again: all cached.
    let out3 = t.path().join("out3");
    ok(run(&out3));
    assert!(statuses(&run_json(&out3))
        .iter()
        .all(|(_, s)| s == "cached"));

    // 4. Ground truth edited in place (same path, new bytes): every node whose simulated backend
    //    reads it is recomputed, not served stale from the cache.
    let gt = scene.join("gt/scene.json");
    let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(&gt).unwrap()).unwrap();
    v["objects"][0]["synonyms"]
        .as_array_mut()
        .unwrap()
        .push("thing".into());
    std::fs::write(&gt, serde_json::to_vec_pretty(&v).unwrap()).unwrap();
    let out4 = t.path().join("out4");
    ok(run(&out4));
    let s4 = statuses(&run_json(&out4));
    let status = |id: &str| s4.iter().find(|(i, _)| i == id).map(|(_, s)| s.as_str());
    for id in ["geometry", "tracks", "objects/asset"] {
        assert_eq!(
            status(id),
            Some("computed"),
            "{id} ignored the edit: {s4:?}"
        );
    }
    // The VLM here is the `openai` backend, whose config names no ground truth (the test's
    // server holds it in memory), so discovery is rightly not recomputed.
    assert_eq!(status("categories"), Some("cached"), "{s4:?}");
}
