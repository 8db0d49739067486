//! Shared fixtures: a tiny C3DR-Synth scene and a prediction folder built from its ground
//! truth under a known room-frame similarity, so every metric has a known answer.

#![allow(dead_code)]

use std::path::Path;

use nalgebra::{UnitQuaternion, Vector3};
use ras_scene::gltf::{write_glb, GltfNode, GltfScene};
use ras_scene::Sim3;
use ras_synth::{run_synth, Preset, SynthOptions};

/// Fast evaluation options sized for the 96×72 scenes of [`synth_scene_seeded`]: every fourth
/// camera rendered at the frames' own size.
pub fn small_opts() -> ras_eval::EvalOptions {
    ras_eval::EvalOptions {
        view_stride: 4,
        render_width: 96,
        render_height: 72,
        ..ras_eval::EvalOptions::fast()
    }
}

/// Writes scene 0 (small preset, 12 tiny frames) into `dir`.
pub fn synth_scene(dir: &Path) {
    synth_scene_seeded(dir, 0, Preset::Small);
}

/// Writes scene `seed` of `preset` (12 tiny frames) into `dir`.
pub fn synth_scene_seeded(dir: &Path, seed: u64, preset: Preset) {
    let opts = SynthOptions {
        frames: Some(12),
        width: 96,
        height: 72,
        video: false,
        ..SynthOptions::default()
    };
    run_synth(seed, preset, dir, &opts).expect("synth scene");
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

/// How [`write_prediction`] derives a prediction from the ground truth.
#[derive(Clone)]
pub struct PredSpec {
    /// World -> prediction room frame.
    pub world_to_room: Sim3,
    /// Objects left out (ground-truth indices).
    pub drop: Vec<usize>,
    /// `(index, label)` renames.
    pub relabel: Vec<(usize, String)>,
    /// `(index, world offset in metres)` displacements, applied before `world_to_room`.
    pub offsets: Vec<(usize, Vector3<f64>)>,
    /// Objects whose relations are not written (as if refinement had not labelled them).
    pub unlabelled: Vec<usize>,
    /// Write the objects in reverse order.
    pub reverse: bool,
    /// Give the second object the first one's id.
    pub duplicate_id: bool,
}

impl Default for PredSpec {
    fn default() -> Self {
        PredSpec {
            world_to_room: world_to_room(),
            drop: Vec::new(),
            relabel: Vec::new(),
            offsets: Vec::new(),
            unlabelled: Vec::new(),
            reverse: false,
            duplicate_id: false,
        }
    }
}

/// [`world_to_room`] followed by a yaw of `degrees` about the room's z axis.
pub fn world_to_room_yawed(degrees: f64) -> Sim3 {
    let yaw = Sim3::new(
        1.0,
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), degrees.to_radians()),
        Vector3::zeros(),
    );
    yaw.compose(&world_to_room())
}

/// Writes a prediction that is the ground truth seen through [`world_to_room`]: same meshes,
/// same labels, relations copied from the ground truth, plus a `run.json`.
/// `drop` removes objects by index, `relabel` renames `(index, label)`.
pub fn gt_as_prediction(gt_dir: &Path, out: &Path, drop: &[usize], relabel: &[(usize, &str)]) {
    write_prediction(
        gt_dir,
        out,
        &PredSpec {
            drop: drop.to_vec(),
            relabel: relabel.iter().map(|(i, l)| (*i, l.to_string())).collect(),
            ..PredSpec::default()
        },
    );
}

/// Writes a prediction derived from the ground truth as `spec` says.
pub fn write_prediction(gt_dir: &Path, out: &Path, spec: &PredSpec) {
    let s = ras_synth::load_scene(gt_dir).expect("load gt");
    std::fs::create_dir_all(out.join("objects")).unwrap();
    let w2r = spec.world_to_room;
    let mut objects = Vec::new();
    let mut relations = Vec::new();
    let mut first_id = None;
    for (i, (o, m)) in s.gt.objects.iter().zip(&s.meshes).enumerate() {
        if spec.drop.contains(&i) {
            continue;
        }
        let label = spec
            .relabel
            .iter()
            .find(|(j, _)| *j == i)
            .map_or(o.label.clone(), |(_, l)| l.clone());
        let id = match first_id {
            Some(f) if spec.duplicate_id && objects.len() == 1 => f,
            _ => o.id,
        };
        first_id.get_or_insert(o.id);
        let file = format!("objects/{}_{}_{i}.glb", id, label.replace(' ', "_"));
        let g = GltfScene {
            meshes: vec![(label.clone(), m.clone())],
            nodes: vec![GltfNode::with_pose(
                label.clone(),
                Some(0),
                &Sim3::identity(),
            )],
        };
        std::fs::write(out.join(&file), write_glb(&g).unwrap()).unwrap();
        let mut world = o.pose.to_sim3();
        if let Some((_, d)) = spec.offsets.iter().find(|(j, _)| *j == i) {
            world.translation += d;
        }
        let pose = w2r.compose(&world);
        objects.push(
            serde_json::json!({ "id": id, "label": label, "file": file, "pose": pose_json(&pose) }),
        );
        if spec.unlabelled.contains(&i) {
            continue;
        }
        for r in &o.relations {
            let v = serde_json::to_value(r).unwrap();
            if v["relation"] == "supported_by" {
                let t = &v["target"];
                let target_object = t.get("object").and_then(|x| x.as_u64());
                relations.push(serde_json::json!({ "object": id, "relation": "supported_by",
                    "target_object": target_object, "target": if target_object.is_some() { "object" } else { "floor" } }));
            } else {
                relations.push(serde_json::json!({ "object": id, "relation": v["relation"], "target_object": null, "target": "wall" }));
            }
        }
    }
    if spec.reverse {
        objects.reverse();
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
