//! `dedup.spatial`: tracks that are one physical object become one instance (paper Stage 2).
//!
//! Each track's masks are lifted to world points with the geometry's depth and cameras; then
//! [`ras_geometry::dedup::deduplicate`] applies the paper's rule (r_i, tau_i = 3 r_i, overlap in
//! either direction > 0.5, same category only, union-find). The no-deduplication ablation is
//! `dedup.none`, wired in instead of this node.
//!
//! Before lifting, [`split_at_jumps`] cuts each track where it jumps in 3D (the 2D tracker
//! continued onto a look-alike neighbour). Three changes to the paper's rule, each from a failure measured on a hard scene under the
//! realistic simulation (seed 181): fragments of one chair or cabinet seen in two or three
//! frames overlapped 4-46% and stayed apart, and every cup, book and bottle was lost because
//! their tracks were one frame long and dropped before merging. So: a pair is compared at the
//! larger of its two thresholds (`pair_tau`, see [`DedupParams::pair_tau`]); one-frame tracks
//! are fragments too, and `min_observations` applies to merged instances; and what the images
//! say constrains the merge ([`image_links`]): separate masks in a common frame never end up
//! in one instance, coinciding masks always do.

use nalgebra::Point3;
use ras_engine::{
    Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs, ParamKind, PortType,
};
use ras_geometry::dedup::{deduplicate_linked, DedupParams, Fragment, Link};

use crate::data::{input, list_value, Geometry, Instance, Tracks};

/// The `dedup.spatial` node type: the paper's spatial deduplication (module docs).
pub struct Spatial(NodeManifest);

impl Spatial {
    /// The node type with its manifest (ports, params), for the registry.
    pub fn new() -> Self {
        Spatial(
            NodeManifest::new(
                "dedup.spatial",
                "3",
                "Lifts tracks to 3D and merges fragments of one object (Stage 2).",
            )
            .input("tracks", PortType::Tracks, "2D tracks")
            .input("geometry", PortType::Geometry, "depth and cameras")
            .output(
                "instances",
                PortType::list_of(PortType::Instance),
                "deduplicated instances",
            )
            .param(
                "tau_scale",
                ParamKind::Float {
                    min: Some(0.0),
                    max: None,
                },
                Some(serde_json::json!(3.0)),
                "tau_i = tau_scale * r_i",
            )
            .param(
                "overlap",
                ParamKind::Float {
                    min: Some(0.0),
                    max: Some(1.0),
                },
                Some(serde_json::json!(0.5)),
                "merge when either directed overlap exceeds this",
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
                "instances seen in fewer frames, after merging, are dropped as noise",
            )
            .param(
                "pair_tau",
                ParamKind::Bool,
                Some(serde_json::json!(true)),
                "compare a pair at max(tau_i, tau_j) both ways (false: the paper's own tau_i per direction)",
            ),
        )
    }
}

impl Default for Spatial {
    fn default() -> Self {
        Self::new()
    }
}

/// Each track lifted into a labelled 3D fragment, in track order: what both dedup node types
/// group, so that `dedup.none` differs from `dedup.spatial` only in not merging.
pub(super) fn fragments_of(
    kept: &[&crate::data::Track],
    g: &Geometry,
    max_points: usize,
) -> Vec<Fragment> {
    kept.iter()
        .map(|t| Fragment {
            category: t.label.clone(),
            points: lift(t, g, max_points),
        })
        .collect()
}

/// World points of a track's observations (frames without geometry contribute nothing).
pub(super) fn lift(
    track: &crate::data::Track,
    g: &Geometry,
    max_points: usize,
) -> Vec<Point3<f32>> {
    let total: usize = track.observations.iter().map(|o| o.mask.area()).sum();
    let step = (total / max_points.max(1)).max(1);
    let mut out = Vec::new();
    let mut k = 0usize;
    for o in &track.observations {
        let Some(s) = g.slot(o.frame) else { continue };
        for (x, y) in o.mask.pixels() {
            k += 1;
            if !k.is_multiple_of(step) {
                continue;
            }
            if let Some(p) = g.lift(s, x, y) {
                out.push(Point3::new(p.x as f32, p.y as f32, p.z as f32));
            }
        }
    }
    out
}

/// Points lifted per observation to place it in 3D for [`split_at_jumps`].
const JUMP_SAMPLES: usize = 400;

/// An observation placed in 3D: lifted centroid and RMS spread.
type Blob = Option<([f64; 3], f64)>;

/// Centroid and RMS spread (about the centroid) of one observation's lifted mask, evenly
/// subsampled to about [`JUMP_SAMPLES`] pixels; `None` without geometry or valid depth.
fn observation_blob(o: &crate::data::Observation, g: &Geometry) -> Blob {
    let s = g.slot(o.frame)?;
    let step = (o.mask.area() / JUMP_SAMPLES).max(1);
    let pts: Vec<nalgebra::Point3<f64>> = o
        .mask
        .pixels()
        .step_by(step)
        .filter_map(|(x, y)| g.lift(s, x, y))
        .collect();
    if pts.len() < 3 {
        return None;
    }
    let n = pts.len() as f64;
    let c = pts
        .iter()
        .fold(nalgebra::Vector3::zeros(), |a, p| a + p.coords)
        / n;
    let rms = (pts
        .iter()
        .map(|p| (p.coords - c).norm_squared())
        .sum::<f64>()
        / n)
        .sqrt();
    Some(([c.x, c.y, c.z], rms))
}

/// Splits each track where it jumps in 3D: where an observation's lifted centroid lies
/// farther from the previous observation's than the two spreads together
/// (`|c_a - c_b| > rms_a + rms_b`), the tracker's 2D link joined two objects. Why: the
/// tracker links a mask to the last one of its label by image IoU within `max_gap` frames,
/// so while the camera pans along two alike objects (two maps on one wall, boxes side by
/// side on a shelf) a track missed in a frame or two continues on the neighbour that moved
/// into its place. Such a track is a fragment of two objects; it merges with both and
/// carries each one's separate-mask evidence into the other, so the image links then refuse
/// the right merges (measured on a hard development scene under the realistic simulation:
/// tracks of two maps 1.6 m apart with centroids between them, and three map instances for
/// two maps). One object seen in consecutive frames moves its centroid by much less than
/// its spread, depth noise only widening the spread. The first piece keeps the track's id,
/// later pieces get fresh ids above every existing one. Observations without depth stay
/// with the piece they follow.
pub fn split_at_jumps(tracks: Vec<crate::data::Track>, g: &Geometry) -> Vec<crate::data::Track> {
    use rayon::prelude::*;
    let mut next = tracks.iter().map(|t| t.id + 1).max().unwrap_or(0);
    let blobs: Vec<Vec<Blob>> = tracks
        .par_iter()
        .map(|t| {
            if t.observations.len() < 2 {
                return Vec::new();
            }
            t.observations
                .iter()
                .map(|o| observation_blob(o, g))
                .collect()
        })
        .collect();
    let mut out = Vec::with_capacity(tracks.len());
    for (t, blobs) in tracks.into_iter().zip(blobs) {
        if blobs.is_empty() {
            out.push(t);
            continue;
        }
        let mut pieces: Vec<Vec<crate::data::Observation>> = vec![Vec::new()];
        let mut last: Blob = None;
        for (o, b) in t.observations.into_iter().zip(blobs) {
            if let (Some((ca, ra)), Some((cb, rb))) = (last, b) {
                let d =
                    ((ca[0] - cb[0]).powi(2) + (ca[1] - cb[1]).powi(2) + (ca[2] - cb[2]).powi(2))
                        .sqrt();
                if d > ra + rb {
                    pieces.push(Vec::new());
                }
            }
            if b.is_some() {
                last = b;
            }
            pieces.last_mut().expect("never empty").push(o);
        }
        for (k, obs) in pieces.into_iter().enumerate() {
            let id = if k == 0 {
                t.id
            } else {
                next += 1;
                next - 1
            };
            out.push(crate::data::Track {
                id,
                label: t.label.clone(),
                observations: obs,
            });
        }
    }
    out
}

/// Share of the smaller mask covered by the other: above this in the common frames on average,
/// two fragments are one object seen twice ([`Link::Same`]).
pub const SAME_MASK: f64 = 0.7;
/// Below this in every common frame, two fragments are two objects ([`Link::Distinct`]).
pub const DISTINCT_MASK: f64 = 0.2;

/// `intersection / smaller area` of two masks of one frame (0 when either is empty).
pub fn containment(a: &crate::data::MaskCrop, b: &crate::data::MaskCrop) -> f64 {
    let x0 = a.x0.max(b.x0);
    let y0 = a.y0.max(b.y0);
    let x1 = (a.x0 + a.width).min(b.x0 + b.width);
    let y1 = (a.y0 + a.height).min(b.y0 + b.height);
    let mut inter = 0usize;
    for y in y0..y1.max(y0) {
        for x in x0..x1.max(x0) {
            let av = a.data[((y - a.y0) * a.width + (x - a.x0)) as usize] != 0;
            let bv = b.data[((y - b.y0) * b.width + (x - b.x0)) as usize] != 0;
            inter += (av && bv) as usize;
        }
    }
    let small = a.area().min(b.area());
    if small == 0 {
        0.0
    } else {
        inter as f64 / small as f64
    }
}

/// Image evidence between same-category fragments that share frames: coinciding masks are
/// one object, separate masks in every shared frame are two (see
/// [`ras_geometry::dedup::deduplicate_linked`]). Observations must be sorted by frame.
pub fn image_links(
    observations: &[&[crate::data::Observation]],
    categories: &[String],
) -> Vec<(usize, usize, Link)> {
    let mut out = Vec::new();
    for i in 0..observations.len() {
        for j in i + 1..observations.len() {
            if categories[i] != categories[j] {
                continue;
            }
            let (a, b) = (observations[i], observations[j]);
            let (mut p, mut q) = (0, 0);
            let (mut sum, mut max, mut shared) = (0.0, 0.0f64, 0usize);
            while p < a.len() && q < b.len() {
                match a[p].frame.cmp(&b[q].frame) {
                    std::cmp::Ordering::Less => p += 1,
                    std::cmp::Ordering::Greater => q += 1,
                    std::cmp::Ordering::Equal => {
                        let c = containment(&a[p].mask, &b[q].mask);
                        sum += c;
                        max = max.max(c);
                        shared += 1;
                        p += 1;
                        q += 1;
                    }
                }
            }
            if shared == 0 {
                continue;
            }
            if sum / shared as f64 > SAME_MASK {
                out.push((i, j, Link::Same));
            } else if max < DISTINCT_MASK {
                out.push((i, j, Link::Distinct));
            }
        }
    }
    out
}

/// Parameters of [`merge_fragments`] (those of [`DedupParams`] a graph sets).
#[derive(Clone, Copy, Debug)]
pub struct MergeParams {
    /// `tau_i = tau_scale * r_i` (the paper: 3).
    pub tau_scale: f64,
    /// Merge when either directed overlap exceeds this (the paper: 0.5).
    pub overlap: f64,
    /// Points kept per merged instance (evenly subsampled).
    pub max_points: usize,
    /// [`DedupParams::pair_tau`].
    pub pair_tau: bool,
}

/// Runs the spatial merge over `items` (each already one fragment or instance), comparing
/// labels by `category` (identity for tracks; concepts for voted labels), and returns the
/// merged instances.
pub fn merge_fragments(
    items: Vec<Instance>,
    params: &MergeParams,
    category: impl Fn(&str) -> String,
) -> Result<Vec<Instance>, ras_geometry::GeomError> {
    let fragments: Vec<Fragment> = items
        .iter()
        .map(|i| Fragment {
            category: category(&i.label),
            points: i
                .points
                .iter()
                .map(|p| Point3::new(p[0], p[1], p[2]))
                .collect(),
        })
        .collect();
    let dedup = DedupParams {
        tau_scale: params.tau_scale,
        overlap: params.overlap,
        pair_tau: params.pair_tau,
        ..DedupParams::default()
    };
    let cats: Vec<String> = fragments.iter().map(|f| f.category.clone()).collect();
    let obs: Vec<&[crate::data::Observation]> =
        items.iter().map(|i| i.observations.as_slice()).collect();
    let links = image_links(&obs, &cats);
    let result = deduplicate_linked(&fragments, &dedup, &links)?;
    tracing::debug!(
        fragments = fragments.len(),
        links = links.len(),
        candidate_pairs = result.stats.candidate_pairs,
        joining_pairs = result.stats.joining_pairs,
        conflict_pairs = result.stats.conflict_pairs,
        conflicted_components = result.stats.conflicted_components,
        "spatial merge"
    );
    log_near_misses(&items, &fragments, &result);
    let ids = result.instance_ids;
    Ok(group(items, &ids, params.max_points))
}

/// At debug level: every same-category pair that overlapped somewhat and stayed apart, with
/// its overlaps, thresholds, sizes and centres (what one reads to see why a duplicate lived).
fn log_near_misses(
    items: &[Instance],
    fragments: &[Fragment],
    result: &ras_geometry::dedup::DedupResult,
) {
    if !tracing::enabled!(tracing::Level::DEBUG) {
        return;
    }
    let centre = |f: &Fragment| {
        let n = f.points.len().max(1) as f32;
        let s = f
            .points
            .iter()
            .fold([0.0f32; 3], |a, p| [a[0] + p.x, a[1] + p.y, a[2] + p.z]);
        [s[0] / n, s[1] / n, s[2] / n]
    };
    for p in &result.overlaps {
        if result.instance_ids[p.i] == result.instance_ids[p.j] {
            continue;
        }
        let best = p.ov_ij.max(p.ov_ji.unwrap_or(0.0));
        if best < 0.02 {
            continue;
        }
        let refused = result
            .refused
            .iter()
            .any(|&(a, b)| (a, b) == (p.i, p.j) || (a, b) == (p.j, p.i));
        tracing::debug!(
            "dedup near miss `{}`: tracks {:?} ({} obs, {} pts, tau {:.4}, c {:?}) / {:?} ({} obs, {} pts, tau {:.4}, c {:?}): ov {:.3} / {:?}, refused {}",
            fragments[p.i].category,
            items[p.i].track_ids,
            items[p.i].observations.len(),
            fragments[p.i].points.len(),
            result.taus[p.i],
            centre(&fragments[p.i]),
            items[p.j].track_ids,
            items[p.j].observations.len(),
            fragments[p.j].points.len(),
            result.taus[p.j],
            centre(&fragments[p.j]),
            p.ov_ij,
            p.ov_ji,
            refused
        );
    }
}

/// Instance ids dense from 1 again after some were dropped.
pub fn renumber(mut instances: Vec<Instance>) -> Vec<Instance> {
    for (k, i) in instances.iter_mut().enumerate() {
        i.id = k + 1;
    }
    instances
}

/// Records each fragment (`fragments[k]` lifts `kept[k]`) with the instance of `instances` it
/// went into, and the merge rule `(tau_scale, overlap)` if one ran; nothing without a recorder.
pub(super) fn emit_fragments(
    ctx: &NodeContext<'_>,
    kept: &[&crate::data::Track],
    fragments: &[Fragment],
    instances: &[Instance],
    rule: Option<(f64, f64)>,
) {
    if !crate::record::recording(ctx) {
        return;
    }
    let into: std::collections::HashMap<usize, usize> = instances
        .iter()
        .flat_map(|i| i.track_ids.iter().map(move |&t| (t, i.id)))
        .collect();
    let shown: Vec<crate::record::Fragment> = kept
        .iter()
        .zip(fragments)
        .map(|(t, f)| crate::record::Fragment {
            track: t.id,
            label: &t.label,
            points: &f.points,
            instance: into.get(&t.id).copied(),
        })
        .collect();
    crate::record::emit(ctx, || crate::record::Artefact::Fragments {
        fragments: &shown,
        rule,
    });
}

/// Each track as a one-track instance carrying its lifted points (`fragments[k]` lifts
/// `kept[k]`): the items [`group`] and [`merge_fragments`] join.
pub(super) fn track_items(kept: &[&crate::data::Track], fragments: &[Fragment]) -> Vec<Instance> {
    kept.iter()
        .zip(fragments)
        .map(|(t, f)| Instance {
            id: 0,
            label: t.label.clone(),
            track_ids: vec![t.id],
            observations: t.observations.clone(),
            points: f.points.iter().map(|p| [p.x, p.y, p.z]).collect(),
        })
        .collect()
}

/// Joins `items` that share an id in `ids` into one instance each (ids renumbered from 1 in
/// order): tracks, observations (one per frame, the larger mask), points (subsampled to
/// `max_points`); the label is that of the member seen in the most frames.
pub(super) fn group(items: Vec<Instance>, ids: &[usize], max_points: usize) -> Vec<Instance> {
    let n = ids.iter().map(|i| i + 1).max().unwrap_or(0);
    let mut groups: Vec<Vec<Instance>> = (0..n).map(|_| Vec::new()).collect();
    for (item, &g) in items.into_iter().zip(ids) {
        groups[g].push(item);
    }
    let mut out = Vec::new();
    for members in groups {
        let Some(label) = members
            .iter()
            .max_by_key(|m| m.observations.len())
            .map(|m| m.label.clone())
        else {
            continue;
        };
        let mut inst = Instance {
            id: 0,
            label,
            track_ids: vec![],
            observations: vec![],
            points: vec![],
        };
        for m in members {
            inst.track_ids.extend(m.track_ids);
            inst.observations.extend(m.observations);
            inst.points.extend(m.points);
        }
        inst.track_ids.sort_unstable();
        inst.observations.sort_by_key(|o| o.frame);
        // Two fragments of one object may both see a frame: keep the larger mask.
        inst.observations.dedup_by(|b, a| {
            if a.frame == b.frame {
                if b.mask.area() > a.mask.area() {
                    std::mem::swap(a, b);
                }
                true
            } else {
                false
            }
        });
        let step = (inst.points.len() / max_points.max(1)).max(1);
        inst.points = inst.points.iter().step_by(step).copied().collect();
        if !inst.observations.is_empty() {
            inst.id = out.len() + 1;
            out.push(inst);
        }
    }
    out
}

impl Node for Spatial {
    fn manifest(&self) -> &NodeManifest {
        &self.0
    }

    fn run(&self, ctx: &NodeContext<'_>, inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        let tracks: Tracks = input(inputs, "tracks")?;
        let g: Geometry = input(inputs, "geometry")?;
        let min_obs = ctx.params.usize("min_observations")?;
        // Every track is a fragment, a one-frame one too: a small object the segmenter finds
        // only now and then (a cup, a book) leaves nothing but one-frame tracks, which merge
        // in 3D into an instance seen in many frames. Noise is what stays thin after merging.
        let split = split_at_jumps(tracks.0, &g);
        let kept: Vec<&crate::data::Track> = split.iter().collect();
        let max_points = ctx.params.usize("max_points")?;
        let fragments = fragments_of(&kept, &g, max_points);
        let items = track_items(&kept, &fragments);
        let params = MergeParams {
            tau_scale: ctx.params.f64("tau_scale")?,
            overlap: ctx.params.f64("overlap")?,
            max_points,
            pair_tau: ctx.params.bool("pair_tau")?,
        };
        let instances = merge_fragments(items, &params, str::to_string)
            .map_err(|e| NodeError::failed(format!("deduplication: {e}")))?;
        let instances = renumber(
            instances
                .into_iter()
                .filter(|i| i.observations.len() >= min_obs)
                .collect(),
        );
        // Each fragment with the instance it went into; none where the merged instance was
        // dropped as noise (seen in fewer than `min_observations` frames).
        emit_fragments(
            ctx,
            &kept,
            &fragments,
            &instances,
            Some((params.tau_scale, params.overlap)),
        );
        Ok(NodeOutputs::new().with("instances", list_value(&instances)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::{MaskCrop, Observation, Track};
    use ras_scene::{Camera, FloatMap, Intrinsics, Mask};

    /// Two frames of one camera looking down +z at a wall 2 m away.
    fn wall() -> Geometry {
        let intr = Intrinsics::from_fov(64, 48, 60.0);
        let cam = Camera {
            intrinsics: intr,
            world_to_camera: nalgebra::Isometry3::identity(),
        };
        let mut d = FloatMap::new(64, 48);
        d.data.iter_mut().for_each(|v| *v = 2.0);
        Geometry {
            frames: vec![0, 1],
            cameras: vec![cam, cam],
            depth: vec![d.clone(), d.clone()],
            confidence: vec![d.clone(), d],
            backend: "test".into(),
        }
    }

    fn obs(frame: usize, x0: u32, y0: u32) -> Observation {
        let mut m = Mask::new(64, 48);
        for y in y0..y0 + 8 {
            for x in x0..x0 + 8 {
                m.data[(y * 64 + x) as usize] = 1;
            }
        }
        Observation {
            frame,
            mask: MaskCrop::from_mask(&m).unwrap(),
            score: 1.0,
        }
    }

    #[test]
    fn a_track_that_jumps_to_a_neighbour_in_3d_is_split_and_one_that_drifts_is_not() {
        let g = wall();
        let tracks = vec![
            // One map seen in two frames, its mask moved by 2 pixels (about 8 cm at 2 m).
            Track {
                id: 4,
                label: "map".into(),
                observations: vec![obs(0, 10, 10), obs(1, 12, 10)],
            },
            // A track that continued on the map 1.7 m to the right of the first one.
            Track {
                id: 7,
                label: "map".into(),
                observations: vec![obs(0, 5, 30), obs(1, 50, 30)],
            },
        ];
        let out = split_at_jumps(tracks, &g);
        assert_eq!(out.len(), 3, "{out:?}");
        assert_eq!((out[0].id, out[0].observations.len()), (4, 2));
        assert_eq!((out[1].id, out[1].observations.len()), (7, 1));
        assert_eq!(out[1].observations[0].frame, 0);
        // The new piece gets a fresh id above every existing one.
        assert_eq!((out[2].id, out[2].observations[0].frame), (8, 1));
        assert!(out.iter().all(|t| t.label == "map"));
    }

    #[test]
    fn observations_without_depth_do_not_split_a_track() {
        let mut g = wall();
        g.frames = vec![0];
        g.cameras.truncate(1);
        g.depth.truncate(1);
        g.confidence.truncate(1);
        let t = Track {
            id: 0,
            label: "box".into(),
            observations: vec![obs(0, 10, 10), obs(1, 50, 30)],
        };
        assert_eq!(split_at_jumps(vec![t], &g).len(), 1);
    }
}
