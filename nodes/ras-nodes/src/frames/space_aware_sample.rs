//! `frames.space_aware_sample`: the N_k keyframes that together see the most of the scene
//! (paper Stage 1, after Spatial-MLLM).
//!
//! Geometry on up to 128 evenly spaced frames; world points with confidence >= the global
//! median and > 0.1; voxel size = smallest bbox extent / 20; greedily add the frame covering the
//! most not-yet-covered voxels until K frames or zero gain; return the indices sorted.

use std::collections::HashSet;

use ras_engine::{
    Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs, ParamKind, PortType,
};

use super::{SurfaceGrid, Voxel};
use crate::data::{input, Geometry, Indices, PortData};
use crate::io::load_frames::select;

/// The `frames.space_aware_sample` node type: keyframes by greedy voxel cover (module docs).
pub struct SpaceAwareSample(NodeManifest);

impl SpaceAwareSample {
    /// The node type with its manifest (ports, params), for the registry.
    pub fn new() -> Self {
        SpaceAwareSample(
            NodeManifest::new(
                "frames.space_aware_sample",
                "1",
                "Greedy maximum voxel coverage keyframe selection (Stage 1).",
            )
            .input("geometry", PortType::Geometry, "cameras and depth")
            .output(
                "indices",
                PortType::Indices,
                "selected frame indices, sorted",
            )
            .param(
                "k",
                ParamKind::Int {
                    min: Some(1),
                    max: None,
                },
                Some(serde_json::json!(20)),
                "number of keyframes N_k",
            )
            .param(
                "candidates",
                ParamKind::Int {
                    min: Some(1),
                    max: None,
                },
                Some(serde_json::json!(128)),
                "frames considered, evenly spaced",
            )
            .param(
                "pixel_stride",
                ParamKind::Int {
                    min: Some(1),
                    max: None,
                },
                Some(serde_json::json!(4)),
                "pixel subsampling when lifting points",
            )
            .param(
                "voxel_divisions",
                ParamKind::Int {
                    min: Some(1),
                    max: None,
                },
                Some(serde_json::json!(20)),
                "voxel size = smallest bbox extent / this",
            ),
        )
    }
}

impl Default for SpaceAwareSample {
    fn default() -> Self {
        Self::new()
    }
}

/// Greedy set cover over per-frame voxel sets; returns chosen positions, sorted.
pub fn greedy_cover(sets: &[HashSet<(i64, i64, i64)>], k: usize) -> Vec<usize> {
    let mut covered: HashSet<(i64, i64, i64)> = HashSet::new();
    let mut chosen = Vec::new();
    while chosen.len() < k {
        let best = (0..sets.len())
            .filter(|i| !chosen.contains(i))
            .map(|i| {
                (
                    sets[i].iter().filter(|v| !covered.contains(*v)).count(),
                    std::cmp::Reverse(i),
                )
            })
            .max();
        match best {
            Some((gain, std::cmp::Reverse(i))) if gain > 0 => {
                covered.extend(sets[i].iter().copied());
                chosen.push(i);
            }
            _ => break,
        }
    }
    chosen.sort();
    chosen
}

impl Node for SpaceAwareSample {
    fn manifest(&self) -> &NodeManifest {
        &self.0
    }

    fn run(&self, ctx: &NodeContext<'_>, inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        let g: Geometry = input(inputs, "geometry")?;
        let slots = select(g.frames.len(), 1, ctx.params.usize("candidates")?);
        let grid = SurfaceGrid::lift(
            ctx,
            &g,
            &slots,
            ctx.params.usize("pixel_stride")?,
            ctx.params.f64("voxel_divisions")?,
        )?;
        let sets: Vec<HashSet<Voxel>> = (0..grid.frames())
            .map(|i| grid.voxels(i).map(|(v, _)| v).collect())
            .collect();
        let chosen = greedy_cover(&sets, ctx.params.usize("k")?);
        let indices: Vec<usize> = chosen.iter().map(|&i| g.frames[slots[i]]).collect();
        crate::record::emit(ctx, || crate::record::Artefact::Keyframes(&indices));
        Ok(NodeOutputs::new().with("indices", Indices(indices).to_value()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn greedy_cover_prefers_new_voxels_and_stops_at_zero_gain() {
        let a: HashSet<_> = [(0, 0, 0), (1, 0, 0), (2, 0, 0)].into();
        let b: HashSet<_> = [(0, 0, 0), (1, 0, 0)].into();
        let c: HashSet<_> = [(5, 0, 0)].into();
        assert_eq!(
            greedy_cover(&[a.clone(), b.clone(), c.clone()], 5),
            vec![0, 2]
        );
        assert_eq!(greedy_cover(&[b, a, c], 1), vec![1]);
    }
}
