//! `export.scene`: `scene.glb`, `objects/*.glb`, `scene.json` and preview images.
//!
//! `scene.json` is [`ras_scene::scene_json::SceneJson`] (`ras.scene/1`, documented there), the
//! same structs `ras eval` reads it with.
//! Object poses map the asset's canonical frame (y up, +z front) into the room frame; the same
//! transform is each node's matrix in `scene.glb`, whose `extras` carry id, label and relations.

use ras_engine::{
    Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs, ParamKind, PortType,
};
use ras_render::{RenderObject, RenderOptions};
use ras_scene::gltf::{write_glb, GltfNode, GltfScene};
use ras_scene::scene_json::{Pose, SceneJson, SceneObject, SCENE_SCHEMA};
use ras_scene::Sim3;

use crate::data::{input, FileSet, Scene};

/// The `export.scene` node type: glTF, `scene.json` and previews (module docs).
pub struct ExportScene(NodeManifest);

impl ExportScene {
    /// The node type with its manifest (ports, params), for the registry.
    pub fn new() -> Self {
        ExportScene(
            NodeManifest::new("export.scene", "1", "Writes scene.glb (glTF 2.0, one named node per object), objects/*.glb, scene.json and preview PNGs.")
                .input("scene", PortType::Scene, "the scene")
                .output("files", PortType::Files, "files for the output folder")
                .param("previews", ParamKind::Int { min: Some(0), max: Some(16) }, Some(serde_json::json!(3)), "preview viewpoints (renders of the prediction from cameras of the video)")
                .param("provenance", ParamKind::Json, Some(serde_json::json!({})), "extra provenance to record in scene.json"),
        )
    }
}

impl Default for ExportScene {
    fn default() -> Self {
        Self::new()
    }
}

impl Node for ExportScene {
    fn manifest(&self) -> &NodeManifest {
        &self.0
    }

    fn run(&self, ctx: &NodeContext<'_>, inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        let scene: Scene = input(inputs, "scene")?;
        let mut files = FileSet::new();
        let mut gl = GltfScene::default();
        let mut objects_json = Vec::new();
        for o in &scene.objects {
            let stem = format!("{}_{}", o.id, ras_scene::sanitise(&o.label));
            let rels: Vec<_> = scene
                .relations
                .iter()
                .filter(|r| r.object == o.id)
                .collect();
            let mut node = GltfNode::with_pose(stem.clone(), Some(gl.meshes.len()), &o.pose);
            node.extras = serde_json::json!({ "id": o.id, "label": o.label, "relations": rels });
            gl.meshes.push((stem.clone(), o.mesh.clone()));
            gl.nodes.push(node);
            let single = GltfScene {
                meshes: vec![(stem.clone(), o.mesh.clone())],
                nodes: vec![GltfNode::with_pose(
                    stem.clone(),
                    Some(0),
                    &Sim3::identity(),
                )],
            };
            let file = format!("objects/{stem}.glb");
            files.add(
                file.clone(),
                write_glb(&single).map_err(|e| NodeError::failed(format!("glb: {e}")))?,
            );
            objects_json.push(SceneObject {
                id: o.id,
                label: o.label.clone(),
                file,
                pose: Pose::from(&o.pose),
                initial_pose: Some(Pose::from(&o.initial_pose)),
                alignment: o.alignment.clone(),
                iou_history: o.iou_history.clone(),
                view_frame: Some(o.view_frame),
                physics: None,
            });
        }
        files.add(
            "scene.glb",
            write_glb(&gl).map_err(|e| NodeError::failed(format!("glb: {e}")))?,
        );
        let json = SceneJson {
            schema: SCENE_SCHEMA.into(),
            frame: "room frame: metres when a scale source was used, z up, floor z = 0; poses map asset canonical axes (y up, +z front) into it".into(),
            objects: objects_json,
            relations: scene.relations.clone(),
            walls: scene.walls.clone(),
            refinement: scene.refinement.clone(),
            world_to_room: Some(Pose::from(&scene.world_to_room)),
            provenance: ctx.params.get("provenance").cloned().unwrap_or_default(),
            sim: None,
        };
        files.add(
            "scene.json",
            serde_json::to_vec_pretty(&json).map_err(|e| NodeError::failed(e.to_string()))?,
        );
        // Previews of the prediction from the video's cameras (comparisons against a reference
        // scene are the evaluation's business: `ras eval`).
        let n = ctx.params.usize("previews")?;
        if n > 0 && !scene.cameras.is_empty() && !scene.objects.is_empty() {
            let r = crate::render::renderer()?;
            let picks: Vec<usize> = (0..n).map(|i| i * scene.cameras.len() / n).collect();
            let cams: Vec<_> = picks.iter().map(|&i| scene.cameras[i]).collect();
            let objs: Vec<RenderObject> = scene
                .objects
                .iter()
                .enumerate()
                .map(|(i, o)| RenderObject {
                    mesh: &o.mesh,
                    pose: o.pose,
                    id: i as u32 + 1,
                })
                .collect();
            let opts = RenderOptions {
                background: [0.15, 0.15, 0.18],
                ..RenderOptions::default()
            };
            let pred = r
                .render(&objs, &cams, &opts)
                .map_err(|e| NodeError::failed(format!("render: {e}")))?;
            for (k, p) in pred.iter().enumerate() {
                files.add(
                    format!("previews/view{k}.png"),
                    ras_backends::image_util::encode_png(&p.rgb).map_err(NodeError::failed)?,
                );
            }
        }
        Ok(NodeOutputs::new().with("files", files.into_value()))
    }
}

#[cfg(test)]
mod tests {

    #[test]
    fn labels_become_safe_file_names() {
        assert_eq!(ras_scene::sanitise("Table Lamp"), "table_lamp");
        assert_eq!(ras_scene::sanitise("../../etc/passwd"), "etc_passwd");
        assert_eq!(ras_scene::sanitise("a/b\\c\u{0}d"), "a_b_c_d");
        assert_eq!(ras_scene::sanitise(".."), "object");
        assert_eq!(ras_scene::sanitise(""), "object");
        assert!(ras_scene::sanitise(&"x".repeat(100)).len() <= 48);
    }
}
