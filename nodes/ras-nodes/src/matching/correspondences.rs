//! `match.correspondences`: pixel matches between each alignment view's real image and the
//! object's rendering there (paper Stage 4, MASt3R). The backend comes from the config's
//! `backends.match` section (mast3r-onnx, classical, or any matcher the registry offers); its model file
//! enters the cache key by content, as for every backend.

use std::sync::Arc;

use ras_backends::{BackendRegistry, MatchPair, MatchRequest};
use ras_engine::{
    Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs, PortType, ResourceClass,
};

use crate::align::data::{AlignViews, Pose, Renders};
use crate::data::{input, PortData};

/// The `match.correspondences` node type: real ↔ rendered pixel matches per view (module docs).
pub struct Correspondences(NodeManifest, Arc<BackendRegistry>);

impl Correspondences {
    /// The node type; its matcher is built from the run's `backends.match` section through `backends`.
    pub fn new(backends: Arc<BackendRegistry>) -> Self {
        Correspondences(
            NodeManifest::new("match.correspondences", "1", "Matches each alignment view's real image against the rendering of the object (Stage 4).")
                .input("views", PortType::AlignViews, "real images, depth and cameras")
                .input("renders", PortType::Renders, "the object rendered at `pose`")
                .input("pose", PortType::Sim3, "the pose the renderings were made at")
                .optional_input("iteration", PortType::Scalar, "iteration index (seeds stochastic matchers)")
                .output("matches", PortType::Matches, "per view: (real pixel, rendered pixel, score)")
                .backend("match")
                .resource(ResourceClass::Gpu),
            backends,
        )
    }
}

impl Node for Correspondences {
    fn manifest(&self) -> &NodeManifest {
        &self.0
    }

    fn run(&self, ctx: &NodeContext<'_>, inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        let views: AlignViews = input(inputs, "views")?;
        let renders: Renders = input(inputs, "renders")?;
        let Pose(pose) = input(inputs, "pose")?;
        let iteration = inputs
            .get_opt("iteration")
            .and_then(|v| v.as_scalar())
            .unwrap_or(0.0) as u64;
        if renders.views.len() != views.views.len() {
            return Err(NodeError::input(
                "renders",
                format!(
                    "{} renderings for {} views",
                    renders.views.len(),
                    views.views.len()
                ),
            ));
        }
        let matcher = crate::backends::matcher(&self.1, ctx)?;
        let req = MatchRequest {
            pairs: views
                .views
                .iter()
                .zip(&renders.views)
                .map(|(v, out)| MatchPair {
                    real: &v.image,
                    real_frame: v.source_frame,
                    real_depth: &v.depth,
                    camera: &v.camera,
                    rendered: &out.rgb,
                    rendered_depth: &out.depth,
                    rendered_mask: Some(&out.mask),
                })
                .collect(),
            pose,
            object_frame: views.view_source_frame,
            object_mask: &views.object_mask,
            seed: ras_backends::seed_with(
                iteration,
                &format!("match/{}/{}", views.object, views.view_frame),
            ),
        };
        let matches = matcher
            .match_views(&req)
            .map_err(|e| NodeError::backend("match", None, e.to_string()))?;
        if matches.len() != views.views.len() {
            return Err(NodeError::backend(
                "match",
                None,
                format!(
                    "`{}` returned {} match lists for {} views",
                    matcher.name(),
                    matches.len(),
                    views.views.len()
                ),
            ));
        }
        Ok(NodeOutputs::new().with(
            "matches",
            crate::align::data::matches_from_backend(&matches).to_value(),
        ))
    }
}
