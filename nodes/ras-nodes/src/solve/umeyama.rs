//! `solve.umeyama`: the similarity taking the rendered points onto the real ones (robust
//! Umeyama: RANSAC + IRLS), composed onto the current pose: T(i) = ΔT ∘ T(i-1) (paper Stage 4).
//!
//! With too few pairs there is nothing to solve: `stop` is 1 and `pose` is the current pose,
//! which ends an iteration scope whose `stop:` reads it.
//!
//! `plugins/ras-plugin-umeyama` serves the same node as an external plugin (`plugin.solve.umeyama`), calling
//! the same `ras_geometry::robust::pose_update_from_pairs` on the same `ras-types` port data
//! ( `tests/plugins.rs` checks that a full run gives bit-identical output with either).

use ras_engine::{
    Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs, ParamKind, PortType, Value,
};

use crate::align::data::{AlignViews, Parts, PointPairs, Pose};
use crate::data::input;
use ras_geometry::robust::pose_update_from_pairs;

/// The `solve.umeyama` node type: robust Umeyama on the lifted pairs (module docs).
pub struct Umeyama(NodeManifest);

impl Umeyama {
    /// The node type with its manifest (ports, params), for the registry.
    pub fn new() -> Self {
        Umeyama(
            NodeManifest::new("solve.umeyama", "2", "Robust Umeyama similarity from 3D point pairs, composed onto the current pose (Stage 4).")
                .input("pairs", PortType::PointPairs, "rendered (src) and real (dst) world points")
                .input("pose", PortType::Sim3, "the current pose T(i-1)")
                .input("views", PortType::AlignViews, "the object's size (inlier threshold)")
                .optional_input("iteration", PortType::Scalar, "iteration index (seeds RANSAC)")
                .output("pose", PortType::Sim3, "T(i), or T(i-1) when nothing could be solved")
                .output("stop", PortType::Scalar, "1 when too few pairs survived, else 0")
                .param("inlier_fraction", ParamKind::Float { min: Some(0.0), max: None }, Some(serde_json::json!(0.03)), "RANSAC inlier threshold as a fraction of the object's size"),
        )
    }
}

impl Default for Umeyama {
    fn default() -> Self {
        Self::new()
    }
}

impl Node for Umeyama {
    fn manifest(&self) -> &NodeManifest {
        &self.0
    }

    fn run(&self, ctx: &NodeContext<'_>, inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        let pairs: PointPairs = input(inputs, "pairs")?;
        let Pose(current) = input(inputs, "pose")?;
        // Only the object's size: no view's image, depth or mask.
        let views = AlignViews::from_value_parts(inputs.get("views")?, "views", Parts::default())?;
        let iteration = inputs
            .get_opt("iteration")
            .and_then(|v| v.as_scalar())
            .unwrap_or(0.0) as u64;
        let inlier_fraction = ctx.params.f64("inlier_fraction")?;
        let (pose, stop) = match pose_update_from_pairs(
            &pairs.src,
            &pairs.dst,
            &current,
            inlier_fraction,
            views.mesh_diagonal,
            iteration,
        ) {
            Some(next) => (next, 0.0),
            None => (current, 1.0),
        };
        if stop == 0.0 {
            crate::record::emit(ctx, || crate::record::Artefact::Iterate { pose: &pose });
        }
        Ok(NodeOutputs::new()
            .with("pose", Pose(pose).solved_by("visual"))
            .with("stop", Value::scalar(stop)))
    }
}
