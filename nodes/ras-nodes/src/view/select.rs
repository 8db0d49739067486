//! `view.select`: the observation of an instance that shows the most surface (paper Stage 3).
//!
//! Each candidate mask is lifted with depth, the pixel grid triangulated skipping depth
//! discontinuities, and the triangle areas summed. The ablation that takes the largest mask
//! instead is the node type `view.max_pixels`, wired in in this node's place.

use ras_engine::{
    Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs, ParamKind, PortType,
};
use ras_geometry::view_select::{select_view, ViewCandidate, ViewCriterion};

use crate::data::{input, Geometry, Instance, PortData, View};

/// The `view.select` node type: the view showing the most surface (module docs).
pub struct Select(NodeManifest);

impl Select {
    /// The node type with its manifest (ports, params), for the registry.
    pub fn new() -> Self {
        Select(
            NodeManifest::new(
                "view.select",
                "1",
                "Chooses the optimal view of an instance by lifted surface area (Stage 3).",
            )
            .input("instance", PortType::Instance, "the instance")
            .input("geometry", PortType::Geometry, "depth and cameras")
            .output("view", PortType::View, "the chosen view")
            .param(
                "max_depth_ratio",
                ParamKind::Float {
                    min: Some(0.0),
                    max: None,
                },
                Some(serde_json::json!(0.05)),
                "triangles whose depths differ by more than this ratio are discontinuities",
            ),
        )
    }
}

impl Default for Select {
    fn default() -> Self {
        Self::new()
    }
}

impl Node for Select {
    fn manifest(&self) -> &NodeManifest {
        &self.0
    }

    fn run(&self, ctx: &NodeContext<'_>, inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        let criterion = ViewCriterion::LiftedSurfaceArea {
            max_depth_ratio: ctx.params.f64("max_depth_ratio")?,
        };
        let view = select(inputs, criterion)?;
        crate::record::emit(ctx, || crate::record::Artefact::View(&view));
        Ok(NodeOutputs::new().with("view", view.to_value()))
    }
}

/// The instance's observation that ranks first by `criterion`, among those on frames with
/// geometry, with every candidate's score.
pub(super) fn select(inputs: &NodeInputs, criterion: ViewCriterion) -> Result<View, NodeError> {
    let inst: Instance = input(inputs, "instance")?;
    // Only the frames the instance was seen in: decoding every depth map per object was
    // most of this node's time on long videos.
    let seen: std::collections::BTreeSet<usize> =
        inst.observations.iter().map(|o| o.frame).collect();
    let g =
        Geometry::from_value_frames(inputs.get("geometry")?, "geometry", |f| seen.contains(&f))?;
    let obs: Vec<(usize, &crate::data::Observation)> = inst
        .observations
        .iter()
        .filter_map(|o| g.slot(o.frame).map(|s| (s, o)))
        .collect();
    if obs.is_empty() {
        return Err(NodeError::input(
            "instance",
            "no observation falls on a frame with geometry",
        ));
    }
    let masks: Vec<_> = obs.iter().map(|(_, o)| o.mask.to_mask()).collect();
    let cands: Vec<ViewCandidate> = obs
        .iter()
        .zip(&masks)
        .map(|((s, _), m)| ViewCandidate {
            mask: m,
            depth: &g.depth[*s],
            intrinsics: &g.cameras[*s].intrinsics,
        })
        .collect();
    let sel = select_view(&cands, criterion)
        .map_err(|e| NodeError::failed(format!("view selection: {e}")))?;
    let best = obs[sel.index].1;
    let view = View {
        instance: inst.id,
        label: inst.label.clone(),
        frame: best.frame,
        mask: best.mask.clone(),
        score: sel.scores[sel.index],
        candidates: obs
            .iter()
            .zip(&sel.scores)
            .map(|((_, o), s)| (o.frame, *s))
            .collect(),
    };
    Ok(view)
}
