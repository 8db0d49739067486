//! `dedup.spatial`: tracks that are one physical object become one instance (paper Stage 2).
//!
//! Each track's masks are lifted to world points with the geometry's depth and cameras; then
//! [`ras_geometry::dedup::deduplicate`] applies the paper's rule (r_i, tau_i = 3 r_i, overlap in
//! either direction > 0.5, same category only, union-find). The no-deduplication ablation is
//! `dedup.none`, wired in instead of this node.

use nalgebra::Point3;
use ras_engine::{
    Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs, ParamKind, PortType,
};
use ras_geometry::dedup::{deduplicate, DedupParams, Fragment};

use crate::data::{input, list_value, Geometry, Instance, Tracks};

pub struct Spatial(NodeManifest);

impl Spatial {
    pub fn new() -> Self {
        Spatial(
            NodeManifest::new(
                "dedup.spatial",
                "1",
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
                "tracks seen in fewer frames are dropped as noise",
            ),
        )
    }
}

impl Default for Spatial {
    fn default() -> Self {
        Self::new()
    }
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

impl Node for Spatial {
    fn manifest(&self) -> &NodeManifest {
        &self.0
    }

    fn run(&self, ctx: &NodeContext<'_>, inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        let tracks: Tracks = input(inputs, "tracks")?;
        let g: Geometry = input(inputs, "geometry")?;
        let min_obs = ctx.params.usize("min_observations")?;
        let kept: Vec<&crate::data::Track> = tracks
            .0
            .iter()
            .filter(|t| t.observations.len() >= min_obs)
            .collect();
        let max_points = ctx.params.usize("max_points")?;
        let fragments: Vec<Fragment> = kept
            .iter()
            .map(|t| Fragment {
                category: t.label.clone(),
                points: lift(t, &g, max_points),
            })
            .collect();
        let params = DedupParams {
            tau_scale: ctx.params.f64("tau_scale")?,
            overlap: ctx.params.f64("overlap")?,
            ..DedupParams::default()
        };
        let ids: Vec<usize> = deduplicate(&fragments, &params)
            .map_err(|e| NodeError::failed(format!("deduplication: {e}")))?
            .instance_ids;
        let instances = assemble(&kept, &fragments, &ids, max_points);
        if crate::record::recording(ctx) {
            let dropped = tracks.0.iter().filter(|t| t.observations.len() < min_obs);
            let shown: Vec<crate::record::Fragment> = kept
                .iter()
                .zip(&fragments)
                .zip(&ids)
                .map(|((t, f), &i)| crate::record::Fragment {
                    track: t.id,
                    label: &t.label,
                    points: &f.points,
                    instance: Some(i + 1),
                })
                .chain(dropped.map(|t| crate::record::Fragment {
                    track: t.id,
                    label: &t.label,
                    points: &[],
                    instance: None,
                }))
                .collect();
            let rule = Some((params.tau_scale, params.overlap));
            crate::record::emit(ctx, || crate::record::Artefact::Fragments {
                fragments: &shown,
                rule,
            });
        }
        Ok(NodeOutputs::new().with("instances", list_value(&instances)))
    }
}

/// The instances of `ids` (one id per kept track): each gathers its tracks' observations (one
/// per frame, the larger mask where two fragments see a frame) and lifted points.
pub(super) fn assemble(
    kept: &[&crate::data::Track],
    fragments: &[Fragment],
    ids: &[usize],
    max_points: usize,
) -> Vec<Instance> {
    let n = ids.iter().map(|i| i + 1).max().unwrap_or(0);
    let mut instances: Vec<Instance> = (0..n)
        .map(|i| Instance {
            id: i + 1,
            label: String::new(),
            track_ids: vec![],
            observations: vec![],
            points: vec![],
        })
        .collect();
    for (k, (t, frag)) in kept.iter().zip(fragments).enumerate() {
        let inst = &mut instances[ids[k]];
        inst.label = t.label.clone();
        inst.track_ids.push(t.id);
        inst.observations.extend(t.observations.iter().cloned());
        inst.points
            .extend(frag.points.iter().map(|p| [p.x, p.y, p.z]));
    }
    for inst in &mut instances {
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
        let step = (inst.points.len() / max_points).max(1);
        inst.points = inst.points.iter().step_by(step).copied().collect();
    }
    instances.retain(|i| !i.observations.is_empty());
    instances
}
