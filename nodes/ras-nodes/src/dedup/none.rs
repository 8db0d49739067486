//! `dedup.none`: the no-deduplication ablation of Stage 2, wired in instead of `dedup.spatial`.
//! Every track (seen in enough frames) is its own instance, so an object whose track fragmented
//! at a re-entry is reconstructed once per fragment. The tracks are lifted exactly as
//! `dedup.spatial` lifts them, so the two differ only in the merge.

use ras_engine::{
    Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs, ParamKind, PortType,
};

use super::spatial::{emit_fragments, fragments_of, group, track_items};
use crate::data::{input, list_value, Geometry, Tracks};

/// The `dedup.none` node type: the no-deduplication ablation (module docs).
pub struct NoDedup(NodeManifest);

impl NoDedup {
    /// The node type with its manifest (ports, params), for the registry.
    pub fn new() -> Self {
        NoDedup(
            NodeManifest::new(
                "dedup.none",
                "1",
                "Makes every track its own instance (Stage 2 ablation: no deduplication).",
            )
            .input("tracks", PortType::Tracks, "2D tracks")
            .input(
                "geometry",
                PortType::Geometry,
                "depth and cameras (lifted points)",
            )
            .output(
                "instances",
                PortType::list_of(PortType::Instance),
                "one instance per track",
            )
            .param(
                "max_points",
                ParamKind::Int {
                    min: Some(100),
                    max: None,
                },
                Some(serde_json::json!(20000)),
                "points lifted per track (evenly subsampled)",
            )
            .param(
                "min_observations",
                ParamKind::Int {
                    min: Some(1),
                    max: None,
                },
                Some(serde_json::json!(2)),
                "tracks seen in fewer frames are dropped as noise",
            ),
        )
    }
}

impl Default for NoDedup {
    fn default() -> Self {
        Self::new()
    }
}

impl Node for NoDedup {
    fn manifest(&self) -> &NodeManifest {
        &self.0
    }

    fn run(&self, ctx: &NodeContext<'_>, inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        let tracks: Tracks = input(inputs, "tracks")?;
        let g: Geometry = input(inputs, "geometry")?;
        let min_obs = ctx.params.usize("min_observations")?;
        let max_points = ctx.params.usize("max_points")?;
        let kept: Vec<&crate::data::Track> = tracks
            .0
            .iter()
            .filter(|t| t.observations.len() >= min_obs)
            .collect();
        let fragments = fragments_of(&kept, &g, max_points);
        let ids: Vec<usize> = (0..fragments.len()).collect();
        // Every track its own instance: the same grouping as `dedup.spatial`'s, with no merge.
        let instances = group(track_items(&kept, &fragments), &ids, max_points);
        emit_fragments(ctx, &kept, &fragments, &instances, None);
        Ok(NodeOutputs::new().with("instances", list_value(&instances)))
    }
}
