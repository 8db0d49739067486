//! `frames.close_views`: the keyframes, plus the frames that see parts of the scene from
//! clearly closer than any keyframe does (Stage 1, for the small objects).
//!
//! Why: space-aware sampling picks the N_k frames that together *see* the most of the scene,
//! which favours wide views. A cup or a bottle spans a few hundred pixels in such a view, too
//! few for a VLM to name it, and on hard scenes whole small categories were never named: on
//! development seed 2003 the only cup large enough to name (at least 0.3% of the frame) is so
//! in 11 of 360 frames, none of them a keyframe. What makes a small object nameable is
//! magnification: its image area grows as 1/depth². So after the keyframes, this node adds,
//! greedily, the candidate frame that sees the most voxels at a depth below `closer` × the
//! smallest depth any chosen frame sees them at (0.6: at least 2.8× the image area), until
//! `extra` frames are added or no frame gains `min_gain` voxels. The rule is scale-free (the
//! geometry's scale is arbitrary until the room frame is estimated), and it needs no
//! knowledge of where the small objects are: they stand on surfaces, and every surface gets
//! its close look.

use std::collections::HashMap;

use ras_engine::{
    Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs, ParamKind, PortType,
};

use crate::data::{input, Geometry, Indices, PortData};
use crate::io::load_frames::select;

use super::SurfaceGrid;
pub use super::Voxel;

/// `frames.close_views`: the frames that see surfaces much closer than any keyframe, added to
/// discovery's queries so that objects too small to name from afar are seen up close.
pub struct CloseViews(NodeManifest);

impl CloseViews {
    /// The node type with its manifest (ports, params), for the registry.
    pub fn new() -> Self {
        let int = |min| ParamKind::Int {
            min: Some(min),
            max: None,
        };
        CloseViews(
            NodeManifest::new(
                "frames.close_views",
                "1",
                "The keyframes plus the frames that see parts of the scene clearly closer than any keyframe (small objects large enough to name; Stage 1).",
            )
            .input("geometry", PortType::Geometry, "cameras and depth")
            .input("keyframes", PortType::Indices, "the coverage keyframes")
            .output("indices", PortType::Indices, "keyframes and close views, sorted")
            .param("extra", ParamKind::Int { min: Some(0), max: None }, Some(serde_json::json!(20)), "close views added at most")
            .param(
                "closer",
                ParamKind::Float {
                    min: Some(0.0),
                    max: Some(1.0),
                },
                Some(serde_json::json!(0.6)),
                "a voxel counts for a frame when it sees it at below this fraction of the smallest depth any chosen frame sees it at",
            )
            .param("min_gain", int(1), Some(serde_json::json!(20)), "voxels a close view must gain")
            .param("candidates", int(1), Some(serde_json::json!(128)), "frames considered, evenly spaced")
            .param("pixel_stride", int(1), Some(serde_json::json!(4)), "pixel subsampling when lifting points")
            .param("voxel_divisions", int(1), Some(serde_json::json!(20)), "voxel size = smallest bbox extent / this"),
        )
    }
}

impl Default for CloseViews {
    fn default() -> Self {
        Self::new()
    }
}

/// Greedy close views: `depths[i]` maps the voxels frame `i` sees to the smallest depth it sees
/// each at; `chosen` are the frames already picked. Returns the added frames in pick order:
/// each time the frame with the most voxels seen at below `closer` × the best depth so far
/// (a voxel no chosen frame sees counts too), while it gains at least `min_gain`.
pub fn close_views(
    depths: &[HashMap<Voxel, f32>],
    chosen: &[usize],
    extra: usize,
    closer: f64,
    min_gain: usize,
) -> Vec<usize> {
    let mut best: HashMap<Voxel, f32> = HashMap::new();
    let take = |best: &mut HashMap<Voxel, f32>, i: usize| {
        for (v, &d) in &depths[i] {
            let b = best.entry(*v).or_insert(f32::INFINITY);
            *b = b.min(d);
        }
    };
    for &i in chosen {
        take(&mut best, i);
    }
    let gain = |best: &HashMap<Voxel, f32>, i: usize| {
        depths[i]
            .iter()
            .filter(|(v, &d)| {
                (d as f64) < closer * best.get(*v).map_or(f64::INFINITY, |&b| b as f64)
            })
            .count()
    };
    let mut added = Vec::new();
    while added.len() < extra {
        let pick = (0..depths.len())
            .filter(|i| !chosen.contains(i) && !added.contains(i))
            .map(|i| (gain(&best, i), std::cmp::Reverse(i)))
            .max();
        match pick {
            Some((g, std::cmp::Reverse(i))) if g >= min_gain => {
                take(&mut best, i);
                added.push(i);
            }
            _ => break,
        }
    }
    added
}

impl Node for CloseViews {
    fn manifest(&self) -> &NodeManifest {
        &self.0
    }

    fn run(&self, ctx: &NodeContext<'_>, inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        let g: Geometry = input(inputs, "geometry")?;
        let keys: Indices = input(inputs, "keyframes")?;
        let mut slots = select(g.frames.len(), 1, ctx.params.usize("candidates")?);
        // The keyframes' own slots first (a keyframe need not be a candidate), then the rest.
        let mut key_slots = Vec::new();
        for &f in &keys.0 {
            let s = g.slot(f).ok_or_else(|| {
                NodeError::input("keyframes", format!("frame {f} has no geometry"))
            })?;
            key_slots.push(s);
        }
        slots.retain(|s| !key_slots.contains(s));
        let all: Vec<usize> = key_slots.iter().copied().chain(slots).collect();
        // The same trusted points and grid as space-aware sampling.
        let grid = SurfaceGrid::lift(
            ctx,
            &g,
            &all,
            ctx.params.usize("pixel_stride")?,
            ctx.params.f64("voxel_divisions")?,
        )?;
        let depths: Vec<HashMap<Voxel, f32>> = (0..grid.frames())
            .map(|i| {
                let mut m: HashMap<Voxel, f32> = HashMap::new();
                for (v, d) in grid.voxels(i) {
                    let e = m.entry(v).or_insert(f32::INFINITY);
                    *e = e.min(d);
                }
                m
            })
            .collect();
        let chosen: Vec<usize> = (0..key_slots.len()).collect();
        let added = close_views(
            &depths,
            &chosen,
            ctx.params.usize("extra")?,
            ctx.params.f64("closer")?,
            ctx.params.usize("min_gain")?,
        );
        let mut indices: Vec<usize> = keys
            .0
            .iter()
            .copied()
            .chain(added.iter().map(|&i| g.frames[all[i]]))
            .collect();
        indices.sort();
        indices.dedup();
        tracing::debug!(
            keyframes = keys.0.len(),
            close = added.len(),
            "close views: {:?}",
            added.iter().map(|&i| g.frames[all[i]]).collect::<Vec<_>>()
        );
        Ok(NodeOutputs::new().with("indices", Indices(indices).to_value()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(voxels: &[(i64, f32)]) -> HashMap<Voxel, f32> {
        voxels.iter().map(|&(x, d)| ((x, 0, 0), d)).collect()
    }

    #[test]
    fn a_frame_that_sees_a_surface_much_closer_is_added_and_a_repeat_of_a_keyframe_is_not() {
        // Frame 0 (the keyframe) sees voxels 0..40 at 3 m. Frame 1 sees voxels 0..30 from the
        // same distance (a near-repeat), frame 2 sees voxels 10..35 at 1 m (a close look at a
        // table), frame 3 sees voxels 10..35 at 2.5 m (hardly closer).
        let far: Vec<(i64, f32)> = (0..40).map(|x| (x, 3.0)).collect();
        let repeat: Vec<(i64, f32)> = (0..30).map(|x| (x, 2.9)).collect();
        let near: Vec<(i64, f32)> = (10..35).map(|x| (x, 1.0)).collect();
        let slightly: Vec<(i64, f32)> = (10..35).map(|x| (x, 2.5)).collect();
        let depths = vec![frame(&far), frame(&repeat), frame(&near), frame(&slightly)];
        assert_eq!(close_views(&depths, &[0], 5, 0.6, 10), vec![2]);
        // Without the keyframe, everything is unseen: the frame with most voxels comes first.
        assert_eq!(close_views(&depths[1..], &[], 1, 0.6, 10), vec![0]);
        // The budget and the minimum gain both stop it.
        assert!(close_views(&depths, &[0], 0, 0.6, 10).is_empty());
        assert!(close_views(&depths, &[0], 5, 0.6, 26).is_empty());
    }

    #[test]
    fn the_rule_does_not_depend_on_the_scale_of_the_geometry() {
        let a: Vec<(i64, f32)> = (0..40).map(|x| (x, 3.0)).collect();
        let b: Vec<(i64, f32)> = (0..20).map(|x| (x, 1.5)).collect();
        let c: Vec<(i64, f32)> = (20..40).map(|x| (x, 1.0 + x as f32 * 0.01)).collect();
        let scaled = |v: &[(i64, f32)], s: f32| {
            frame(&v.iter().map(|&(x, d)| (x, d * s)).collect::<Vec<_>>())
        };
        let one = vec![frame(&a), frame(&b), frame(&c)];
        let ten = vec![scaled(&a, 10.0), scaled(&b, 10.0), scaled(&c, 10.0)];
        assert_eq!(
            close_views(&one, &[0], 5, 0.6, 5),
            close_views(&ten, &[0], 5, 0.6, 5)
        );
        assert_eq!(close_views(&one, &[0], 5, 0.6, 5).len(), 2);
    }
}
