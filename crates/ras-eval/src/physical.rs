//! Physical plausibility of the prediction in its own room frame: floating gaps,
//! interpenetration (object–object, floor, walls), tilt, and (feature `physics`) a rigid-body
//! settle test — the failure modes the paper's refinement stage targets (Fig. 6g: floating,
//! floor intersection, axes off gravity).
//!
//! **Every metric can fail.** Gap and tilt are measured on *every* object, geometrically, not
//! on the objects the pipeline itself labelled `supported_by` (those are exactly the objects
//! refinement snaps into place, so their gap is zero by construction). An object is expected
//! to rest on something unless it is wall-mounted (`attached_to` / `embedded_in`), and that
//! is decided by the ground truth's relation of its matched ground-truth object when there is
//! one, by the prediction's own relation only for unmatched objects. Its gap is its lowest
//! point minus the highest supporting surface under it: the floor (z = 0) or the top of
//! another object's near-horizontal surface (samples with `|n_z| > 0.7`) inside its xy
//! footprint and below its mid-height, where that other object starts lower than it does, so a book on a shelf's middle board is measured
//! against that board, not the shelf's top. An overlapping object whose whole bbox lies below
//! the mid-height also offers its bbox top, so a small object on a sparsely sampled table top
//! (no sample inside its footprint) is still measured against the table.
//!
//! **Tilt is measured on the geometry, in the settle test** ([`crate::settle`]): how far each
//! object tips when released (`settle.tip_degrees`, the angle between its up direction before
//! and after), with colliders built from the posed mesh itself ([`convex_parts`]). The angle
//! between the asset's canonical up (pose · +y) and gravity is still reported, named for what it
//! is (`canonical_tilt_degrees`): a generated asset's canonical frame can be a few degrees off its
//! geometry, so an object standing flat on its base may have a canonical tilt, and one with no
//! canonical tilt may stand on an edge. It is a statement about the asset's frame, not about
//! whether the object stands.
//!
//! Interpenetration depth of object `a` into `b`: the deepest surface sample of `a` that lies
//! inside `b`'s world bbox and behind `b`'s surface, measured as its exact distance to `b`'s
//! triangles ([`ras_geometry::surface_distance`]; the nearest triangle's outward face normal
//! says which side). The pair depth is the maximum over both directions. Unlike a
//! bbox-overlap test this is not fooled by concave objects (a book on a shelf lies inside the
//! shelf's bbox but outside its boards); it assumes consistently outward (counter-clockwise)
//! winding. The depth is capped by the distance out of `b`'s bbox, which for a closed mesh is
//! never the smaller one; it matters for open meshes (a generated asset missing its unseen
//! bottom), where a point under the missing face would otherwise be as deep as the distance to
//! the object's top. It used to be the distance to `b`'s nearest surface *sample*, which cannot fall
//! below the sample spacing: on a hard scene evaluated with 3k samples per object, books lying
//! on a table top within 1 mm of it (trimesh's signed distance) were reported 7.5 cm deep.
//! Depths below [`PhysicalOptions::contact_tolerance`] count as contact. The axis-aligned bbox
//! overlap depth is reported beside it as the cheap, winding-independent figure.

use nalgebra::{Point3, Vector3};
use ras_geometry::surface_distance::SurfaceTree;
use ras_scene::Sim3;
use rayon::prelude::*;
use serde::Serialize;

use crate::sampling::Samples;
use ras_scene::{Relation, RelationKind, Wall};

/// A body that moves farther than this in the settle test was not at rest (1 cm).
pub const MOVING_THRESHOLD: f64 = 0.01;

/// How each object is held. Why the ground truth decides when it can: the prediction's own
/// relations are what refinement acted on, so judging plausibility by them would make the
/// pipeline its own referee. `gt_mount[i]` is the mount of the ground-truth object matched to
/// prediction `i`, if any.
pub fn mounts(ids: &[u64], gt_mount: &[Option<Mount>], relations: &[Relation]) -> Vec<Mount> {
    ids.iter()
        .zip(gt_mount)
        .map(|(&id, gt)| {
            gt.unwrap_or_else(|| {
                let has = |kind: RelationKind| {
                    relations
                        .iter()
                        .any(|r| r.object as u64 == id && r.relation == kind)
                };
                if has(RelationKind::EmbeddedIn) {
                    Mount::Embedded
                } else if has(RelationKind::AttachedTo) {
                    Mount::Attached
                } else {
                    Mount::Resting
                }
            })
        })
        .collect()
}

/// Settings of the plausibility checks.
#[derive(Clone, Debug, PartialEq)]
pub struct PhysicalOptions {
    /// Depths and gaps below this (metres) count as contact.
    pub contact_tolerance: f64,
    /// Run the rigid-body settle test.
    pub settle: bool,
    /// Simulated seconds of the settle test.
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
    /// Object id in `scene.json`.
    pub id: u64,
    /// The object's label (for reports).
    pub label: String,
    /// Canonical → room frame pose.
    pub pose: Sim3,
    /// Canonical-frame bbox of the mesh.
    pub canonical_min: [f64; 3],
    /// See `canonical_min`.
    pub canonical_max: [f64; 3],
    /// Room-frame axis-aligned bbox of the posed mesh.
    pub min: [f64; 3],
    /// See `min`.
    pub max: [f64; 3],
    /// Room-frame surface samples of this object.
    pub samples: Samples,
    /// Room-frame posed vertices (for floor / wall tests: exact extremes; the settle test's
    /// colliders).
    pub vertices: Vec<Point3<f64>>,
    /// The mesh's triangles, indices into `vertices` (the settle test's convex parts).
    pub triangles: Vec<[u32; 3]>,
}

/// Mean and maximum of a set of values (0 for none).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Stat {
    /// Number of values.
    pub count: usize,
    /// Mean of the values (0 for none).
    pub mean: f64,
    /// Largest value (0 for none).
    pub max: f64,
}

impl Stat {
    /// The statistics of `v`.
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

/// Signed gap between an object expected to rest on something and what it rests on.
#[derive(Clone, Debug, Serialize)]
pub struct SupportGap {
    /// Object id.
    pub object: u64,
    /// Object label.
    pub label: String,
    /// `floor` or the supporter's id.
    pub supporter: String,
    /// Lowest point minus supporter top: > 0 floats, < 0 sinks in.
    pub gap: f64,
}

/// One penetrating object pair (depths in metres).
#[derive(Clone, Debug, Serialize)]
pub struct Penetration {
    /// Id of the first object.
    pub a: u64,
    /// Id of the second object.
    pub b: u64,
    /// Deepest sample of either inside the other, by its distance to the other's triangles
    /// (see module docs).
    pub depth: f64,
    /// Axis-aligned bbox overlap depth (smallest axis overlap).
    pub bbox_depth: f64,
}

/// Angle between an object's canonical up (pose · +y) and +z: the asset frame's tilt.
#[derive(Clone, Debug, Serialize)]
pub struct Tilt {
    /// Object id.
    pub object: u64,
    /// Object label.
    pub label: String,
    /// The tilt (degrees).
    pub degrees: f64,
}

/// One dynamic body after the settle test.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct SettledObject {
    /// Object id.
    pub object: u64,
    /// Object label.
    pub label: String,
    /// Centre-of-mass displacement (metres).
    pub displacement: f64,
    /// How far it tipped: angle between its up direction before and after (degrees; a spin
    /// about the vertical is no tip).
    pub tip_degrees: f64,
    /// Convex parts its collider was made of.
    pub parts: usize,
}

/// The rapier3d settle test (see [`crate::settle`]): how far the dynamic bodies move when the
/// scene is let go under gravity. A plausible scene barely moves.
#[derive(Clone, Debug, Default, Serialize)]
pub struct SettleReport {
    /// False without the `physics` feature or when the test is off; `note` says why.
    pub available: bool,
    /// Simulated seconds.
    pub seconds: f64,
    /// What each object's collider is (see [`crate::settle`]).
    pub collider: String,
    /// Centre-of-mass displacement of each dynamic body after `seconds` (metres).
    pub displacement: Stat,
    /// Whole rotation of each dynamic body (degrees; spin about the vertical included).
    pub rotation_degrees: Stat,
    /// Tip of each dynamic body (degrees; see [`SettledObject::tip_degrees`]): the tilt
    /// column of the tables.
    pub tip_degrees: Stat,
    /// Every dynamic body, in id order.
    pub objects: Vec<SettledObject>,
    /// Bodies free to move (wall-mounted objects are static).
    pub dynamic_bodies: usize,
    /// Share of dynamic bodies whose centre moved more than [`MOVING_THRESHOLD`] (0..1).
    pub moved_share: f64,
    /// The threshold of `moved_share` (metres).
    pub moving_threshold: f64,
    /// Why the test did not run, when it did not.
    pub note: Option<String>,
}

/// Physical plausibility of the prediction in its own room frame (needs no ground truth, so no
/// alignment is applied). Distances in metres, angles in degrees.
#[derive(Clone, Debug, Default, Serialize)]
pub struct PhysicalReport {
    /// Floating part (`max(gap, 0)`) of every object expected to rest on something.
    pub floating_gap: Stat,
    /// Sinking part (`max(-gap, 0)`) of the same objects.
    pub sinking_depth: Stat,
    /// The gap of every resting object, in id order.
    pub support_gaps: Vec<SupportGap>,
    /// Object pairs penetrating deeper than the contact tolerance.
    pub interpenetration: Stat,
    /// Deepest penetration of each object into any other (0 below the contact tolerance),
    /// over all objects: `max` is the worst pair, `mean` how widespread it is.
    pub interpenetration_per_object: Stat,
    /// Every pair counted in `interpenetration`.
    pub penetrating_pairs: Vec<Penetration>,
    /// Depth below the floor (z < 0) of every object.
    pub floor_penetration: Stat,
    /// Depth behind the nearest violated wall of every object not embedded in a wall.
    pub wall_penetration: Stat,
    /// Angle between canonical up (pose · +y) and +z, every object: the asset frame's tilt,
    /// not the geometry's (see module docs; the geometry's is `settle.tip_degrees`).
    pub canonical_tilt_degrees: Stat,
    /// Every object's canonical tilt, in id order.
    pub canonical_tilts: Vec<Tilt>,
    /// The settle test.
    pub settle: SettleReport,
    /// The contact tolerance used (metres; [`PhysicalOptions::contact_tolerance`]).
    pub contact_tolerance: f64,
}

/// How an object is held: resting on something (its gap is measured), attached to a wall
/// (flush with it) or embedded in one (doors, windows: they straddle the wall plane).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mount {
    /// Stands on the floor or on another object; its support gap is checked.
    Resting,
    /// Hangs on a wall (`attached_to`); no support gap, checked against wall penetration.
    Attached,
    /// Built into a wall (`embedded_in`); exempt from the wall-penetration check.
    Embedded,
}

/// Smallest per-axis overlap of two boxes (0 when disjoint).
pub fn bbox_overlap_depth(a: &PhysObject, b: &PhysObject) -> f64 {
    (0..3)
        .map(|k| (a.max[k].min(b.max[k]) - a.min[k].max(b.min[k])).max(0.0))
        .fold(f64::INFINITY, f64::min)
}

/// Deepest sample of `a` inside `b` (see module docs), 0 when none.
pub fn depth_inside(a: &PhysObject, b: &PhysObject, b_surface: &SurfaceTree) -> f64 {
    let inside_box = |p: &Point3<f32>| {
        (0..3).all(|k| f64::from(p[k]) >= b.min[k] && f64::from(p[k]) <= b.max[k])
    };
    // The way out of a closed solid is never longer than the way out of its bbox, so the
    // bbox bound changes nothing there; on an open mesh (a generated asset with no bottom) it
    // stops a point under the missing face from counting the whole object's height.
    let bbox_exit = |p: &Point3<f64>| {
        (0..3)
            .map(|k| (p[k] - b.min[k]).min(b.max[k] - p[k]))
            .fold(f64::INFINITY, f64::min)
    };
    a.samples
        .points
        .iter()
        .filter(|p| inside_box(p))
        .map(|p| Point3::new(p.x as f64, p.y as f64, p.z as f64))
        .filter_map(|p| {
            let n = b_surface.nearest(&p);
            n.inside.then(|| n.distance.min(bbox_exit(&p)))
        })
        .fold(0.0, f64::max)
}

/// Minimum `|n_z|` of a sample that counts as part of a supporting (near-horizontal) surface.
const HORIZONTAL: f32 = 0.7;

/// Height of the highest supporting surface under `o` and what it belongs to (see module
/// docs): the floor at 0, or another object's near-horizontal samples inside `o`'s xy
/// footprint below its mid-height.
fn support_under(o: usize, objects: &[PhysObject], tol: f64) -> (f64, String) {
    let a = &objects[o];
    let mid = 0.5 * (a.min[2] + a.max[2]);
    let mut best = (0.0f64, "floor".to_string());
    for (j, b) in objects.iter().enumerate() {
        let overlaps = (0..2).all(|k| b.min[k] < a.max[k] && b.max[k] > a.min[k]);
        // A supporter starts below the object's bottom: a chair pushed under a table is not
        // the table's support, however its seat height compares with the table's.
        if j == o || !overlaps || b.min[2] >= a.min[2] - tol {
            continue;
        }
        let mut top = f64::NEG_INFINITY;
        for (p, n) in b.samples.points.iter().zip(&b.samples.normals) {
            let (x, y, z) = (f64::from(p.x), f64::from(p.y), f64::from(p.z));
            if n.z.abs() > HORIZONTAL
                && z < mid
                && z > top
                && (a.min[0]..=a.max[0]).contains(&x)
                && (a.min[1]..=a.max[1]).contains(&y)
            {
                top = z;
            }
        }
        if b.max[2] < mid {
            top = top.max(b.max[2]);
        }
        if top > best.0 {
            best = (top, b.id.to_string());
        }
    }
    best
}

/// Runs every check except the settle test (see [`crate::settle`]). `mounts[i]` says whether
/// `objects[i]` should rest on something (see module docs).
pub fn evaluate_physical(
    objects: &[PhysObject],
    mounts: &[Mount],
    walls: &[Wall],
    opts: &PhysicalOptions,
) -> PhysicalReport {
    assert_eq!(objects.len(), mounts.len(), "one mount per object");
    let tol = opts.contact_tolerance;
    // Support gaps (resting objects) and tilt (every object).
    let gaps: Vec<SupportGap> = (0..objects.len())
        .into_par_iter()
        .filter(|&i| mounts[i] == Mount::Resting)
        .map(|i| {
            let o = &objects[i];
            let (top, supporter) = support_under(i, objects, tol);
            SupportGap {
                object: o.id,
                label: o.label.clone(),
                supporter,
                gap: o.min[2] - top,
            }
        })
        .collect();
    let tilts: Vec<Tilt> = objects
        .iter()
        .map(|o| {
            let up = o.pose.rotation * Vector3::y();
            let cos = up.dot(&Vector3::z()).clamp(-1.0, 1.0);
            Tilt {
                object: o.id,
                label: o.label.clone(),
                degrees: cos.acos().to_degrees(),
            }
        })
        .collect();
    let floating: Vec<f64> = gaps.iter().map(|g| g.gap.max(0.0)).collect();
    let sinking: Vec<f64> = gaps.iter().map(|g| (-g.gap).max(0.0)).collect();

    // Pairwise interpenetration: candidate pairs by bbox overlap, k-d trees only for objects
    // in a candidate pair.
    let candidates: Vec<(usize, usize, f64)> = (0..objects.len())
        .into_par_iter()
        .flat_map_iter(|i| {
            (i + 1..objects.len()).filter_map(move |j| {
                let d = bbox_overlap_depth(&objects[i], &objects[j]);
                (d > 0.0).then_some((i, j, d))
            })
        })
        .collect();
    let mut needed = vec![false; objects.len()];
    for &(i, j, _) in &candidates {
        needed[i] = true;
        needed[j] = true;
    }
    let trees: Vec<Option<SurfaceTree>> = objects
        .par_iter()
        .zip(&needed)
        .map(|(o, &n)| {
            n.then(|| SurfaceTree::new(&o.vertices, &o.triangles))
                .flatten()
        })
        .collect();
    let pairs: Vec<Penetration> = candidates
        .par_iter()
        .filter_map(|&(i, j, bbox_depth)| {
            let (a, b) = (&objects[i], &objects[j]);
            let (Some(ta), Some(tb)) = (&trees[i], &trees[j]) else {
                return None;
            };
            let depth = depth_inside(a, b, tb).max(depth_inside(b, a, ta));
            (depth > tol).then_some(Penetration {
                a: a.id,
                b: b.id,
                depth,
                bbox_depth,
            })
        })
        .collect();
    let mut per_object = vec![0.0f64; objects.len()];
    let index: std::collections::HashMap<u64, usize> =
        objects.iter().enumerate().map(|(i, o)| (o.id, i)).collect();
    for p in &pairs {
        for id in [p.a, p.b] {
            let k = index[&id];
            per_object[k] = per_object[k].max(p.depth);
        }
    }
    let floor: Vec<f64> = objects.iter().map(|o| (-o.min[2]).max(0.0)).collect();
    let wall: Vec<f64> = objects
        .iter()
        .zip(mounts)
        .filter(|(_, m)| **m != Mount::Embedded)
        .map(|(o, _)| {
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
        interpenetration_per_object: Stat::of(&per_object),
        penetrating_pairs: pairs,
        floor_penetration: Stat::of(&floor),
        wall_penetration: Stat::of(&wall),
        canonical_tilt_degrees: Stat::of(&tilts.iter().map(|t| t.degrees).collect::<Vec<_>>()),
        canonical_tilts: tilts,
        settle: SettleReport::default(),
        contact_tolerance: tol,
    }
}

/// Most convex parts one object's settle collider is made of; beyond, the smallest parts
/// share one hull.
pub const MAX_PARTS: usize = 256;

/// The convex parts of a posed mesh for the settle test: its connected components, after
/// welding vertices closer than 0.1 mm (flat-shaded meshes repeat each corner per face), each
/// as the extreme points of its vertices along [`SUPPORT_DIRECTIONS`] directions, merged within
/// 1 mm; a convex hull of each is the collider (an inner approximation of the component's hull
/// within about 1% of its radius on round parts, exact on boxes). Why extreme points: thousands
/// of nearly coplanar or nearly coincident vertices make quickhull return hulls that miss
/// points or have wrong mass properties. Why components and not one hull:
/// a table's hull would fill the space under its top and a shelf's the space between its
/// boards, ejecting the chair pushed under it and the books on them, where the mesh itself
/// holds them. Components with fewer than 4 vertices are dropped (no volume). Beyond
/// [`MAX_PARTS`], the smallest components (by vertex count) are merged into one part.
pub fn convex_parts(vertices: &[Point3<f64>], triangles: &[[u32; 3]]) -> Vec<Vec<Point3<f64>>> {
    use std::collections::HashMap;
    if triangles.is_empty() {
        return if vertices.len() >= 4 {
            vec![vertices.to_vec()]
        } else {
            Vec::new()
        };
    }
    const WELD: f64 = 1e-4;
    let mut weld: HashMap<[i64; 3], usize> = HashMap::new();
    let key = |p: &Point3<f64>| {
        [
            (p.x / WELD).round() as i64,
            (p.y / WELD).round() as i64,
            (p.z / WELD).round() as i64,
        ]
    };
    let rep: Vec<usize> = vertices
        .iter()
        .enumerate()
        .map(|(i, p)| *weld.entry(key(p)).or_insert(i))
        .collect();
    let mut uf = ras_geometry::union_find::UnionFind::new(vertices.len());
    for t in triangles {
        let [a, b, c] = t.map(|k| rep.get(k as usize).copied().unwrap_or(0));
        uf.union(a, b);
        uf.union(b, c);
    }
    let mut groups: HashMap<usize, Vec<usize>> = HashMap::new();
    let mut used = vec![false; vertices.len()];
    for t in triangles {
        for &k in t {
            let k = k as usize;
            if k < vertices.len() && !used[rep[k]] {
                used[rep[k]] = true;
                groups
                    .entry(uf.find(rep[k]).unwrap_or(rep[k]))
                    .or_default()
                    .push(rep[k]);
            }
        }
    }
    let dirs = support_directions();
    let mut parts: Vec<Vec<Point3<f64>>> = groups
        .into_values()
        .filter(|g| g.len() >= 4)
        .map(|g| support_points(&g.iter().map(|&k| vertices[k]).collect::<Vec<_>>(), &dirs))
        .filter(|g| g.len() >= 4)
        .collect();
    // Deterministic order: largest first, then by first vertex.
    parts.sort_by(|a, b| {
        b.len().cmp(&a.len()).then_with(|| {
            let (p, q) = (a[0], b[0]);
            p.x.total_cmp(&q.x)
                .then(p.y.total_cmp(&q.y))
                .then(p.z.total_cmp(&q.z))
        })
    });
    if parts.len() > MAX_PARTS {
        let rest: Vec<Point3<f64>> = parts.drain(MAX_PARTS - 1..).flatten().collect();
        parts.push(rest);
    }
    parts
}

/// Directions along which [`convex_parts`] keeps each component's extreme point.
pub const SUPPORT_DIRECTIONS: usize = 162;

/// [`SUPPORT_DIRECTIONS`] directions spread over the sphere (Fibonacci lattice) plus the six
/// axes (boxes keep their faces' corners).
fn support_directions() -> Vec<Vector3<f64>> {
    let n = SUPPORT_DIRECTIONS - 6;
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    let mut d: Vec<Vector3<f64>> = (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let r = (1.0 - z * z).sqrt();
            let t = golden * i as f64;
            Vector3::new(r * t.cos(), r * t.sin(), z)
        })
        .collect();
    for k in 0..3 {
        for s in [1.0, -1.0] {
            let mut v = Vector3::zeros();
            v[k] = s;
            d.push(v);
        }
    }
    d
}

/// The extreme point of `points` along each direction, points within 1 mm of an earlier one
/// dropped.
fn support_points(points: &[Point3<f64>], dirs: &[Vector3<f64>]) -> Vec<Point3<f64>> {
    const MERGE: f64 = 1e-3;
    let mut out: Vec<Point3<f64>> = Vec::new();
    for d in dirs {
        let best = points
            .iter()
            .max_by(|a, b| a.coords.dot(d).total_cmp(&b.coords.dot(d)))
            .copied();
        if let Some(p) = best {
            if out.iter().all(|q| (q - p).norm() > MERGE) {
                out.push(p);
            }
        }
    }
    out
}
