//! `scene.assemble`: the aligned objects expressed in the room frame, with the scene graph
//! (supporters the VLM named by a label resolved to the object under each one) and the cameras.
//!
//! Assembly is separate from the rule refiner (`refine.apply_rules`, Scene → Scene) so that the
//! no-refinement ablation is a rewiring: the export reads this node's scene directly. A scene
//! straight from here reports `refinement: none`.

use ras_engine::{
    Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs, ParamKind, PortType,
};

use super::duplicates::merge_duplicates;
use super::lifted::onto_lifted_points;
use crate::data::{
    input, input_list, Geometry, Instance, Object, PortData, Relations, Room, Scene,
};
use crate::refine::apply_rules::resolve_supporters;

/// The `scene.assemble` node type: objects and scene graph in the room frame (module docs).
pub struct Assemble(NodeManifest);

impl Assemble {
    /// The node type with its manifest (ports, params), for the registry.
    pub fn new() -> Self {
        Assemble(
            NodeManifest::new("scene.assemble", "4", "Assembles the aligned objects, the scene graph and the cameras in the room frame (Stage 5).")
                .input("objects", PortType::list_of(PortType::Object), "aligned objects (world frame)")
                .input("relations", PortType::Relations, "the scene graph")
                .input("room", PortType::Json, "the room frame")
                .input("geometry", PortType::Geometry, "cameras (carried into the scene)")
                .optional_input("instances", PortType::list_of(PortType::Instance), "the instances the objects were aligned to: an object the alignment put plainly away from its instance's lifted points (onto a look-alike neighbour) is moved onto them (scene::lifted)")
                .param("merge_duplicates", ParamKind::Bool, Some(serde_json::json!(true)), "drop the worse-aligned copy of an object reconstructed twice: two objects of one concept whose boxes share at least 30% of the smaller box (scene::duplicates); off in the no-dedup ablation, which removes deduplication whole")
                .output("scene", PortType::Scene, "the scene in the room frame, unrefined"),
        )
    }
}

impl Default for Assemble {
    fn default() -> Self {
        Self::new()
    }
}

impl Node for Assemble {
    fn manifest(&self) -> &NodeManifest {
        &self.0
    }

    fn run(&self, ctx: &NodeContext<'_>, inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        let mut objects: Vec<Object> = input_list(inputs, "objects")?;
        let mut relations: Relations = input(inputs, "relations")?;
        let room: Room = input(inputs, "room")?;
        let g: Geometry = input(inputs, "geometry")?;
        for o in &mut objects {
            o.pose = room.world_to_room.compose(&o.pose);
        }
        if inputs.get_opt("instances").is_some() {
            let instances: Vec<Instance> = input_list(inputs, "instances")?;
            let moved = onto_lifted_points(&mut objects, &instances, &room.world_to_room);
            tracing::debug!(
                moved = moved.len(),
                "objects checked against their lifted points"
            );
        }
        if ctx.params.bool("merge_duplicates")? {
            let merged = merge_duplicates(&mut objects, &mut relations.0);
            tracing::debug!(merged = merged.len(), "objects reconstructed twice");
        }
        // The scene graph is completed here, not by the rules: a scene that is not refined
        // still exports its relations.
        resolve_supporters(&objects, &mut relations);
        let to_world = room.world_to_room.inverse();
        let cameras = g
            .cameras
            .iter()
            .map(|c| {
                // room -> camera = (world -> camera) ∘ (room -> world), re-expressed as a rigid
                // camera in metric room units.
                let s = to_world.scale;
                let rot = c.world_to_camera.rotation * to_world.rotation;
                let t = c.world_to_camera.rotation * to_world.translation
                    + c.world_to_camera.translation.vector;
                ras_scene::Camera {
                    intrinsics: c.intrinsics,
                    world_to_camera: nalgebra::Isometry3::from_parts((t / s).into(), rot),
                }
            })
            .collect();
        let scene = Scene {
            objects,
            relations: relations.0,
            world_to_room: room.world_to_room,
            walls: room.walls,
            cameras,
            camera_frames: g.frames.clone(),
            refinement: "none".into(),
        };
        crate::record::emit(ctx, || crate::record::Artefact::Assembled(&scene));
        Ok(NodeOutputs::new().with("scene", scene.to_value()))
    }
}
