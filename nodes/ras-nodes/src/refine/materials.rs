//! `refine.materials`: what each object is made of, from the VLM, for the simulation's mass,
//! friction and restitution.
//!
//! Optional: without it `export.sim` takes each object's material from its category
//! (`ras_simready::material`), which cannot tell a metal chair from a wooden one. With it, the
//! VLM sees the object's optimal view with its mask highlighted, as for relations, and picks one
//! of the documented materials. The answer is a node output, so it is cached like any other and
//! a rerun does not ask again.
//!
//! A query the VLM cannot answer leaves that object to its category's material; the result is
//! then marked degraded (used, not cached), so the next run asks again. `on_vlm_error: fail`
//! fails the node instead.

use std::collections::BTreeMap;
use std::sync::Arc;

use ras_backends::BackendRegistry;
use ras_engine::{
    Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs, ParamKind, PortType,
    ResourceClass, Value,
};
use ras_simready::Material;

use crate::backends;
use crate::data::{input, input_list, Frames, Instance, Object};

/// The `refine.materials` node type: each object's material from the VLM (module docs).
pub struct QueryMaterials(NodeManifest, Arc<BackendRegistry>);

impl QueryMaterials {
    /// The node type; its VLM is built from the run's `backends.vlm` section through `backends`.
    pub fn new(backends: Arc<BackendRegistry>) -> Self {
        QueryMaterials(
            NodeManifest::new("refine.materials", "1", "Asks the VLM what each object is made of (wood, metal, glass, ...), for export.sim's mass and friction.")
                .input("objects", PortType::list_of(PortType::Object), "aligned objects")
                .input("instances", PortType::list_of(PortType::Instance), "instances (their masks)")
                .input("frames", PortType::Frames, "the video")
                .output("materials", PortType::Json, "{\"<object id>\": \"<material>\"} for the objects the VLM answered for")
                .param("on_vlm_error", ParamKind::Enum { choices: vec!["category".into(), "fail".into()] }, Some(serde_json::json!("category")), "a query the VLM cannot answer: `category` = that object keeps its category's material (warning), `fail` = the node fails")
                .backend("vlm")
                .resource(ResourceClass::Net),
            backends,
        )
    }
}

impl Node for QueryMaterials {
    fn manifest(&self) -> &NodeManifest {
        &self.0
    }

    fn run(&self, ctx: &NodeContext<'_>, inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        let objects: Vec<Object> = input_list(inputs, "objects")?;
        let instances: Vec<Instance> = input_list(inputs, "instances")?;
        let frames: Frames = input(inputs, "frames")?;
        let vlm = backends::vlm(&self.1, ctx)?;
        let fail_on_error = ctx.params.str("on_vlm_error")? == "fail";
        let choices: Vec<String> = Material::ALL.iter().map(|m| m.name().into()).collect();
        let mut answers = BTreeMap::new();
        let mut unanswered = Vec::new();
        for (n, o) in objects.iter().enumerate() {
            ctx.check_cancelled()?;
            ctx.progress(n as u64, objects.len() as u64);
            let Some(obs) = instances
                .iter()
                .find(|i| i.id == o.id)
                .and_then(|i| i.observations.iter().find(|ob| ob.frame == o.view_frame))
            else {
                continue;
            };
            let image = frames.images.get(o.view_frame).ok_or_else(|| {
                NodeError::input(
                    "frames",
                    format!(
                        "object {} was seen in frame {}, which the video lacks",
                        o.id, o.view_frame
                    ),
                )
            })?;
            match vlm.material(image, &obs.mask.to_mask(), &o.label, &choices) {
                Ok(m) if Material::parse(&m).is_some() => {
                    answers.insert(o.id.to_string(), serde_json::Value::String(m));
                }
                Ok(m) => {
                    return Err(NodeError::backend(
                        "vlm",
                        None,
                        format!("object {}: `{m}` is not one of the offered materials", o.id),
                    ))
                }
                Err(e) if !fail_on_error => {
                    tracing::warn!(object = o.id, label = %o.label, "no material from the VLM (on_vlm_error: category): {e}");
                    unanswered.push(format!("{} `{}`", o.id, o.label));
                }
                Err(e) => return Err(NodeError::backend("vlm", None, e.to_string())),
            }
        }
        let outputs = NodeOutputs::new().with(
            "materials",
            Value::json(
                PortType::Json,
                serde_json::Value::Object(answers.into_iter().collect()),
            ),
        );
        Ok(if unanswered.is_empty() {
            outputs
        } else {
            outputs.degrade(format!(
                "the VLM answered no material query for {} of {} objects ({}); they keep their category's material",
                unanswered.len(),
                objects.len(),
                unanswered.join(", ")
            ))
        })
    }
}
