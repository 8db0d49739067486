//! `refine.apply_rules`: relation rules that make the scene physically plausible (paper Stage 5).
//!
//! Rules act in the asset's canonical axes (y up, +z front):
//! - `supported_by`: rotate so the canonical up axis is gravity's up, keeping the forward axis's
//!   heading, then move vertically until the bottom touches the surface actually under it
//!   (see [`super::contact`]): vertical rays from the object's bottom, starting `reach` of its
//!   height above it, onto the named supporter's mesh; where that supporter has no surface
//!   under the footprint, the highest surface of any other object under it within the object's
//!   height (or 15 cm), else the floor when that close, else the supporter's highest point.
//!   An object sunk into its named supporter's top deeper than that reach (rays from `reach`
//!   would start under the top) rests on the top. Floor objects rest at z = 0.
//! - no usable support (no relation, a supporter that is no object, or a named supporter with no
//!   surface under the footprint), and not on a wall: the edge is inferred from geometry first
//!   ([`infer_supports`]): `supported_by` the highest object surface under the footprint at any
//!   depth, else the floor, with a `reason` in the relation; then the rule above applies.
//! - `attached_to` wall: upright, front along the nearest wall's inward normal, back flush with
//!   the wall; `embedded_in` wall: the same, centred on the wall plane.
//!
//! Then, for a few rounds, objects that interpenetrate (surface samples of the meshes, as the
//! evaluation measures it, so concave furniture is not mistaken for its box) are pushed apart
//! horizontally by the estimated minimal separating translation, shared so the smaller and less
//! confident (alignment IoU) object moves more, wall items not at all, each carrying what rests
//! on it; an object and its own supporter are left to contact. Moves are capped relative to the
//! object's size, so a gross error (a duplicate) is not "fixed" by throwing objects across the
//! room. Everything that moved gets a new contact pass.
//!
//! Only vertical contact moves and bounded horizontal separations change positions: both are
//! small against the object's own alignment error wherever the relation is right, so the
//! reprojection is not made worse beyond that error (the no-refine ablation measures it).
//!
//! The node refines a scene that `scene.assemble` put together in the room frame, so the
//! no-refinement ablation is this node removed (the export reads the assembled scene), and the
//! scene-graph-only ablation is `refine.scene_graph` in its place.

use std::collections::HashMap;

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use ras_engine::{
    Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs, ParamKind, PortType,
};
use ras_scene::{Mesh, Sim3};

use super::contact::{
    box_over, convex_hull_2d, horizontal_separation, inside_exit, level_base, shift_over,
    support_under, Posed, Samples, TOUCH,
};
use crate::data::{input, Object, Plane, PortData, RelationKind, Relations, Scene};

/// The `refine.apply_rules` node type: the rule refiner of Stage 5 (module docs).
pub struct ApplyRules(NodeManifest);

impl ApplyRules {
    /// The node type with its manifest (ports, params), for the registry.
    pub fn new() -> Self {
        ApplyRules(
            NodeManifest::new("refine.apply_rules", "9", "Applies relation rules (gravity alignment, contact with the support surface under the footprint, wall snapping) and separates interpenetrating objects (Stage 5).")
                .input("scene", PortType::Scene, "the assembled scene, in the room frame")
                .output("scene", PortType::Scene, "the refined scene")
                .param("separate", ParamKind::Bool, Some(serde_json::json!(true)), "push interpenetrating objects apart (mesh samples; minimal horizontal translation, the smaller, less confident object moving more)")
                .param("reach", ParamKind::Float { min: Some(0.05), max: Some(1.0) }, Some(serde_json::json!(0.75)), "support rays start this fraction of the object's height above its bottom; surfaces higher up are not under it")
                .param("rounds", ParamKind::Int { min: Some(0), max: Some(20) }, Some(serde_json::json!(4)), "rounds of separation, each followed by a contact pass for what moved")
                .param("max_separation", ParamKind::Float { min: Some(0.0), max: None }, Some(serde_json::json!(0.5)), "largest horizontal move separation gives an object, as a fraction of its smaller horizontal extent (at least 3 cm)")
                .param("tolerance", ParamKind::Float { min: Some(0.0), max: Some(0.05) }, Some(serde_json::json!(0.002)), "interpenetration below this is contact (metres)")
                .param("level_tilt_degrees", ParamKind::Float { min: Some(0.0), max: Some(30.0) }, Some(serde_json::json!(10.0)), "after gravity alignment an object is turned onto the convex-hull face it would settle on, when that face is within this angle of straight down (the asset's canonical axes are a few degrees off; 0: off)"),
        )
    }
}

impl Default for ApplyRules {
    fn default() -> Self {
        Self::new()
    }
}

/// World-space bounds of a posed mesh.
pub fn posed_bounds(mesh: &Mesh, pose: &Sim3) -> ([f64; 3], [f64; 3]) {
    let mut lo = [f64::MAX; 3];
    let mut hi = [f64::MIN; 3];
    for p in &mesh.positions {
        let q = pose.apply(&nalgebra::Point3::new(
            p[0] as f64,
            p[1] as f64,
            p[2] as f64,
        ));
        for k in 0..3 {
            lo[k] = lo[k].min(q[k]);
            hi[k] = hi[k].max(q[k]);
        }
    }
    (lo, hi)
}

/// The rotation with canonical up (+y) along `up` and canonical front (+z) along `front`
/// (made orthogonal to `up`).
fn upright(up: Vector3<f64>, front: Vector3<f64>) -> Option<UnitQuaternion<f64>> {
    let f = front - up * front.dot(&up);
    if f.norm() < 1e-6 {
        return None;
    }
    let f = f.normalize();
    let right = up.cross(&f);
    let m = Matrix3::from_columns(&[right, up, f]);
    Some(UnitQuaternion::from_rotation_matrix(
        &Rotation3::from_matrix_unchecked(m),
    ))
}

/// Rotates `pose` about the object's bbox centre so it is upright with the given front.
fn set_rotation(mesh: &Mesh, pose: &Sim3, rot: UnitQuaternion<f64>) -> Sim3 {
    let c = mesh.bbox_center();
    let before = pose.apply(&c);
    let mut p = Sim3::new(pose.scale, rot, Vector3::zeros());
    p.translation = before.coords - (p.scale * (rot * c.coords));
    p
}

/// Highest point of `sup` inside the xy footprint `(lo, hi)` (falls back to its top).
fn top_under(sup: &Object, lo: &[f64; 3], hi: &[f64; 3]) -> f64 {
    let mut best = f64::MIN;
    for p in &sup.mesh.positions {
        let q = sup.pose.apply(&nalgebra::Point3::new(
            p[0] as f64,
            p[1] as f64,
            p[2] as f64,
        ));
        if q.x >= lo[0] && q.x <= hi[0] && q.y >= lo[1] && q.y <= hi[1] {
            best = best.max(q.z);
        }
    }
    if best == f64::MIN {
        posed_bounds(&sup.mesh, &sup.pose).1[2]
    } else {
        best
    }
}

/// Resolves `supported_by` relations whose supporter the VLM named by a label no object has:
/// the supporter is the object right under this one (its xy footprint holds this object's
/// centre) whose top is nearest this object's bottom, within the object's height. When there
/// is none, the relation keeps the label it was given and is reported; `refine.apply_rules`
/// then infers the support from the geometry in the room frame ([`infer_supports`]: the highest
/// surface under the footprint at any depth, else the floor; left in mid-air, the object would
/// fall that far in any simulator anyway).
pub fn resolve_supporters(objects: &[Object], relations: &mut Relations) {
    for r in &mut relations.0 {
        if r.relation != RelationKind::SupportedBy
            || r.target_object.is_some()
            || matches!(r.target.as_str(), "floor" | "")
        {
            continue;
        }
        let Some(o) = objects.iter().find(|o| o.id == r.object) else {
            continue;
        };
        let (lo, hi) = posed_bounds(&o.mesh, &o.pose);
        let (cx, cy) = (0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]));
        let reach = (hi[2] - lo[2]).max(0.05);
        r.target_object = objects
            .iter()
            .filter(|s| s.id != o.id)
            .filter_map(|s| {
                let (slo, shi) = posed_bounds(&s.mesh, &s.pose);
                let under = cx >= slo[0] && cx <= shi[0] && cy >= slo[1] && cy <= shi[1];
                let gap = (top_under(s, &lo, &hi) - lo[2]).abs();
                (under && gap < reach).then_some((s.id, gap))
            })
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(id, _)| id);
        if r.target_object.is_none() {
            tracing::warn!(
                object = o.id,
                label = %o.label,
                "supporter `{}` is not a reconstructed object and none lies under this one; the \
                 relation is kept unresolved and the object is left where alignment placed it",
                r.target
            );
        }
    }
}

/// An object this close to a wall plane (metres) may hang on it.
pub const WALL_MOUNT_REACH: f64 = 0.08;

/// A wall item is at most this thick along the wall's normal (metres). Generated assets guess
/// the unseen back, so a painting comes out up to about 20 cm deep (measured on hard
/// synthetic scenes: 19 cm).
pub const MAX_WALL_ITEM_THICKNESS: f64 = 0.25;

/// Gives objects the VLM named no relation for (`none`, or no edge at all) a wall mount when
/// their geometry says they hang on a wall: thin along the nearest wall's normal (under
/// [`MAX_WALL_ITEM_THICKNESS`], and under a third of their larger face side), within
/// [`WALL_MOUNT_REACH`] of it (in front or through it), and their bottom well off the floor
/// (20 cm). `embedded_in` when the wall plane runs through their
/// middle third (a window, a door), else `attached_to`. Why: a painting the VLM said nothing
/// about has nothing under it, so the rules leave it in mid-air and the simulator, which sees
/// a free body, drops it (measured on a hard synthetic scene: a painting and a windowpane
/// with relation `none` fell 1–2.5 m in MuJoCo). Objects with a relation keep it: the VLM saw
/// the image, the geometry only the reconstruction.
pub fn infer_wall_mounts(objects: &[Object], relations: &mut Relations, walls: &[Plane]) {
    for o in objects {
        let known = relations
            .0
            .iter()
            .any(|r| r.object == o.id && r.relation != RelationKind::None);
        if known {
            continue;
        }
        let posed = Posed::new(&o.mesh, &o.pose);
        let Some((relation, back, thickness)) =
            against_wall(&posed, walls, MAX_WALL_ITEM_THICKNESS)
        else {
            continue;
        };
        let reason = format!(
            "no relation from the VLM; thin along the nearest wall ({thickness:.3} m) and \
             {back:.3} m from it, off the floor: {relation} the wall by geometry"
        );
        tracing::info!(object = o.id, label = %o.label, "{reason}");
        relations.0.retain(|r| r.object != o.id);
        relations.0.push(crate::data::Relation {
            object: o.id,
            relation,
            target_object: None,
            target: "wall".into(),
            reason,
        });
    }
}

/// The wall mount geometry suggests for `posed`: its bottom well off the floor (20 cm), thin
/// along the nearest wall's normal (under `max_thickness` and a third of its larger face
/// side) and within [`WALL_MOUNT_REACH`] of that wall from either side. `embedded_in` when the
/// wall plane runs through its middle third, else `attached_to`; with the distance of its
/// back from the wall and its thickness.
fn against_wall(
    posed: &Posed,
    walls: &[Plane],
    max_thickness: f64,
) -> Option<(RelationKind, f64, f64)> {
    let (lo, hi) = (posed.lo, posed.hi);
    if lo[2] < 0.2 {
        return None;
    }
    let height = hi[2] - lo[2];
    let (n, back, front) = walls
        .iter()
        .map(|w| {
            let n = Vector3::from(w.normal);
            let (mn, mx) = posed.extent_along(&n);
            (n, mn - w.offset, mx - w.offset)
        })
        .min_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))?;
    let thickness = front - back;
    let (a, b) = posed.extent_along(&Vector3::new(-n.y, n.x, 0.0));
    let face = height.max(b - a);
    // Alignment error pushes wall items through their wall as often as off it (measured:
    // a painting and a windowpane 15 cm behind theirs), so the object's slab along the
    // normal only has to come within reach of the wall plane, from either side.
    if thickness > max_thickness
        || thickness > face / 3.0
        || back > WALL_MOUNT_REACH
        || front < -WALL_MOUNT_REACH
    {
        return None;
    }
    // Where the wall plane (distance 0) falls across the object's thickness, 0 = its back.
    let through = -back / thickness.max(1e-6);
    let relation = if (1.0 / 3.0..=2.0 / 3.0).contains(&through) {
        RelationKind::EmbeddedIn
    } else {
        RelationKind::AttachedTo
    };
    Some((relation, back, thickness))
}

/// Gives every object that has no usable support a `supported_by` edge from geometry: the
/// highest surface under its footprint among the other objects' meshes (vertical rays from
/// its bottom, as [`super::contact::support_under`] casts them, at any depth below it), else
/// the floor. "No usable support" is: no relation (or `none`), a supporter the VLM named that
/// no object is and that [`resolve_supporters`] found none for, a supporter that is itself, or
/// a named supporter with no surface under the object's footprint nor under its box (a leaning
/// object's lowest vertices can hang past the edge of what it stands on; see [`box_over`]). Wall mounts (with walls to
/// mount on) and supports that are there keep their edge: the VLM saw the image.
///
/// Why: the rules used to leave such an object where alignment put it, and the simulator,
/// which sees a free body, drops it (measured on a hard synthetic scene: a book with no
/// relation and nothing within reach under it left floating 68 cm, which the settle test
/// threw that far). A supporter is never one that rests, by the edges so far, on the object
/// itself (no cycles), nor an object of the same concept beside it (two lamps side by side
/// are not a stack; see `beside`). The edge carries a `reason` so `scene.json` says why.
pub fn infer_supports(
    objects: &[Object],
    relations: &mut Relations,
    walls: &[Plane],
    settings: &Settings,
) {
    let index: HashMap<usize, usize> = objects.iter().enumerate().map(|(i, o)| (o.id, i)).collect();
    let posed: Vec<Posed> = objects
        .iter()
        .map(|o| Posed::new(&o.mesh, &o.pose))
        .collect();
    // Whether `j` rests, through the edges so far, on `i`.
    let rests_on_edges = |relations: &Relations, mut j: usize, i: usize| {
        for _ in 0..objects.len().min(16) {
            let next = relations
                .0
                .iter()
                .find(|r| r.object == objects[j].id && r.relation == RelationKind::SupportedBy)
                .and_then(|r| r.target_object)
                .and_then(|t| index.get(&t).copied());
            match next {
                Some(s) if s == i => return true,
                Some(s) => j = s,
                None => return false,
            }
        }
        false
    };
    for i in 0..objects.len() {
        let o = &objects[i];
        let me = &posed[i];
        let reach = (settings.reach * me.height().max(0.01)).max(0.01);
        let why = match relations.0.iter().find(|r| r.object == o.id) {
            None => "no relation from the VLM".to_string(),
            Some(r) => match r.relation {
                RelationKind::None => "no relation from the VLM".to_string(),
                k if k.is_wall_mount() && !walls.is_empty() => continue,
                k if k.is_wall_mount() => format!("{k} a wall, but no wall was found"),
                _ => match r.target_object.and_then(|t| index.get(&t).copied()) {
                    None if matches!(r.target.as_str(), "floor" | "") => continue,
                    None => format!(
                        "supporter `{}` is not a reconstructed object and none lies right under it",
                        r.target
                    ),
                    Some(s) if s == i => "named itself as its supporter".to_string(),
                    Some(s) => {
                        if support_under(me, &[&posed[s]], reach, f64::INFINITY).is_some()
                            || box_over(me, &posed[s], me.lo[2] + reach) > 0
                        {
                            continue;
                        }
                        format!(
                            "the named supporter {} ({}) has no surface under its footprint",
                            objects[s].id, objects[s].label
                        )
                    }
                },
            },
        };
        let cands: Vec<usize> = (0..objects.len())
            .filter(|&j| {
                j != i
                    && !rests_on_edges(relations, j, i)
                    && !beside(&o.label, me, &objects[j].label, &posed[j])
            })
            .collect();
        let refs: Vec<&Posed> = cands.iter().map(|&j| &posed[j]).collect();
        let found = support_under(me, &refs, reach, f64::INFINITY);
        // Nothing under it, but flat against a wall and off the floor (a painting whose
        // generated back is deeper than a wall item's, 30 cm on a hard synthetic scene): the
        // wall holds it where it is, rather than the floor far below.
        let on_wall = found
            .is_none()
            .then(|| against_wall(me, walls, f64::INFINITY))
            .flatten();
        let edge = match (found, on_wall) {
            (Some(b), _) => {
                let s = &objects[cands[b.candidate]];
                crate::data::Relation {
                    object: o.id,
                    relation: RelationKind::SupportedBy,
                    target_object: Some(s.id),
                    target: s.label.clone(),
                    reason: format!(
                        "{why}; rests on the highest surface under its footprint, {} ({}) at \
                         z = {:.3} ({:.3} m below its bottom)",
                        s.id,
                        s.label,
                        b.z,
                        me.lo[2] - b.z
                    ),
                }
            }
            (None, Some((relation, back, thickness))) => crate::data::Relation {
                object: o.id,
                relation,
                target_object: None,
                target: "wall".into(),
                reason: format!(
                    "{why}; no object's surface under its footprint, off the floor and flat \
                     against the nearest wall ({thickness:.3} m thick, {back:.3} m from it): \
                     {relation} the wall by geometry"
                ),
            },
            (None, None) => crate::data::Relation {
                object: o.id,
                relation: RelationKind::SupportedBy,
                target_object: None,
                target: "floor".into(),
                reason: format!(
                    "{why}; no object's surface under its footprint: rests on the floor \
                     (its bottom was {:.3} m above it)",
                    me.lo[2]
                ),
            },
        };
        tracing::info!(object = o.id, label = %o.label, "{}", edge.reason);
        relations.0.retain(|r| r.object != o.id);
        relations.0.push(edge);
    }
}

/// Settings of the rule refiner (the node's params).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Settings {
    /// Separate interpenetrating objects.
    pub separate: bool,
    /// Gravity-align canonical up (`false`: scene-graph-only placement keeps rotations).
    pub align_axes: bool,
    /// Rays for the support surface start this fraction of the object's height above its
    /// bottom: surfaces higher up are over the object, not under it.
    pub reach: f64,
    /// Rounds of separation (each followed by a new contact pass for what moved).
    pub rounds: usize,
    /// Largest horizontal move separation may give an object, as a fraction of its smaller
    /// horizontal extent (at least [`MIN_SEPARATION_CAP`]).
    pub max_separation: f64,
    /// Interpenetration below this is contact (metres).
    pub tolerance: f64,
    /// An upright object is turned onto its base (the convex hull face it would settle on)
    /// when that face is within this angle of straight down (radians; 0 turns this off).
    pub level_tilt: f64,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            separate: true,
            align_axes: true,
            reach: 0.75,
            rounds: 4,
            max_separation: 0.5,
            tolerance: 0.002,
            level_tilt: 10f64.to_radians(),
        }
    }
}

/// An object sunk into its named supporter rests on the supporter's surface within this much
/// (metres) of the supporter's highest point: its top (see `rest`).
pub const SUNK_TOP: f64 = 0.05;

/// Separation may always move an object this far (metres), whatever its size.
pub const MIN_SEPARATION_CAP: f64 = 0.03;

/// An object is pushed out of a wall by up to this much (metres) even when its cap is smaller.
pub const WALL_CAP: f64 = 0.1;

/// What holds an object, from its relation.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Held {
    /// Rests on the floor.
    Floor,
    /// Rests on a reconstructed object (its index).
    On(usize),
    /// Rests on something the VLM named that no object is.
    Unresolved,
    /// On or in a wall: does not move in separation.
    Wall,
    /// No relation.
    Free,
}

/// Applies the rules (module docs) to `objects` in place, in the room frame; `relations` name supporters and walls by id.
pub fn refine(objects: &mut [Object], relations: &Relations, walls: &[Plane], settings: &Settings) {
    let rel: HashMap<usize, &crate::data::Relation> =
        relations.0.iter().map(|r| (r.object, r)).collect();
    let index: HashMap<usize, usize> = objects.iter().enumerate().map(|(i, o)| (o.id, i)).collect();
    let held: Vec<Held> = objects
        .iter()
        .enumerate()
        .map(|(i, o)| match rel.get(&o.id) {
            Some(r) if r.relation == RelationKind::SupportedBy => {
                match r.target_object.and_then(|t| index.get(&t)) {
                    Some(&s) if s != i => Held::On(s),
                    Some(_) => Held::Free,
                    None if matches!(r.target.as_str(), "floor" | "") => Held::Floor,
                    None => Held::Unresolved,
                }
            }
            Some(r)
                if matches!(
                    r.relation,
                    RelationKind::AttachedTo | RelationKind::EmbeddedIn
                ) && !walls.is_empty() =>
            {
                Held::Wall
            }
            _ => Held::Free,
        })
        .collect();
    // Supporters first: depth in the support graph (cycles cut at 8 levels).
    let depth = |mut i: usize| {
        let mut d = 0;
        while let Held::On(s) = held[i] {
            d += 1;
            i = s;
            if d > 8 {
                break;
            }
        }
        d
    };
    let mut order: Vec<usize> = (0..objects.len()).collect();
    order.sort_by_key(|&i| (depth(i), objects[i].id));
    let no_relation = crate::data::Relation {
        object: usize::MAX,
        relation: RelationKind::None,
        target_object: None,
        target: String::new(),
        reason: String::new(),
    };
    for &i in &order {
        let r = rel.get(&objects[i].id).copied().unwrap_or(&no_relation);
        let o = objects[i].clone();
        let front = o.pose.rotation * Vector3::z();
        match r.relation {
            RelationKind::SupportedBy | RelationKind::None => {
                let rot = if settings.align_axes {
                    upright(Vector3::z(), front)
                        .or_else(|| upright(Vector3::z(), o.pose.rotation * Vector3::y()))
                } else {
                    Some(o.pose.rotation)
                };
                let Some(rot) = rot else { continue };
                let mut pose = set_rotation(&o.mesh, &o.pose, rot);
                if settings.align_axes && settings.level_tilt > 0.0 {
                    let posed = Posed::new(&o.mesh, &pose);
                    let c = pose.apply(&o.mesh.bbox_center());
                    if let Some(q) = level_base(&posed.vertices, &c, settings.level_tilt) {
                        pose = set_rotation(&o.mesh, &pose, q * rot);
                    }
                }
                objects[i].pose = pose;
                // An object without a relation rests on what is under it, if anything is.
                if !contact(objects, &held, i, settings) && held[i] == Held::Free {
                    objects[i].pose = o.pose;
                }
            }
            RelationKind::AttachedTo | RelationKind::EmbeddedIn if !walls.is_empty() => {
                let c = crate::refine::infer_relations::centre(&o.mesh, &o.pose);
                let wall = walls
                    .iter()
                    .min_by(|a, b| {
                        let da = (Vector3::from(a.normal).dot(&c.coords) - a.offset).abs();
                        let db = (Vector3::from(b.normal).dot(&c.coords) - b.offset).abs();
                        da.total_cmp(&db)
                    })
                    .expect("walls is not empty");
                let n = Vector3::from(wall.normal);
                let rot = if settings.align_axes {
                    upright(Vector3::z(), n)
                } else {
                    Some(o.pose.rotation)
                };
                let Some(rot) = rot else { continue };
                let mut pose = set_rotation(&o.mesh, &o.pose, rot);
                let (mn, mx) = Posed::new(&o.mesh, &pose).extent_along(&n);
                let target = if r.relation == RelationKind::AttachedTo {
                    wall.offset - mn
                } else {
                    wall.offset - (mn + mx) / 2.0
                };
                pose.translation += n * target;
                objects[i].pose = pose;
            }
            _ => {}
        }
    }
    if settings.separate {
        separate(objects, &held, &order, walls, settings);
    }
}

/// Whether `i` rests, directly or through others, on `ancestor`.
fn rests_on(held: &[Held], mut i: usize, ancestor: usize) -> bool {
    for _ in 0..9 {
        match held[i] {
            Held::On(s) if s == ancestor => return true,
            Held::On(s) => i = s,
            _ => return false,
        }
    }
    false
}

/// Moves object `i` vertically so its bottom rests on the surface under its footprint: the
/// named supporter's mesh where it is under the object, else the highest surface of any other
/// object under it (not one resting on this object) within the object's height below it, else
/// the floor when the object is that close to it; a named supporter with no surface under the
/// footprint at all keeps the old rule (its highest point there, or its top). An object on an
/// unresolved supporter with nothing under it stays where alignment put it.
///
/// An object resting on another whose centre is not over the footprint points that touch that
/// surface (hanging over a table's edge: it would tip) is moved horizontally, within its cap,
/// until it is (`shift_over`), with what rests on it, and rests again.
fn contact(objects: &mut [Object], held: &[Held], i: usize, settings: &Settings) -> bool {
    let Some(shift) = rest(objects, held, i, settings) else {
        return false;
    };
    let Some(shift) = shift else { return true };
    let cap = separation_cap(&objects[i], settings);
    let len = (shift[0] * shift[0] + shift[1] * shift[1]).sqrt();
    if len < 1e-6 {
        return true;
    }
    let k = (cap / len).min(1.0);
    let v = Vector3::new(shift[0] * k, shift[1] * k, 0.0);
    for m in (0..objects.len()).filter(|&m| m == i || rests_on(held, m, i)) {
        objects[m].pose.translation += v;
    }
    rest(objects, held, i, settings);
    true
}

/// Whether `b` stands beside `a` rather than under it: an object of the same concept whose
/// bottom is about where `a`'s is (within half the lower of their heights). Such a pair is
/// two of a kind side by side on one surface, or one object reconstructed twice; resting one
/// on the other's top would stack them (measured on a hard synthetic scene: three copies of
/// one table lamp stacked into a 3.3 m tower, each on the one before, which the settle test
/// then threw 2.2 m). Separation, not stacking, is the rule for them. A pile (a book on a book)
/// starts a whole book higher, so it still stacks.
fn beside(a_label: &str, a: &Posed, b_label: &str, b: &Posed) -> bool {
    let h = a.height().min(b.height());
    (b.lo[2] - a.lo[2]).abs() < 0.5 * h
        && crate::discovery::registry::same_concept(a_label, b_label)
}

/// The horizontal move separation (and balancing) may give an object at most.
fn separation_cap(o: &Object, settings: &Settings) -> f64 {
    let (lo, hi) = posed_bounds(&o.mesh, &o.pose);
    (settings.max_separation * (hi[0] - lo[0]).min(hi[1] - lo[1])).max(MIN_SEPARATION_CAP)
}

/// The vertical part of [`contact`]: `None` when nothing holds the object (it is not moved),
/// else the horizontal move that would put the object's centre over what it touches, when it
/// rests on an object's surface.
fn rest(
    objects: &mut [Object],
    held: &[Held],
    i: usize,
    settings: &Settings,
) -> Option<Option<[f64; 2]>> {
    let me = Posed::new(&objects[i].mesh, &objects[i].pose);
    let h = me.height().max(0.01);
    // No absolute minimum: a reach above a sibling's top stacks side-by-side siblings that
    // interpenetrate (measured; see the unit test with two sunk cups).
    let reach = (settings.reach * h).max(0.01);
    let near = h.max(0.15);
    let others = || -> Vec<(usize, Posed)> {
        (0..objects.len())
            .filter(|&j| j != i && !rests_on(held, j, i))
            .map(|j| (j, Posed::new(&objects[j].mesh, &objects[j].pose)))
            .filter(|(j, p)| {
                p.hi[0] >= me.lo[0]
                    && p.lo[0] <= me.hi[0]
                    && p.hi[1] >= me.lo[1]
                    && p.lo[1] <= me.hi[1]
                    && !beside(&objects[i].label, &me, &objects[*j].label, p)
            })
            .collect()
    };
    let cand = if held[i] == Held::Floor || held[i] == Held::Wall {
        Vec::new()
    } else {
        others()
    };
    let under_others = || {
        let refs: Vec<&Posed> = cand.iter().map(|(_, p)| p).collect();
        support_under(&me, &refs, reach, near).map(|b| (cand[b.candidate].1.clone(), b))
    };
    // Resting on a surface of `on` that is inside its closed solid (a ray cast down from inside
    // meets the solid's own bottom), the object rests on the way out instead (`inside_exit`).
    let out_of = |on: &Posed, b: super::contact::Support| match inside_exit(&me, on, b.z) {
        Some((z, touching)) => (Some(z), Some(touching)),
        None => (Some(b.z), Some(b.touching)),
    };
    let (top, touching) = match held[i] {
        Held::Floor => (Some(0.0), None),
        Held::On(s) => {
            // The named supporter at any depth, and what else lies between it and the object
            // (a tray on the table): the highest surface under the footprint.
            let sup = Posed::new(&objects[s].mesh, &objects[s].pose);
            // Sunk into the named supporter's top by more than `reach` (alignment put a box's
            // bottom 15 cm into a desk: measured on a development hard scene), the rays from
            // `reach` start under that top and meet whatever lies inside the supporter (a
            // generated desk has no underside, so its feet at the floor); the object rests on
            // the top it is sunk into instead. Only a surface near the supporter's highest
            // point counts, so a book on a shelf's middle board is not lifted onto the board
            // over its head.
            let sunk = support_under(&me, &[&sup], h + TOUCH, f64::INFINITY)
                .filter(|b| b.z > me.lo[2] + reach && b.z >= sup.hi[2] - SUNK_TOP);
            let named = sunk
                .or_else(|| support_under(&me, &[&sup], reach, f64::INFINITY))
                .map(|b| (sup, b));
            let best = match (named, under_others()) {
                (Some(a), Some(b)) => Some(if b.1.z > a.1.z { b } else { a }),
                (a, b) => a.or(b),
            };
            match best {
                Some((on, b)) => out_of(&on, b),
                None if me.lo[2] <= near => (Some(0.0), None),
                None => (Some(top_under(&objects[s], &me.lo, &me.hi)), None),
            }
        }
        Held::Unresolved | Held::Free => match under_others() {
            Some((on, b)) => out_of(&on, b),
            None => ((me.lo[2] <= reach).then_some(0.0), None),
        },
        Held::Wall => (None, None),
    };
    let top = top?;
    objects[i].pose.translation.z += top - me.lo[2];
    let Some(touching) = touching else {
        return Some(None);
    };
    let hull = convex_hull_2d(&touching);
    let c = [0.5 * (me.lo[0] + me.hi[0]), 0.5 * (me.lo[1] + me.hi[1])];
    let margin = (0.1 * (me.hi[0] - me.lo[0]).min(me.hi[1] - me.lo[1])).min(0.02);
    Some(Some(shift_over(c, &hull, margin)))
}

/// Rounds of pairwise separation: every pair that interpenetrates deeper than the tolerance
/// (mesh samples, not boxes) is pushed apart horizontally by the estimated separating
/// translation, shared in inverse proportion to each object's weight (box volume times its
/// alignment IoU, so the smaller, less confident object moves more; wall items do not move),
/// each object carrying what rests on it along. Pairs of an object and its own supporter are
/// left to contact. A move is capped so no object drifts further than its cap from where the
/// rules put it. After each round what moved gets a new contact pass.
fn separate(
    objects: &mut [Object],
    held: &[Held],
    order: &[usize],
    walls: &[Plane],
    settings: &Settings,
) {
    let n = objects.len();
    let start: Vec<Vector3<f64>> = objects.iter().map(|o| o.pose.translation).collect();
    let weight: Vec<f64> = objects
        .iter()
        .map(|o| {
            let (lo, hi) = posed_bounds(&o.mesh, &o.pose);
            let vol = (0..3).map(|k| (hi[k] - lo[k]).max(0.01)).product::<f64>();
            let conf = o.iou_history.iter().copied().fold(f64::NAN, f64::max);
            vol * if conf.is_finite() {
                conf.clamp(0.05, 1.0)
            } else {
                0.5
            }
        })
        .collect();
    let cap: Vec<f64> = objects
        .iter()
        .map(|o| separation_cap(o, settings))
        .collect();
    let movable = |i: usize| held[i] != Held::Wall;
    for _ in 0..settings.rounds {
        let mut posed: Vec<Posed> = objects
            .iter()
            .map(|o| Posed::new(&o.mesh, &o.pose))
            .collect();
        let mut samples: Vec<Samples> = posed.iter().map(Samples::new).collect();
        let mut moved = vec![false; n];
        // Out of the walls first (along the wall's normal), what rests on it along.
        for a in (0..n).filter(|&a| movable(a)) {
            for w in walls {
                let nrm = Vector3::from(w.normal);
                let (lowest, _) = posed[a].extent_along(&nrm);
                let pen = w.offset - lowest;
                if pen <= settings.tolerance {
                    continue;
                }
                let v = nrm * (pen + settings.tolerance).min(cap[a].max(WALL_CAP));
                for m in (0..n).filter(|&m| m == a || rests_on(held, m, a)) {
                    objects[m].pose.translation += v;
                    posed[m] = Posed::new(&objects[m].mesh, &objects[m].pose);
                    samples[m] = Samples::new(&posed[m]);
                    moved[m] = true;
                }
            }
        }
        for a in 0..n {
            for b in a + 1..n {
                if !(movable(a) || movable(b))
                    || rests_on(held, a, b)
                    || rests_on(held, b, a)
                    || !(0..3).all(|k| {
                        posed[a].hi[k].min(posed[b].hi[k]) - posed[a].lo[k].max(posed[b].lo[k])
                            > settings.tolerance
                    })
                {
                    continue;
                }
                let Some(t) = horizontal_separation(
                    &samples[a],
                    (&posed[a].lo, &posed[a].hi),
                    &samples[b],
                    (&posed[b].lo, &posed[b].hi),
                    settings.tolerance,
                ) else {
                    continue;
                };
                let t = t + t.normalize() * settings.tolerance;
                let share_a = match (movable(a), movable(b)) {
                    (true, false) => 1.0,
                    (false, true) => 0.0,
                    _ => weight[b] / (weight[a] + weight[b]),
                };
                for (k, v) in [(a, t * share_a), (b, -t * (1.0 - share_a))] {
                    if v.norm() < 1e-9 {
                        continue;
                    }
                    // Capped by how far separation has already moved it.
                    let so_far = objects[k].pose.translation - start[k];
                    let next = so_far + v;
                    let horiz = Vector3::new(next.x, next.y, 0.0);
                    let v = if horiz.norm() > cap[k] {
                        horiz * (cap[k] / horiz.norm()) - Vector3::new(so_far.x, so_far.y, 0.0)
                    } else {
                        v
                    };
                    if v.norm() < 1e-9 {
                        continue;
                    }
                    // The object and everything resting on it.
                    for m in (0..n).filter(|&m| m == k || rests_on(held, m, k)) {
                        objects[m].pose.translation += v;
                        posed[m] = Posed::new(&objects[m].mesh, &objects[m].pose);
                        samples[m] = Samples::new(&posed[m]);
                        moved[m] = true;
                    }
                }
            }
        }
        if !moved.iter().any(|m| *m) {
            break;
        }
        for &i in order.iter().filter(|&&i| moved[i]) {
            contact(objects, held, i, settings);
        }
    }
}

impl Node for ApplyRules {
    fn manifest(&self) -> &NodeManifest {
        &self.0
    }

    fn run(&self, ctx: &NodeContext<'_>, inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        let settings = Settings {
            separate: ctx.params.bool("separate")?,
            align_axes: true,
            reach: ctx.params.f64("reach")?,
            rounds: ctx.params.usize("rounds")?,
            max_separation: ctx.params.f64("max_separation")?,
            tolerance: ctx.params.f64("tolerance")?,
            level_tilt: ctx.params.f64("level_tilt_degrees")?.to_radians(),
        };
        let scene = refine_scene(input(inputs, "scene")?, &settings);
        crate::record::emit(ctx, || crate::record::Artefact::Scene(&scene));
        Ok(NodeOutputs::new().with("scene", scene.to_value()))
    }
}

/// `scene` with the rules applied to its objects (`align_axes: false` is scene-graph-only
/// placement), labelled with the refinement it got.
pub(super) fn refine_scene(mut scene: Scene, settings: &Settings) -> Scene {
    let mut relations = Relations(std::mem::take(&mut scene.relations));
    infer_wall_mounts(&scene.objects, &mut relations, &scene.walls);
    infer_supports(&scene.objects, &mut relations, &scene.walls, settings);
    refine(&mut scene.objects, &relations, &scene.walls, settings);
    scene.relations = relations.0;
    scene.refinement = if settings.align_axes {
        "rules".into()
    } else {
        "scene_graph_only".into()
    };
    scene
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::Relation;
    use crate::refine::contact::test_meshes::{cuboid, merge};

    fn cube(size: f32) -> Mesh {
        // Canonical frame: y up, origin at the bottom centre.
        let h = size / 2.0;
        cuboid([-h, 0.0, -h], [h, size, h])
    }

    fn object(id: usize, mesh: Mesh, pose: Sim3) -> Object {
        Object {
            id,
            label: format!("o{id}"),
            mesh,
            pose,
            initial_pose: pose,
            view_frame: 0,
            iou_history: vec![],
            alignment: "none".into(),
        }
    }

    fn settings(separate: bool, align_axes: bool) -> Settings {
        Settings {
            separate,
            align_axes,
            ..Settings::default()
        }
    }

    fn y_up_to_z_up() -> UnitQuaternion<f64> {
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2)
    }

    fn rel(object: usize, relation: &str, target_object: Option<usize>, target: &str) -> Relation {
        Relation {
            object,
            relation: relation.parse().expect("a canonical relation name"),
            target_object,
            target: target.into(),
            reason: String::new(),
        }
    }

    #[test]
    fn unresolved_supporters_are_found_under_the_object_or_kept_unresolved() {
        let at = |x: f64, z: f64| Sim3::new(1.0, y_up_to_z_up(), Vector3::new(x, 0.0, z));
        let table = object(1, cube(1.0), at(0.0, 0.0));
        let (_, thi) = posed_bounds(&table.mesh, &table.pose);
        // A book 2 cm above the table top, and one in mid-air away from everything.
        let book = object(2, cube(0.1), at(0.1, thi[2] + 0.07));
        let stray = object(3, cube(0.1), at(5.0, 0.5));
        let objs = vec![table, book, stray];
        let mut relations = Relations(vec![
            rel(1, "supported_by", None, "floor"),
            rel(2, "supported_by", None, "coffee table"),
            rel(3, "supported_by", None, "shelf"),
        ]);
        resolve_supporters(&objs, &mut relations);
        assert_eq!(relations.0[0].target_object, None);
        assert_eq!(relations.0[0].target, "floor");
        assert_eq!(
            relations.0[1].target_object,
            Some(1),
            "{:?}",
            relations.0[1]
        );
        assert_eq!(relations.0[1].target, "coffee table");
        assert_eq!(relations.0[2].target_object, None);
        assert_eq!(
            relations.0[2].target, "shelf",
            "not silently turned into floor"
        );
        // `refine` alone leaves the stray at its height; `infer_supports` (run before it by the
        // node) gives it the floor, with the reason (see the test below).
        let mut moved = objs.clone();
        refine(&mut moved, &relations, &[], &settings(false, true));
        assert_eq!(moved[2].pose.translation.z, objs[2].pose.translation.z);
    }

    #[test]
    fn objects_with_no_usable_support_rest_on_the_surface_under_them_or_the_floor() {
        let at = |x: f64, z: f64| Sim3::new(1.0, y_up_to_z_up(), Vector3::new(x, 0.0, z));
        // A 1 m table on the floor and a 0.4 m stool at x = 3. A book with no relation 60 cm
        // over the table top (far beyond the reach of the old rules); a box with no relation
        // 1 m up over nothing; a cup whose supporter, the table, is not under it (it is over
        // the stool); a vase on a "shelf" no object is, over nothing.
        let book = || cuboid([-0.1, 0.0, -0.15], [0.1, 0.03, 0.15]);
        let mut objs = vec![
            object(1, cube(1.0), at(0.0, 0.0)),
            object(2, book(), at(0.1, 1.6)),
            object(3, cube(0.2), at(-3.0, 1.0)),
            object(4, cube(0.1), at(3.05, 0.9)),
            object(5, cube(0.2), at(6.0, 0.7)),
            object(6, cube(0.4), at(3.0, 0.0)),
        ];
        let mut relations = Relations(vec![
            rel(1, "supported_by", None, "floor"),
            rel(2, "none", None, ""),
            rel(4, "supported_by", Some(1), "table"),
            rel(5, "supported_by", None, "shelf"),
            rel(6, "supported_by", None, "floor"),
        ]);
        infer_supports(&objs, &mut relations, &[], &Settings::default());
        let edge = |id: usize| relations.0.iter().find(|r| r.object == id).unwrap().clone();
        assert_eq!(edge(2).target_object, Some(1), "{:?}", edge(2));
        assert_eq!(edge(3).target, "floor", "{:?}", edge(3));
        assert_eq!(edge(4).target_object, Some(6), "{:?}", edge(4));
        assert_eq!(edge(5).target, "floor", "{:?}", edge(5));
        for id in [2, 3, 4, 5] {
            assert_eq!(edge(id).relation, RelationKind::SupportedBy);
            assert!(!edge(id).reason.is_empty(), "{id} has no reason");
        }
        assert!(edge(5).reason.contains("shelf"), "{}", edge(5).reason);
        for id in [1, 6] {
            assert!(
                edge(id).reason.is_empty(),
                "the VLM's own edge of {id} is kept"
            );
        }
        refine(&mut objs, &relations, &[], &settings(true, true));
        let bottom = |id: usize| {
            let o = objs.iter().find(|o| o.id == id).unwrap();
            posed_bounds(&o.mesh, &o.pose).0[2]
        };
        assert!(
            (bottom(2) - 1.0).abs() < 1e-6,
            "the book rests at {}",
            bottom(2)
        );
        assert!(bottom(3).abs() < 1e-6, "the box rests at {}", bottom(3));
        assert!(
            (bottom(4) - 0.4).abs() < 1e-6,
            "the cup rests at {}",
            bottom(4)
        );
        assert!(bottom(5).abs() < 1e-6, "the vase rests at {}", bottom(5));
    }

    #[test]
    fn a_leaning_object_over_its_named_supporter_keeps_the_edge() {
        // A 1 m table (top at z = 1, edge at y = 0.5) and a 40 cm bottle the VLM put on it,
        // 3 cm from the edge and leaning 23° out over it: its lowest rim is past the edge (no
        // surface under its footprint), its bottom over the table.
        let table = object(
            1,
            cube(1.0),
            Sim3::new(1.0, y_up_to_z_up(), Vector3::zeros()),
        );
        let lean = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -0.4) * y_up_to_z_up();
        let bottle = object(
            2,
            cuboid([-0.05, 0.0, -0.05], [0.05, 0.4, 0.05]),
            Sim3::new(1.0, lean, Vector3::new(0.0, 0.47, 1.0)),
        );
        let mut objs = vec![table, bottle];
        let (me, sup) = (
            Posed::new(&objs[1].mesh, &objs[1].pose),
            Posed::new(&objs[0].mesh, &objs[0].pose),
        );
        let reach = Settings::default().reach * me.height();
        assert!(
            support_under(&me, &[&sup], reach, f64::INFINITY).is_none(),
            "the footprint is past the edge"
        );
        let mut relations = Relations(vec![
            rel(1, "supported_by", None, "floor"),
            rel(2, "supported_by", Some(1), "table"),
        ]);
        infer_supports(&objs, &mut relations, &[], &Settings::default());
        let edge = relations.0.iter().find(|r| r.object == 2).unwrap().clone();
        assert_eq!(edge.target_object, Some(1), "{edge:?}");
        assert!(edge.reason.is_empty(), "the VLM's edge is kept: {edge:?}");
        refine(&mut objs, &relations, &[], &settings(true, true));
        let (lo, hi) = posed_bounds(&objs[1].mesh, &objs[1].pose);
        assert!((lo[2] - 1.0).abs() < 1e-3, "the bottle rests at {}", lo[2]);
        assert!(
            0.5 * (lo[1] + hi[1]) < 0.5,
            "its centre is over the table: {lo:?} {hi:?}"
        );
    }

    #[test]
    fn an_object_sunk_into_its_named_supporters_top_rests_on_that_top() {
        // A generated desk: a top 0.70-0.75 m with no underside, and a foot plate on the
        // floor. A 20 cm box the VLM put on it was aligned 16 cm into the top (bottom at
        // 0.59 m) and 40% over the desk's edge: rays from `reach` above its bottom start under
        // the top and meet the plate, and with most of its footprint outside the desk it is
        // not inside the desk's solid either.
        let mut desk = cuboid([-0.6, 0.70, -0.4], [0.6, 0.75, 0.4]);
        desk.indices.drain(4..6); // the top's underside (canonical y-)
        let plate = cuboid([-0.6, 0.0, -0.4], [0.6, 0.02, 0.4]);
        let base = desk.positions.len() as u32;
        desk.positions.extend(plate.positions);
        desk.indices
            .extend(plate.indices.iter().map(|t| t.map(|i| i + base)));
        let mut objs = vec![
            object(1, desk, Sim3::new(1.0, y_up_to_z_up(), Vector3::zeros())),
            object(
                2,
                cuboid([-0.1, 0.0, -0.1], [0.1, 0.2, 0.1]),
                Sim3::new(1.0, y_up_to_z_up(), Vector3::new(0.62, 0.0, 0.59)),
            ),
        ];
        let relations = Relations(vec![
            rel(1, "supported_by", None, "floor"),
            rel(2, "supported_by", Some(1), "desk"),
        ]);
        refine(&mut objs, &relations, &[], &settings(true, true));
        let (lo, hi) = posed_bounds(&objs[1].mesh, &objs[1].pose);
        assert!((lo[2] - 0.75).abs() < 1e-3, "the box rests at {}", lo[2]);
        assert!(
            0.5 * (lo[0] + hi[0]) < 0.6,
            "centre over the desk: {lo:?} {hi:?}"
        );
    }

    #[test]
    fn a_deep_painting_with_nothing_under_it_hangs_on_its_wall_not_on_the_floor() {
        // Wall x = -2 (inward normal +x); a painting 1 m wide whose generated back makes it
        // 30 cm deep (beyond a wall item's 25 cm), 1.3 m up, no relation, nothing under it.
        let walls = [Plane {
            normal: [1.0, 0.0, 0.0],
            offset: -2.0,
        }];
        let facing_x =
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2)
                * y_up_to_z_up();
        let painting = cuboid([-0.5, 0.0, 0.0], [0.5, 0.6, 0.3]);
        let objs = vec![object(
            1,
            painting,
            Sim3::new(1.0, facing_x, Vector3::new(-1.98, 0.0, 1.3)),
        )];
        let mut relations = Relations(vec![rel(1, "none", None, "")]);
        infer_wall_mounts(&objs, &mut relations, &walls);
        assert_eq!(relations.0[0].relation, RelationKind::None, "too deep");
        infer_supports(&objs, &mut relations, &walls, &Settings::default());
        assert_eq!(relations.0[0].relation, RelationKind::AttachedTo);
        assert!(
            relations.0[0].reason.contains("wall"),
            "{:?}",
            relations.0[0]
        );
    }

    #[test]
    fn an_object_inside_its_closed_supporter_rests_on_its_top_not_its_bottom() {
        let at = |x: f64, z: f64| Sim3::new(1.0, y_up_to_z_up(), Vector3::new(x, 0.0, z));
        // A closed 1 m cabinet; a book the alignment put 5 cm above its bottom, inside it (a
        // ray down from the book meets the cabinet's bottom face, from inside); a book on a
        // shelf's middle board, sunk 1 cm into it, still rests on that board.
        let book = || cuboid([-0.1, 0.0, -0.15], [0.1, 0.03, 0.15]);
        let mut objs = vec![
            object(1, cube(1.0), at(0.0, 0.0)),
            object(2, book(), at(0.1, 0.05)),
            object(3, shelf(), at(3.0, 0.0)),
            object(4, book(), at(3.1, 0.41)),
        ];
        let relations = Relations(vec![
            rel(1, "supported_by", None, "floor"),
            rel(2, "supported_by", Some(1), "cabinet"),
            rel(3, "supported_by", None, "floor"),
            rel(4, "supported_by", Some(3), "shelf"),
        ]);
        refine(&mut objs, &relations, &[], &settings(true, true));
        let (lo, _) = posed_bounds(&objs[1].mesh, &objs[1].pose);
        assert!((lo[2] - 1.0).abs() < 1e-6, "the book rests at {}", lo[2]);
        let (lo, _) = posed_bounds(&objs[3].mesh, &objs[3].pose);
        assert!(
            (lo[2] - 0.42).abs() < 1e-6,
            "the shelf's book rests at {}",
            lo[2]
        );
    }

    #[test]
    fn supported_objects_end_upright_in_contact_and_apart() {
        let tilt = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 0.08) * y_up_to_z_up();
        // A 1 m "table" floating 10 cm up and tilted; two 10 cm "cups" sunk into it and into
        // each other.
        let table = object(
            1,
            cube(1.0),
            Sim3::new(1.0, tilt, Vector3::new(0.0, 0.0, 0.1)),
        );
        let cup_a = object(
            2,
            cube(0.1),
            Sim3::new(1.0, y_up_to_z_up(), Vector3::new(0.0, 0.0, 0.95)),
        );
        let cup_b = object(
            3,
            cube(0.1),
            Sim3::new(1.0, y_up_to_z_up(), Vector3::new(0.05, 0.0, 0.93)),
        );
        let mut objs = vec![cup_a, table, cup_b];
        let relations = Relations(vec![
            rel(1, "supported_by", None, "floor"),
            rel(2, "supported_by", Some(1), "o1"),
            rel(3, "supported_by", Some(1), "o1"),
        ]);
        refine(&mut objs, &relations, &[], &settings(true, true));
        let table = objs.iter().find(|o| o.id == 1).unwrap();
        let (tlo, thi) = posed_bounds(&table.mesh, &table.pose);
        assert!(tlo[2].abs() < 1e-9, "table floats by {}", tlo[2]);
        let up = table.pose.rotation * Vector3::y();
        assert!(
            (up - Vector3::z()).norm() < 1e-9,
            "table is not upright: {up}"
        );
        for id in [2, 3] {
            let cup = objs.iter().find(|o| o.id == id).unwrap();
            let (lo, _) = posed_bounds(&cup.mesh, &cup.pose);
            assert!(
                (lo[2] - thi[2]).abs() < 1e-9,
                "cup {id} gap {}",
                lo[2] - thi[2]
            );
        }
        let (a0, a1) = posed_bounds(&objs[0].mesh, &objs[0].pose);
        let (b0, b1) = posed_bounds(&objs[2].mesh, &objs[2].pose);
        let overlap_x = a1[0].min(b1[0]) - a0[0].max(b0[0]);
        let overlap_y = a1[1].min(b1[1]) - a0[1].max(b0[1]);
        assert!(
            overlap_x <= 0.0 || overlap_y <= 0.0,
            "cups still interpenetrate ({overlap_x}, {overlap_y})"
        );
    }

    #[test]
    fn wall_items_snap_flush_or_centred() {
        // Wall x = -2 (inward normal +x): n·p >= -2 inside the room.
        let walls = [Plane {
            normal: [1.0, 0.0, 0.0],
            offset: -2.0,
        }];
        let skew = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.3) * y_up_to_z_up();
        let mut objs = vec![
            object(
                1,
                cube(0.5),
                Sim3::new(1.0, skew, Vector3::new(-1.7, 0.0, 1.0)),
            ),
            object(
                2,
                cube(0.4),
                Sim3::new(1.0, skew, Vector3::new(-1.9, 1.0, 1.0)),
            ),
        ];
        let relations = Relations(vec![
            rel(1, "attached_to", None, "wall"),
            rel(2, "embedded_in", None, "wall"),
        ]);
        refine(&mut objs, &relations, &walls, &settings(false, true));
        let (lo, _) = posed_bounds(&objs[0].mesh, &objs[0].pose);
        assert!(
            (lo[0] + 2.0).abs() < 1e-9,
            "attached item's back is {} from the wall",
            lo[0] + 2.0
        );
        let front = objs[0].pose.rotation * Vector3::z();
        assert!(
            (front - Vector3::x()).norm() < 1e-9,
            "front {front} is not the wall normal"
        );
        let (lo, hi) = posed_bounds(&objs[1].mesh, &objs[1].pose);
        assert!(
            ((lo[0] + hi[0]) / 2.0 + 2.0).abs() < 1e-9,
            "embedded item is not centred on the wall"
        );
    }

    #[test]
    fn scene_graph_only_keeps_rotations() {
        let tilt = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 0.08) * y_up_to_z_up();
        let mut objs = vec![object(
            1,
            cube(1.0),
            Sim3::new(1.0, tilt, Vector3::new(0.0, 0.0, 0.3)),
        )];
        refine(
            &mut objs,
            &Relations(vec![rel(1, "supported_by", None, "floor")]),
            &[],
            &settings(false, false),
        );
        assert!((objs[0].pose.rotation.angle_to(&tilt)).abs() < 1e-12);
        let (lo, _) = posed_bounds(&objs[0].mesh, &objs[0].pose);
        assert!(lo[2].abs() < 1e-9);
    }

    /// A shelf in canonical axes (y up): 1 m wide, 0.3 m deep, boards at 0, 0.4 and 0.8 m.
    fn shelf() -> Mesh {
        merge(&[
            cuboid([-0.5, 0.0, -0.15], [0.5, 0.02, 0.15]),
            cuboid([-0.5, 0.40, -0.15], [0.5, 0.42, 0.15]),
            cuboid([-0.5, 0.80, -0.15], [0.5, 0.82, 0.15]),
        ])
    }

    #[test]
    fn a_book_rests_on_the_board_under_it_not_on_the_shelf_top() {
        let at = |x: f64, z: f64| Sim3::new(1.0, y_up_to_z_up(), Vector3::new(x, 0.0, z));
        // A 25 cm book floating 3 cm over the middle board, another sunk 2 cm into it.
        let book = |h: f32| cuboid([-0.02, 0.0, -0.08], [0.02, h, 0.08]);
        let mut objs = vec![
            object(1, shelf(), at(0.0, 0.0)),
            object(2, book(0.25), at(0.1, 0.45)),
            object(3, book(0.25), at(-0.2, 0.40)),
        ];
        let relations = Relations(vec![
            rel(1, "supported_by", None, "floor"),
            rel(2, "supported_by", Some(1), "shelf"),
            rel(3, "supported_by", Some(1), "shelf"),
        ]);
        refine(&mut objs, &relations, &[], &settings(true, true));
        for o in &objs[1..] {
            let (lo, _) = posed_bounds(&o.mesh, &o.pose);
            assert!(
                (lo[2] - 0.42).abs() < 1e-6,
                "book {} rests at {}, not on the middle board",
                o.id,
                lo[2]
            );
        }
    }

    #[test]
    fn a_cup_on_a_tray_on_the_named_table_rests_on_the_tray() {
        let at = |x: f64, z: f64| Sim3::new(1.0, y_up_to_z_up(), Vector3::new(x, 0.0, z));
        let mut objs = vec![
            object(1, cube(0.7), at(0.0, 0.0)),
            object(2, cuboid([-0.2, 0.0, -0.2], [0.2, 0.03, 0.2]), at(0.0, 0.7)),
            object(3, cube(0.1), at(0.05, 0.69)),
        ];
        let relations = Relations(vec![
            rel(1, "supported_by", None, "floor"),
            rel(2, "supported_by", Some(1), "table"),
            rel(3, "supported_by", Some(1), "table"),
        ]);
        refine(&mut objs, &relations, &[], &settings(false, true));
        let (lo, _) = posed_bounds(&objs[2].mesh, &objs[2].pose);
        assert!((lo[2] - 0.73).abs() < 1e-6, "the cup rests at {}", lo[2]);
    }

    #[test]
    fn objects_without_a_relation_hang_on_the_wall_they_are_flat_against() {
        // Wall x = -2 (inward normal +x). A 4 cm thick painting 3 cm off the wall at 1.2 m; a
        // window straddling the wall; a box of the same size as the painting but 40 cm deep;
        // a thin board standing on the floor against the wall; and a painting the VLM called
        // supported_by the table, which keeps that relation.
        let walls = [Plane {
            normal: [1.0, 0.0, 0.0],
            offset: -2.0,
        }];
        // Canonical y up, z front: the thickness is along z, which y_up_to_z_up leaves along
        // -y; turn it so the thin side is along +x, the wall's normal.
        let facing_x =
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2)
                * y_up_to_z_up();
        let flat = |t: f32| cuboid([-0.3, 0.0, 0.0], [0.3, 0.5, t]);
        let at = |x: f64, z: f64| Sim3::new(1.0, facing_x, Vector3::new(x, 0.0, z));
        let mut objs = vec![
            object(1, flat(0.04), at(-1.97, 1.2)),
            object(2, flat(0.12), at(-2.06, 1.0)),
            object(3, flat(0.4), at(-1.97, 1.0)),
            object(4, flat(0.04), at(-1.97, 0.0)),
            object(5, flat(0.04), at(-1.97, 1.2)),
            // A 19 cm deep painting (a guessed back) pushed 15 cm through the wall.
            object(6, flat(0.19), at(-2.15, 1.3)),
        ];
        let (lo, hi) = posed_bounds(&objs[0].mesh, &objs[0].pose);
        assert!((hi[0] - lo[0] - 0.04).abs() < 1e-9 && (lo[0] + 1.97).abs() < 1e-9);
        let mut relations = Relations(vec![
            rel(1, "none", None, ""),
            rel(5, "supported_by", None, "table"),
        ]);
        infer_wall_mounts(&objs, &mut relations, &walls);
        let kind = |id: usize| {
            relations
                .0
                .iter()
                .find(|r| r.object == id)
                .map(|r| r.relation)
        };
        assert_eq!(kind(1), Some(RelationKind::AttachedTo));
        assert_eq!(kind(2), Some(RelationKind::EmbeddedIn));
        assert_eq!(kind(3), None, "a deep box is not a wall item");
        assert_eq!(kind(4), None, "what stands on the floor rests on it");
        assert_eq!(kind(5), Some(RelationKind::SupportedBy));
        assert_eq!(kind(6), Some(RelationKind::AttachedTo));
        // The rules then hang it flush.
        refine(&mut objs, &relations, &walls, &settings(false, true));
        let (lo, _) = posed_bounds(&objs[0].mesh, &objs[0].pose);
        assert!(
            (lo[0] + 2.0).abs() < 1e-9,
            "the painting's back is at {}",
            lo[0]
        );
    }

    #[test]
    fn two_of_a_kind_side_by_side_are_not_stacked_but_a_pile_is() {
        let at = |x: f64, z: f64| Sim3::new(1.0, y_up_to_z_up(), Vector3::new(x, 0.0, z));
        // A base and a shade: a lamp has surfaces inside its bbox that a ray from above meets.
        let lamp = || {
            merge(&[
                cuboid([-0.1, 0.0, -0.1], [0.1, 0.05, 0.1]),
                cuboid([-0.1, 0.3, -0.1], [0.1, 0.5, 0.1]),
            ])
        };
        let book = || cuboid([-0.1, 0.0, -0.15], [0.1, 0.03, 0.15]);
        let named = |mut o: Object, label: &str| {
            o.label = label.into();
            o
        };
        // One lamp reconstructed twice, the copies 5 cm apart and 2 cm apart in height, on a
        // table whose top is at 1 m; and two books, one lying 1 cm into the other.
        let mut objs = vec![
            object(1, cube(1.0), at(0.0, 0.0)),
            named(object(2, lamp(), at(-0.2, 1.01)), "table lamp"),
            named(object(3, lamp(), at(-0.15, 0.99)), "lamp"),
            named(object(4, book(), at(0.3, 1.0)), "book"),
            named(object(5, book(), at(0.3, 1.02)), "book"),
        ];
        let relations = Relations(vec![
            rel(1, "supported_by", None, "floor"),
            rel(2, "supported_by", Some(1), "table"),
            rel(3, "supported_by", Some(1), "table"),
            rel(4, "supported_by", Some(1), "table"),
            rel(5, "supported_by", None, "pile"),
        ]);
        refine(&mut objs, &relations, &[], &settings(false, true));
        let bottom = |id: usize| {
            let o = objs.iter().find(|o| o.id == id).unwrap();
            posed_bounds(&o.mesh, &o.pose).0[2]
        };
        for id in [2, 3, 4] {
            assert!(
                (bottom(id) - 1.0).abs() < 1e-6,
                "{id} rests at {}",
                bottom(id)
            );
        }
        assert!(
            (bottom(5) - 1.03).abs() < 1e-6,
            "the upper book rests at {}",
            bottom(5)
        );
    }

    #[test]
    fn a_cup_over_the_table_edge_comes_back_over_the_table() {
        let at = |x: f64, z: f64| Sim3::new(1.0, y_up_to_z_up(), Vector3::new(x, 0.0, z));
        // Table top x in [-0.5, 0.5]; the cup's centre 2 cm past its edge.
        let mut objs = vec![
            object(1, cube(1.0), at(0.0, 0.0)),
            object(2, cube(0.1), at(0.52, 1.0)),
        ];
        let relations = Relations(vec![
            rel(1, "supported_by", None, "floor"),
            rel(2, "supported_by", Some(1), "table"),
        ]);
        refine(&mut objs, &relations, &[], &settings(false, true));
        let (lo, hi) = posed_bounds(&objs[1].mesh, &objs[1].pose);
        let cx = 0.5 * (lo[0] + hi[0]);
        assert!(cx <= 0.5 - 0.009 && cx > 0.4, "centre at {cx}");
        assert!((lo[2] - 1.0).abs() < 1e-9, "rests at {}", lo[2]);
    }

    #[test]
    fn interpenetrating_floor_objects_separate_the_smaller_moving_more_within_a_cap() {
        let at = |x: f64| Sim3::new(1.0, y_up_to_z_up(), Vector3::new(x, 0.0, 0.0));
        // A 0.8 m cabinet and a 0.4 m box sunk 10 cm into its side.
        let mut objs = vec![object(1, cube(0.8), at(0.0)), object(2, cube(0.4), at(0.5))];
        let relations = Relations(vec![
            rel(1, "supported_by", None, "floor"),
            rel(2, "supported_by", None, "floor"),
        ]);
        let before: Vec<f64> = objs.iter().map(|o| o.pose.translation.x).collect();
        refine(&mut objs, &relations, &[], &settings(true, true));
        let (a0, a1) = posed_bounds(&objs[0].mesh, &objs[0].pose);
        let (b0, _) = posed_bounds(&objs[1].mesh, &objs[1].pose);
        assert!(b0[0] >= a1[0] - 0.002, "still {} m deep", a1[0] - b0[0]);
        let moved: Vec<f64> = objs
            .iter()
            .zip(&before)
            .map(|(o, b)| (o.pose.translation.x - b).abs())
            .collect();
        assert!(moved[1] > 4.0 * moved[0], "moves {moved:?}");
        assert!(a0[2].abs() < 1e-9 && b0[2].abs() < 1e-9, "left the floor");
        // A duplicate on top of it (same place) is not thrown across the room: the cap holds.
        let mut dup = vec![
            object(1, cube(0.8), at(0.0)),
            object(2, cube(0.8), at(0.01)),
        ];
        refine(&mut dup, &relations, &[], &settings(true, true));
        for o in &dup {
            let x = o.pose.translation.x;
            assert!(x.abs() <= 0.4 + 0.011, "moved to {x}");
        }
    }
}
