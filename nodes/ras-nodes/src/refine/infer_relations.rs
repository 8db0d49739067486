//! `refine.infer_relations`: the scene graph, from the VLM (paper Stage 5).
//!
//! For each object the VLM sees the object's optimal view with its mask and names its relation
//! (supported by X, attached to a wall, embedded in a wall) and the other party. A target named
//! by label resolves to the nearest object with that label (or a synonym); one that matches no
//! object is left unresolved for `refine.apply_rules` to find by geometry.
//!
//! A query the VLM cannot answer (after the client's own retries) fails the node only with
//! `on_vlm_error: fail`. By default the object gets relation `none` and a warning: this node runs
//! last, once per object, and losing a finished scene to one bad reply is worse than one object
//! placed by geometry alone (`refine.apply_rules` still grounds and separates it).

use std::sync::Arc;

use ras_backends::BackendRegistry;
use ras_engine::{
    Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs, ParamKind, PortType,
    ResourceClass,
};
use ras_scene::Mesh;

use crate::backends;
use crate::data::{
    input, input_list, Frames, Instance, Object, PortData, Relation, RelationKind, Relations,
};
use crate::discovery::registry::same_concept;

/// The `refine.infer_relations` node type: the scene graph from the VLM (module docs).
pub struct InferRelations(NodeManifest, Arc<BackendRegistry>);

impl InferRelations {
    /// The node type; its VLM is built from the run's `backends.vlm` section through `backends`.
    pub fn new(backends: Arc<BackendRegistry>) -> Self {
        InferRelations(
            NodeManifest::new("refine.infer_relations", "2", "Asks the VLM for each object's relation (supported by / attached to / embedded in) and builds the scene graph.")
                .input("objects", PortType::list_of(PortType::Object), "aligned objects")
                .input("instances", PortType::list_of(PortType::Instance), "instances (their masks)")
                .input("frames", PortType::Frames, "the video")
                .output("relations", PortType::Relations, "the scene graph")
                .param("on_vlm_error", ParamKind::Enum { choices: vec!["none".into(), "fail".into()] }, Some(serde_json::json!("none")), "a query the VLM cannot answer: `none` = that object gets no relation (warning), `fail` = the node fails")
                .backend("vlm")
                .resource(ResourceClass::Net),
            backends,
        )
    }
}

/// World position of the mesh's bbox centre under `pose`.
pub fn centre(mesh: &Mesh, pose: &ras_scene::Sim3) -> nalgebra::Point3<f64> {
    pose.apply(&mesh.bbox_center())
}

/// The relation of an object the VLM could not be asked about (no view) or did not answer.
fn no_relation(object: usize) -> Relation {
    Relation::none(object)
}

impl Node for InferRelations {
    fn manifest(&self) -> &NodeManifest {
        &self.0
    }

    fn run(&self, ctx: &NodeContext<'_>, inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        let objects: Vec<Object> = input_list(inputs, "objects")?;
        let instances: Vec<Instance> = input_list(inputs, "instances")?;
        let frames: Frames = input(inputs, "frames")?;
        let vlm = backends::vlm(&self.1, ctx)?;
        let fail_on_error = ctx.params.str("on_vlm_error")? == "fail";
        let labels: Vec<String> = objects.iter().map(|o| o.label.clone()).collect();
        let mut out = Vec::new();
        let mut unanswered = Vec::new();
        for (n, o) in objects.iter().enumerate() {
            ctx.check_cancelled()?;
            ctx.progress(n as u64, objects.len() as u64);
            let Some(obs) = instances
                .iter()
                .find(|i| i.id == o.id)
                .and_then(|i| i.observations.iter().find(|ob| ob.frame == o.view_frame))
            else {
                out.push(no_relation(o.id));
                continue;
            };
            let others: Vec<String> = labels.iter().filter(|l| **l != o.label).cloned().collect();
            let ans = match vlm.relation(
                &frames.images[o.view_frame],
                &obs.mask.to_mask(),
                &o.label,
                &others,
            ) {
                Ok(a) => a,
                Err(e) if !fail_on_error => {
                    tracing::warn!(object = o.id, label = %o.label, "no relation from the VLM (on_vlm_error: none): {e}");
                    unanswered.push(format!("{} `{}`", o.id, o.label));
                    out.push(no_relation(o.id));
                    continue;
                }
                Err(e) => return Err(NodeError::backend("vlm", None, e.to_string())),
            };
            let target_object = if matches!(ans.target.as_str(), "floor" | "wall" | "") {
                None
            } else {
                let c = centre(&o.mesh, &o.pose);
                objects
                    .iter()
                    .filter(|x| x.id != o.id && same_concept(&x.label, &ans.target))
                    .min_by(|a, b| {
                        (centre(&a.mesh, &a.pose) - c)
                            .norm()
                            .total_cmp(&(centre(&b.mesh, &b.pose) - c).norm())
                    })
                    .map(|x| x.id)
            };
            // A supporter named by a label no object has stays unresolved here (its label is
            // kept); `refine.apply_rules` then finds it geometrically in the room frame.
            let target = if ans.relation == RelationKind::SupportedBy && ans.target.is_empty() {
                "floor".to_string()
            } else {
                ans.target.clone()
            };
            out.push(Relation {
                object: o.id,
                relation: ans.relation,
                target_object,
                target,
                reason: String::new(),
            });
        }
        let outputs = NodeOutputs::new().with("relations", Relations(out).to_value());
        Ok(if unanswered.is_empty() {
            outputs
        } else {
            // A fallback answer is not the VLM's answer: the next run must ask again.
            outputs.degrade(format!(
                "the VLM answered no relation query for {} of {} objects ({}); they got relation `none`",
                unanswered.len(),
                objects.len(),
                unanswered.join(", ")
            ))
        })
    }
}
