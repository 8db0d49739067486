//! `export.sim`: the scene as simulator-ready assets in `sim/` (MuJoCo `scene.xml`, OpenUSD
//! `scene.usda` with UsdPhysics, one URDF per object plus `scene.urdf.json`), each object with
//! convex collision hulls, a mass, an inertia tensor and contact material. The algorithms and
//! writers are `ras-simready`; this node only maps the `Scene` port onto it.
//!
//! Objects attached to or embedded in a wall are static; everything else is a free rigid body.
//! When `files` (the output of `export.scene`) is connected, its files pass through and each
//! object of its `scene.json` gains a `physics` field (material, density, friction,
//! restitution, volume, mass, centre of mass, inertia, collision summary), plus a top-level
//! `sim` summary, so one output folder describes the scene once.

use std::collections::HashMap;

use ras_engine::{
    Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs, ParamKind, PortType, Value,
};
use ras_scene::scene_json::SceneJson;
use ras_simready::{ExportSettings, HullSettings, Material, Method, ObjectInput, RoomInput};

use crate::data::{input, FileSet, Relation, Scene};

/// The `export.sim` node type: the simulator scenes under `sim/` (module docs).
pub struct ExportSim(NodeManifest);

impl ExportSim {
    /// The node type with its manifest (ports, params), for the registry.
    pub fn new() -> Self {
        let d = HullSettings::default();
        ExportSim(
            NodeManifest::new("export.sim", "1", "Writes sim/: MuJoCo scene.xml, OpenUSD scene.usda (UsdPhysics), per-object URDFs + scene.urdf.json, with convex collision hulls, mass, inertia, friction and restitution.")
                .input("scene", PortType::Scene, "the scene (room frame)")
                .optional_input("files", PortType::Files, "export.scene's files: passed through, scene.json gains per-object `physics`")
                .optional_input("materials", PortType::Json, "refine.materials' answers {\"<id>\": \"<material>\"}: they replace the category's material; the `materials` param still wins")
                .output("files", PortType::Files, "sim/ files (and the passed-through files)")
                .param("decomposition", ParamKind::Enum { choices: vec!["vhacd".into(), "coacd".into(), "single".into()] }, Some(serde_json::json!("vhacd")), "convex decomposition: V-HACD (built in), CoACD (Python package `coacd`, an error where it is not installed; ~20 s per object), or one hull per object")
                .param("max_hulls", ParamKind::Int { min: Some(1), max: Some(64) }, Some(serde_json::json!(d.max_hulls)), "most convex hulls per object from a decomposition")
                .param("max_parts", ParamKind::Int { min: Some(1), max: Some(256) }, Some(serde_json::json!(d.max_parts)), "most exact part hulls for an object made of separate closed convex parts (boards, legs, books)")
                .param("resolution", ParamKind::Int { min: Some(16), max: Some(256) }, Some(serde_json::json!(d.resolution)), "V-HACD voxel resolution")
                .param("concavity", ParamKind::Float { min: Some(0.0005), max: Some(0.5) }, Some(serde_json::json!(d.concavity)), "V-HACD maximum concavity")
                .param("coacd_threshold", ParamKind::Float { min: Some(0.01), max: Some(1.0) }, Some(serde_json::json!(d.coacd_threshold)), "CoACD concavity threshold")
                .param("single_below", ParamKind::Float { min: Some(0.0), max: None }, Some(serde_json::json!(d.single_below)), "objects with a smaller bbox diagonal (m) get one hull")
                .param("max_volume_ratio", ParamKind::Float { min: Some(1.0), max: None }, Some(serde_json::json!(d.max_volume_ratio)), "bound on hull volume / mesh volume (finer V-HACD retries while above; reported per object)")
                .param("materials", ParamKind::Json, Some(serde_json::json!({})), "material overrides: {\"<id or label>\": \"wood|metal|plastic|upholstery|glass|paper|cardboard|ceramic|stone\"}"),
        )
    }
}

impl Default for ExportSim {
    fn default() -> Self {
        Self::new()
    }
}

/// Hung on or built into a wall: static in the simulator.
fn wall_mounted(r: &Relation) -> bool {
    r.relation.is_wall_mount()
}

fn settings(ctx: &NodeContext<'_>) -> Result<ExportSettings, NodeError> {
    let p = ctx.params;
    let method = Method::parse(p.str("decomposition")?).ok_or_else(|| NodeError::Param {
        param: "decomposition".into(),
        message: "unknown method".into(),
    })?;
    let hulls = HullSettings {
        method,
        max_hulls: p.usize("max_hulls")? as u32,
        max_parts: p.usize("max_parts")? as u32,
        resolution: p.usize("resolution")? as u32,
        concavity: p.f64("concavity")?,
        coacd_threshold: p.f64("coacd_threshold")?,
        single_below: p.f64("single_below")?,
        max_volume_ratio: p.f64("max_volume_ratio")?,
        ..HullSettings::default()
    };
    Ok(ExportSettings {
        hulls,
        ..ExportSettings::default()
    })
}

fn overrides(ctx: &NodeContext<'_>) -> Result<Vec<(String, Material)>, NodeError> {
    let Some(map) = ctx.params.get("materials").and_then(|m| m.as_object()) else {
        return Ok(Vec::new());
    };
    map.iter()
        .map(|(k, v)| {
            let m = v.as_str().and_then(Material::parse).ok_or_else(|| NodeError::Param {
                param: "materials".into(),
                message: format!("`{k}`: {v} is not one of wood, metal, plastic, upholstery, glass, paper, cardboard, ceramic, stone"),
            })?;
            Ok((k.clone(), m))
        })
        .collect()
}

/// The VLM's materials by object id (the optional `materials` input).
fn asked_materials(inputs: &NodeInputs) -> Result<HashMap<usize, Material>, NodeError> {
    let Some(v) = inputs.get_opt("materials") else {
        return Ok(HashMap::new());
    };
    let bad = |why: String| NodeError::input("materials", why);
    let map = v
        .meta
        .as_object()
        .ok_or_else(|| bad("expected an object {\"<id>\": \"<material>\"}".into()))?;
    map.iter()
        .map(|(k, m)| {
            let id = k
                .parse::<usize>()
                .map_err(|_| bad(format!("`{k}` is not an object id")))?;
            let m = m
                .as_str()
                .and_then(Material::parse)
                .ok_or_else(|| bad(format!("object {id}: {m} is not a known material")))?;
            Ok((id, m))
        })
        .collect()
}

/// Copies `files` into `out`, adding the physics fields to its `scene.json`.
fn pass_through(
    files: &Value,
    out: &mut FileSet,
    sim: &ras_simready::SimScene,
) -> Result<(), NodeError> {
    let list = files
        .meta
        .get("files")
        .and_then(|f| f.as_array())
        .ok_or_else(|| NodeError::input("files", "Files value without a file list"))?;
    for f in list {
        let (Some(path), Some(blob)) = (f["path"].as_str(), f["blob"].as_u64()) else {
            return Err(NodeError::input("files", "file entry without path or blob"));
        };
        let bytes = files
            .blobs
            .get(blob as usize)
            .ok_or_else(|| NodeError::input("files", format!("`{path}` names a missing blob")))?;
        if path != "scene.json" {
            out.add(path, bytes.as_ref().clone());
            continue;
        }
        let mut json: SceneJson = serde_json::from_slice(bytes).map_err(|e| {
            NodeError::input("files", format!("scene.json is not ras.scene/1: {e}"))
        })?;
        for o in &mut json.objects {
            if let Some(s) = sim.objects.iter().find(|s| s.id == o.id) {
                o.physics = Some(ras_simready::physics_json(s));
            }
        }
        let report = ras_simready::physics_report(sim);
        json.sim = Some(serde_json::json!({
            "schema": report["schema"], "files": report["files"], "skipped": report["skipped"],
            "max_hull_volume_ratio": report["max_hull_volume_ratio"],
            "physics": "sim/physics.json",
        }));
        out.add(
            "scene.json",
            serde_json::to_vec_pretty(&json).map_err(|e| NodeError::failed(e.to_string()))?,
        );
    }
    Ok(())
}

impl Node for ExportSim {
    fn manifest(&self) -> &NodeManifest {
        &self.0
    }

    fn run(&self, ctx: &NodeContext<'_>, inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        let scene: Scene = input(inputs, "scene")?;
        let s = settings(ctx)?;
        let over = overrides(ctx)?;
        let asked = asked_materials(inputs)?;
        let objects: Vec<ObjectInput<'_>> = scene
            .objects
            .iter()
            .map(|o| ObjectInput {
                id: o.id,
                label: &o.label,
                mesh: &o.mesh,
                pose: o.pose,
                fixed: scene
                    .relations
                    .iter()
                    .any(|r| r.object == o.id && wall_mounted(r)),
                material: over
                    .iter()
                    .find(|(k, _)| *k == o.id.to_string() || *k == o.label)
                    .map(|(_, m)| (*m, "override"))
                    .or_else(|| asked.get(&o.id).map(|m| (*m, "vlm"))),
            })
            .collect();
        let room = RoomInput {
            walls: scene.walls.iter().map(|w| (w.normal, w.offset)).collect(),
        };
        let sim = ras_simready::build(&objects, &room, &s, ctx.scratch)
            .map_err(|e| NodeError::failed(e.to_string()))?;
        ctx.check_cancelled()?;
        if sim.objects.is_empty() && !scene.objects.is_empty() {
            return Err(NodeError::failed(format!(
                "no object could be exported: {}",
                sim.skipped
                    .iter()
                    .map(|k| format!("{} ({}): {}", k.id, k.label, k.reason))
                    .collect::<Vec<_>>()
                    .join("; ")
            )));
        }
        let mut files = FileSet::new();
        for (path, bytes) in ras_simready::write_files(&sim) {
            files.add(format!("sim/{path}"), bytes);
        }
        if let Some(v) = inputs.get_opt("files") {
            pass_through(v, &mut files, &sim)?;
        }
        Ok(NodeOutputs::new().with("files", files.into_value()))
    }
}
