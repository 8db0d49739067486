//! `export.sim` end to end: the full graph's `sim/` folder loads in the real simulators
//! (MuJoCo, usd-core's compliance checker, yourdfpy + PyBullet through
//! `scripts/sim_check.py`), `scene.json` carries each object's physics, and `ras eval` reports
//! the MuJoCo settle test of the reconstruction beside the ground truth's.
//!
//! Needs the Python packages of `scripts/setup` (mujoco, usd-core, yourdfpy, pybullet);
//! set RAS_SKIP_SIM_CHECK=1 to skip the simulator part on a machine without them.

mod common;

use common::{ok, ras, root, run_graph, synth_small};

use std::path::Path;
use std::process::Command;

use serde_json::Value as Json;

fn json(p: &Path) -> Json {
    serde_json::from_slice(&std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display())))
        .unwrap()
}

#[test]
fn the_full_graph_writes_a_sim_folder_that_loads_and_settles_in_the_real_simulators() {
    let t = tempfile::tempdir().unwrap();
    let scene = t.path().join("scene");
    synth_small(&scene, 1, 60);
    let out = t.path().join("out");
    run_graph(
        "graphs/replicate.yaml",
        &scene,
        &t.path().join("cache"),
        &out,
        &[],
    );
    let sim = out.join("sim");
    for f in [
        "scene.xml",
        "scene.usda",
        "scene.urdf.json",
        "room.urdf",
        "physics.json",
    ] {
        assert!(sim.join(f).is_file(), "sim/{f} missing");
    }
    // scene.json: every object gained its physics, and the values agree with physics.json.
    let sj = json(&out.join("scene.json"));
    let phys = json(&sim.join("physics.json"));
    let objects = sj["objects"].as_array().unwrap();
    assert!(!objects.is_empty());
    for o in objects {
        let p = &o["physics"];
        let (mass, vol, density) = (
            p["mass"].as_f64().unwrap(),
            p["volume"].as_f64().unwrap(),
            p["density"].as_f64().unwrap(),
        );
        assert!(
            mass > 0.0 && (mass - vol * density).abs() <= 1e-9 * mass,
            "{o}"
        );
        assert!(p["collision"]["hulls"].as_u64().unwrap() >= 1);
        assert!(
            p["collision"]["surface_containment"].as_f64().unwrap() >= 0.95,
            "{o}"
        );
        let urdf = p["urdf"].as_str().unwrap();
        assert!(out.join(urdf).is_file(), "{urdf}");
        let same = phys["objects"]
            .as_array()
            .unwrap()
            .iter()
            .find(|q| q["id"] == o["id"])
            .unwrap();
        assert_eq!(same["mass"], p["mass"]);
    }
    assert_eq!(sj["sim"]["physics"], "sim/physics.json");

    if std::env::var_os("RAS_SKIP_SIM_CHECK").is_some() {
        return;
    }
    let report = t.path().join("check.json");
    let check = Command::new("python3")
        .arg(root().join("scripts/sim_check.py"))
        .arg("all")
        .arg(&sim)
        .arg("--json")
        .arg(&report)
        .output()
        .expect("python3 is needed");
    assert!(
        check.status.success(),
        "{}",
        String::from_utf8_lossy(&check.stderr)
    );
    eprintln!("{}", String::from_utf8_lossy(&check.stderr));
    let r = json(&report);
    for c in ["mujoco", "usd", "urdf"] {
        assert!(
            r[c].get("unavailable").is_none(),
            "{c}: {} (run scripts/setup, or set RAS_SKIP_SIM_CHECK=1)",
            r[c]["unavailable"]
        );
    }
    let m = &r["mujoco"];
    assert_eq!(m["warnings"], serde_json::json!([]), "MuJoCo warnings: {m}");
    assert_eq!(m["runtime_warnings"], serde_json::json!({}), "{m}");
    assert!(m["dynamic_bodies"].as_u64().unwrap() >= 1);
    let u = &r["usd"];
    assert_eq!(u["errors"], serde_json::json!([]), "USD checker: {u}");
    assert_eq!(u["ok"], true, "{u}");
    assert!(u["rigid_bodies"].as_u64().unwrap() >= 1 && u["mesh_colliders"].as_u64().unwrap() >= 1);
    let b = &r["urdf"];
    assert_eq!(b["errors"], serde_json::json!([]), "URDF: {b}");
    assert_eq!(b["parsed"].as_array().unwrap().len(), objects.len());

    // ras eval: the MuJoCo column for the reconstruction and the ground truth's settle test.
    let eval = t.path().join("report.json");
    ok(ras()
        .args(["eval", "--pred"])
        .arg(&out)
        .arg("--gt")
        .arg(&scene)
        .arg("--out")
        .arg(&eval)
        .output()
        .unwrap());
    let e = json(&eval);
    let mj = &e["mujoco"];
    assert_eq!(mj["available"], true, "{mj}");
    let gt = &mj["ground_truth"];
    eprintln!(
        "MuJoCo settle: prediction {}, ground truth {}",
        mj["prediction"], gt
    );
    assert_eq!(gt["warnings"], 0, "{gt}");
    // Ground-truth placement is physically valid, so it must stay put: 2 cm, 5 degrees.
    assert!(gt["max_displacement"].as_f64().unwrap() <= 0.02, "{gt}");
    assert!(gt["max_tilt_degrees"].as_f64().unwrap() <= 5.0, "{gt}");
    assert_eq!(
        mj["prediction"]["max_displacement"], m["max_displacement"],
        "eval and sim_check disagree"
    );

    // The VLM material variant: one query per object, everything upstream from the cache (the
    // exporters rerun: their provenance names the graph), and every exported object's material
    // chosen by the VLM.
    let out2 = t.path().join("out-materials");
    let run = run_graph(
        "graphs/variants/vlm-materials.yaml",
        &scene,
        &t.path().join("cache"),
        &out2,
        &[],
    );
    assert_eq!(run["status"], "ok", "{run}");
    for n in run["nodes"].as_array().unwrap() {
        let want = if ["materials", "export", "sim"].contains(&n["id"].as_str().unwrap()) {
            "computed"
        } else {
            "cached"
        };
        assert_eq!(n["status"], want, "{n}");
    }
    let s2 = json(&out2.join("scene.json"));
    let physics: Vec<&Json> = s2["objects"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|o| o.get("physics"))
        .collect();
    assert!(!physics.is_empty());
    for p in physics {
        assert_eq!(p["material_source"], "vlm", "{p}");
    }
}
