//! Shared fixtures: a tiny C3DR-Synth scene and a prediction folder built from its ground
//! truth under a known room-frame similarity, so every metric has a known answer.

#![allow(dead_code)]

use std::path::Path;

use nalgebra::{UnitQuaternion, Vector3};
use ras_scene::gltf::{write_glb, GltfNode, GltfScene};
use ras_scene::Sim3;
use ras_synth::{run_synth, Preset, SynthOptions};

/// Writes scene `seed` (small preset, 12 tiny frames) into `dir`.
pub fn synth_scene(dir: &Path) {
    let opts = SynthOptions {
        frames: Some(12),
        width: 96,
        height: 72,
        video: false,
        progress: false,
        ..SynthOptions::default()
    };
    run_synth(0, Preset::Small, dir, &opts).expect("synth scene");
}

/// The room frame of the crafted prediction: world -> room = yaw 30°, scale 1.25, shift in
/// xy (the floor stays at z = 0, as the pipeline's room frame guarantees).
pub fn world_to_room() -> Sim3 {
    Sim3::new(
        1.25,
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 30f64.to_radians()),
        Vector3::new(0.4, -0.3, 0.0),
    )
}

fn pose_json(p: &Sim3) -> serde_json::Value {
    let q = p.rotation.coords;
    let m = p.to_matrix();
    let rows: Vec<Vec<f64>> = (0..4)
        .map(|r| (0..4).map(|c| m[(r, c)]).collect())
        .collect();
    serde_json::json!({ "scale": p.scale, "rotation_xyzw": [q.x, q.y, q.z, q.w],
        "translation": [p.translation.x, p.translation.y, p.translation.z], "matrix": rows })
}

/// Writes a prediction that is the ground truth seen through [`world_to_room`]: same meshes,
/// same labels, relations copied from the ground truth, plus a `run.json`.
/// `drop` removes objects by index, `relabel` renames `(index, label)`.
pub fn gt_as_prediction(gt_dir: &Path, out: &Path, drop: &[usize], relabel: &[(usize, &str)]) {
    let s = ras_synth::load_scene(gt_dir).expect("load gt");
    std::fs::create_dir_all(out.join("objects")).unwrap();
    let w2r = world_to_room();
    let mut objects = Vec::new();
    let mut relations = Vec::new();
    for (i, (o, m)) in s.gt.objects.iter().zip(&s.meshes).enumerate() {
        if drop.contains(&i) {
            continue;
        }
        let label = relabel
            .iter()
            .find(|(j, _)| *j == i)
            .map_or(o.label.clone(), |(_, l)| l.to_string());
        let file = format!("objects/{}_{}.glb", o.id, label.replace(' ', "_"));
        let g = GltfScene {
            meshes: vec![(label.clone(), m.clone())],
            nodes: vec![GltfNode::with_pose(
                label.clone(),
                Some(0),
                &Sim3::identity(),
            )],
        };
        std::fs::write(out.join(&file), write_glb(&g).unwrap()).unwrap();
        let pose = w2r.compose(&o.pose.to_sim3());
        objects.push(serde_json::json!({ "id": o.id, "label": label, "file": file, "pose": pose_json(&pose) }));
        for r in &o.relations {
            let v = serde_json::to_value(r).unwrap();
            if v["relation"] == "supported_by" {
                let t = &v["target"];
                let target_object = t.get("object").and_then(|x| x.as_u64());
                relations.push(serde_json::json!({ "object": o.id, "relation": "supported_by",
                    "target_object": target_object, "target": if target_object.is_some() { "object" } else { "floor" } }));
            } else {
                relations.push(serde_json::json!({ "object": o.id, "relation": v["relation"], "target_object": null, "target": "wall" }));
            }
        }
    }
    let scene = serde_json::json!({ "schema": "ras.scene/1", "objects": objects, "relations": relations, "walls": [] });
    std::fs::write(
        out.join("scene.json"),
        serde_json::to_vec_pretty(&scene).unwrap(),
    )
    .unwrap();
    let run = serde_json::json!({ "schema": "ras.run/1", "graph": "graphs/replicate.yaml", "graph_hash": "x",
        "status": "ok", "seconds": 3.5, "nodes": [
            { "id": "a", "object": null, "type": "asset.generate", "status": "computed", "seconds": 1.0, "error": null },
            { "id": "a", "object": "2", "type": "asset.generate", "status": "cached", "seconds": 0.01, "saved_seconds": 2.0, "error": null } ] });
    std::fs::write(out.join("run.json"), serde_json::to_vec(&run).unwrap()).unwrap();
}
