//! Physical plausibility of the prediction in its own room frame (no ground truth needed):
//! floating gaps, interpenetration (object–object, floor, walls), tilt of supported objects,
//! and (feature `physics`) a rigid-body settle test — the failure modes the paper's refinement
//! stage targets (Fig. 6g: floating, floor intersection, axes off gravity).
//!
//! Interpenetration depth of object `a` into `b` is estimated from surface samples: a sample
//! `p` of `a` that lies inside `b`'s world bbox is *inside* `b` when `(p − q) · n_q < 0` for
//! the nearest sample `q` of `b` with outward face normal `n_q`; its depth is `|p − q|`. The
//! pair depth is the maximum over both directions. Unlike a bbox-overlap test this is not
//! fooled by concave objects (a book on a shelf lies inside the shelf's bbox but outside its
//! boards); it assumes consistently outward (counter-clockwise) winding, and sampling adds up
//! to about one sample spacing of noise, so depths below [`PhysicalOptions::contact_tolerance`]
//! count as contact, not penetration. The axis-aligned bbox overlap depth is reported beside it
//! as the cheap, winding-independent bound.

use nalgebra::{Point3, Vector3};
use ras_geometry::spatial_index::KdTree;
use ras_scene::Sim3;
use serde::Serialize;

use crate::prediction::{PredRelation, Wall};
use crate::sampling::Samples;

/// Settings of the plausibility checks.
#[derive(Clone, Debug, PartialEq)]
pub struct PhysicalOptions {
    /// Depths and gaps below this (metres) count as contact.
    pub contact_tolerance: f64,
    pub settle: bool,
    pub settle_seconds: f64,
}

impl Default for PhysicalOptions {
    fn default() -> Self {
        PhysicalOptions {
            contact_tolerance: 0.01,
            settle: true,
            settle_seconds: 2.0,
        }
    }
}

/// An object as the checks see it (room frame).
#[derive(Clone, Debug)]
pub struct PhysObject {
    pub id: u64,
    pub label: String,
    pub pose: Sim3,
    /// Canonical-frame bbox of the mesh.
    pub canonical_min: [f64; 3],
    pub canonical_max: [f64; 3],
    /// Room-frame axis-aligned bbox of the posed mesh.
    pub min: [f64; 3],
    pub max: [f64; 3],
    /// Room-frame surface samples of this object.
    pub samples: Samples,
    /// Room-frame posed vertices (for floor / wall tests: exact extremes).
    pub vertices: Vec<Point3<f64>>,
}

/// Mean and maximum of a set of values (0 for none).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Stat {
    pub count: usize,
    pub mean: f64,
    pub max: f64,
}

impl Stat {
    pub fn of(v: &[f64]) -> Stat {
        if v.is_empty() {
            return Stat::default();
        }
        Stat {
            count: v.len(),
            mean: v.iter().sum::<f64>() / v.len() as f64,
            max: v.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        }
    }
}

#[derive(Clone, Debug, Serialize)]
pub struct SupportGap {
    pub object: u64,
    pub label: String,
    /// `floor` or the supporter's id.
    pub supporter: String,
    /// Lowest point minus supporter top: > 0 floats, < 0 sinks in.
    pub gap: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct Penetration {
    pub a: u64,
    pub b: u64,
    /// Sample-based depth (see module docs).
    pub depth: f64,
    /// Axis-aligned bbox overlap depth (smallest axis overlap).
    pub bbox_depth: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct Tilt {
    pub object: u64,
    pub label: String,
    pub degrees: f64,
}

#[derive(Clone, Debug, Default, Serialize)]
pub struct SettleReport {
    pub available: bool,
    pub seconds: f64,
    /// Displacement of each dynamic body's centre after `seconds` (metres).
    pub displacement: Stat,
    /// Rotation of each dynamic body (degrees).
    pub rotation_degrees: Stat,
    pub dynamic_bodies: usize,
    pub note: Option<String>,
}

#[derive(Clone, Debug, Default, Serialize)]
pub struct PhysicalReport {
    /// Floating part (`max(gap, 0)`) of every `supported_by` object.
    pub floating_gap: Stat,
    /// Sinking part (`max(-gap, 0)`) of the same objects.
    pub sinking_depth: Stat,
    pub support_gaps: Vec<SupportGap>,
    /// Object pairs penetrating deeper than the contact tolerance.
    pub interpenetration: Stat,
    pub penetrating_pairs: Vec<Penetration>,
    /// Depth below the floor (z < 0) of every object.
    pub floor_penetration: Stat,
    /// Depth behind the nearest violated wall of every object not embedded in a wall.
    pub wall_penetration: Stat,
    /// Angle between canonical up (pose · +y) and +z of `supported_by` objects.
    pub tilt_degrees: Stat,
    pub tilts: Vec<Tilt>,
    pub settle: SettleReport,
    pub contact_tolerance: f64,
}

fn has_relation(rel: &[PredRelation], id: u64, kind: &str) -> bool {
    rel.iter().any(|r| r.object == id && r.relation == kind)
}

/// Smallest per-axis overlap of two boxes (0 when disjoint).
pub fn bbox_overlap_depth(a: &PhysObject, b: &PhysObject) -> f64 {
    (0..3)
        .map(|k| (a.max[k].min(b.max[k]) - a.min[k].max(b.min[k])).max(0.0))
        .fold(f64::INFINITY, f64::min)
}

/// Deepest sample of `a` inside `b` (see module docs), 0 when none.
pub fn depth_inside(a: &PhysObject, b: &PhysObject, b_tree: &KdTree) -> f64 {
    let inside_box = |p: &Point3<f32>| {
        (0..3).all(|k| f64::from(p[k]) >= b.min[k] && f64::from(p[k]) <= b.max[k])
    };
    let mut deepest = 0.0f64;
    for p in a.samples.points.iter().filter(|p| inside_box(p)) {
        let Some(nn) = b_tree.nearest(p) else {
            continue;
        };
        let q = b.samples.points[nn.index];
        let n: Vector3<f32> = b.samples.normals[nn.index];
        if (p - q).dot(&n) < 0.0 {
            deepest = deepest.max(f64::from(nn.distance()));
        }
    }
    deepest
}

/// Runs every check except the settle test (see [`crate::settle`]).
pub fn evaluate_physical(
    objects: &[PhysObject],
    relations: &[PredRelation],
    walls: &[Wall],
    opts: &PhysicalOptions,
) -> PhysicalReport {
    let tol = opts.contact_tolerance;
    let by_id = |id: u64| objects.iter().find(|o| o.id == id);
    // Support gaps and tilt.
    let mut gaps = Vec::new();
    let mut tilts = Vec::new();
    for o in objects {
        let Some(r) = relations
            .iter()
            .find(|r| r.object == o.id && r.relation == "supported_by")
        else {
            continue;
        };
        let (top, supporter) = match r.target_object.and_then(by_id) {
            Some(s) => (s.max[2], s.id.to_string()),
            None => (0.0, "floor".to_string()),
        };
        gaps.push(SupportGap {
            object: o.id,
            label: o.label.clone(),
            supporter,
            gap: o.min[2] - top,
        });
        let up = o.pose.rotation * Vector3::y();
        let cos = up.dot(&Vector3::z()).clamp(-1.0, 1.0);
        tilts.push(Tilt {
            object: o.id,
            label: o.label.clone(),
            degrees: cos.acos().to_degrees(),
        });
    }
    let floating: Vec<f64> = gaps.iter().map(|g| g.gap.max(0.0)).collect();
    let sinking: Vec<f64> = gaps.iter().map(|g| (-g.gap).max(0.0)).collect();

    // Pairwise interpenetration.
    let trees: Vec<Option<KdTree>> = objects
        .iter()
        .map(|o| KdTree::new(&o.samples.points).ok())
        .collect();
    let mut pairs = Vec::new();
    for i in 0..objects.len() {
        for j in i + 1..objects.len() {
            let (a, b) = (&objects[i], &objects[j]);
            let bbox_depth = bbox_overlap_depth(a, b);
            if bbox_depth <= 0.0 {
                continue;
            }
            let (Some(ta), Some(tb)) = (&trees[i], &trees[j]) else {
                continue;
            };
            let depth = depth_inside(a, b, tb).max(depth_inside(b, a, ta));
            if depth > tol {
                pairs.push(Penetration {
                    a: a.id,
                    b: b.id,
                    depth,
                    bbox_depth,
                });
            }
        }
    }
    let floor: Vec<f64> = objects.iter().map(|o| (-o.min[2]).max(0.0)).collect();
    let wall: Vec<f64> = objects
        .iter()
        .filter(|o| !has_relation(relations, o.id, "embedded_in"))
        .map(|o| {
            walls
                .iter()
                .map(|w| {
                    let n = Vector3::from(w.normal);
                    let lowest = o
                        .vertices
                        .iter()
                        .map(|v| n.dot(&v.coords))
                        .fold(f64::INFINITY, f64::min);
                    (w.offset - lowest).max(0.0)
                })
                .fold(0.0, f64::max)
        })
        .collect();
    PhysicalReport {
        floating_gap: Stat::of(&floating),
        sinking_depth: Stat::of(&sinking),
        support_gaps: gaps,
        interpenetration: Stat::of(&pairs.iter().map(|p| p.depth).collect::<Vec<_>>()),
        penetrating_pairs: pairs,
        floor_penetration: Stat::of(&floor),
        wall_penetration: Stat::of(&wall),
        tilt_degrees: Stat::of(&tilts.iter().map(|t| t.degrees).collect::<Vec<_>>()),
        tilts,
        settle: SettleReport::default(),
        contact_tolerance: tol,
    }
}
