//! `refine.apply_rules`: relation rules that make the scene physically plausible (paper Stage 5).
//!
//! Rules act in the asset's canonical axes (y up, +z front):
//! - `supported_by`: rotate so the canonical up axis is gravity's up, keeping the forward axis's
//!   heading, then move vertically until the bottom touches the supporter's top (the floor, z = 0,
//!   or the supporter object's highest point under this object's footprint).
//! - `attached_to` wall: upright, front along the nearest wall's inward normal, back flush with
//!   the wall; `embedded_in` wall: the same, centred on the wall plane.
//!
//! After the rules, items resting on the same object whose boxes interpenetrate are pushed
//! apart along the axis of least overlap (floor furniture is left to alignment: its boxes are
//! poor proxies for concave shapes).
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

use crate::data::{input, Object, Plane, PortData, RelationKind, Relations, Scene};

pub struct ApplyRules(NodeManifest);

impl ApplyRules {
    pub fn new() -> Self {
        ApplyRules(
            NodeManifest::new("refine.apply_rules", "2", "Applies relation rules (gravity alignment, contact, wall snapping) and resolves interpenetration (Stage 5).")
                .input("scene", PortType::Scene, "the assembled scene, in the room frame")
                .output("scene", PortType::Scene, "the refined scene")
                .param("separate", ParamKind::Bool, Some(serde_json::json!(true)), "push interpenetrating siblings apart"),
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
/// is none, the relation keeps the label it was given, is reported, and the object stays where
/// alignment put it: guessing "floor" would drop a book on an unreconstructed table to the
/// ground, far worse than leaving it.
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

pub fn refine(
    objects: &mut [Object],
    relations: &Relations,
    walls: &[Plane],
    separate: bool,
    align_axes: bool,
) {
    let rel: HashMap<usize, &crate::data::Relation> =
        relations.0.iter().map(|r| (r.object, r)).collect();
    let index: HashMap<usize, usize> = objects.iter().enumerate().map(|(i, o)| (o.id, i)).collect();
    // Supporters first: depth in the support graph (cycles cut at 8 levels).
    let depth = |mut id: usize| {
        let mut d = 0;
        while let Some(t) = rel.get(&id).and_then(|r| r.target_object) {
            d += 1;
            id = t;
            if d > 8 {
                break;
            }
        }
        d
    };
    let mut order: Vec<usize> = (0..objects.len()).collect();
    order.sort_by_key(|&i| (depth(objects[i].id), objects[i].id));
    for &i in &order {
        let Some(r) = rel.get(&objects[i].id) else {
            continue;
        };
        let o = objects[i].clone();
        let front = o.pose.rotation * Vector3::z();
        match r.relation {
            RelationKind::SupportedBy => {
                let rot = if align_axes {
                    upright(Vector3::z(), front)
                        .or_else(|| upright(Vector3::z(), o.pose.rotation * Vector3::y()))
                } else {
                    Some(o.pose.rotation)
                };
                let Some(rot) = rot else { continue };
                let mut pose = set_rotation(&o.mesh, &o.pose, rot);
                let (lo, hi) = posed_bounds(&o.mesh, &pose);
                let top = match r.target_object.and_then(|t| index.get(&t)) {
                    Some(&s) if s != i => Some(top_under(&objects[s], &lo, &hi)),
                    // A supporter that is not a reconstructed object: no contact to make.
                    None if !matches!(r.target.as_str(), "floor" | "") => None,
                    _ => Some(0.0),
                };
                if let Some(top) = top {
                    pose.translation.z += top - lo[2];
                }
                objects[i].pose = pose;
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
                let rot = if align_axes {
                    upright(Vector3::z(), n)
                } else {
                    Some(o.pose.rotation)
                };
                let Some(rot) = rot else { continue };
                let mut pose = set_rotation(&o.mesh, &o.pose, rot);
                let along: Vec<f64> = o
                    .mesh
                    .positions
                    .iter()
                    .map(|p| {
                        n.dot(
                            &pose
                                .apply(&nalgebra::Point3::new(
                                    p[0] as f64,
                                    p[1] as f64,
                                    p[2] as f64,
                                ))
                                .coords,
                        )
                    })
                    .collect();
                let (mn, mx) = along
                    .iter()
                    .fold((f64::MAX, f64::MIN), |(a, b), v| (a.min(*v), b.max(*v)));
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
    if separate {
        separate_siblings(objects, &rel);
    }
}

/// Pushes apart objects resting on the same supporting object whose boxes overlap.
fn separate_siblings(objects: &mut [Object], rel: &HashMap<usize, &crate::data::Relation>) {
    let support = |o: &Object| {
        rel.get(&o.id)
            .filter(|r| r.relation == RelationKind::SupportedBy)
            .map(|r| r.target_object)
    };
    for _ in 0..10 {
        let mut moved = false;
        for i in 0..objects.len() {
            for j in i + 1..objects.len() {
                let (si, sj) = (support(&objects[i]), support(&objects[j]));
                // Only items resting on another object (cups, books on a desk): for those a box
                // is a fair stand-in for the solid. Floor furniture is concave (a chair tucked
                // under a desk overlaps its box without touching it), so boxes would push
                // correctly aligned furniture apart.
                if si.is_none() || si != sj || si == Some(None) {
                    continue;
                }
                let (a0, a1) = posed_bounds(&objects[i].mesh, &objects[i].pose);
                let (b0, b1) = posed_bounds(&objects[j].mesh, &objects[j].pose);
                let ox = a1[0].min(b1[0]) - a0[0].max(b0[0]);
                let oy = a1[1].min(b1[1]) - a0[1].max(b0[1]);
                let oz = a1[2].min(b1[2]) - a0[2].max(b0[2]);
                if ox <= 0.0 || oy <= 0.0 || oz <= 0.0 {
                    continue;
                }
                let (axis, amount) = if ox < oy { (0, ox) } else { (1, oy) };
                let dir = if (a0[axis] + a1[axis]) < (b0[axis] + b1[axis]) {
                    -1.0
                } else {
                    1.0
                };
                objects[i].pose.translation[axis] += dir * (amount / 2.0 + 1e-4);
                objects[j].pose.translation[axis] -= dir * (amount / 2.0 + 1e-4);
                moved = true;
            }
        }
        if !moved {
            break;
        }
    }
}

impl Node for ApplyRules {
    fn manifest(&self) -> &NodeManifest {
        &self.0
    }

    fn run(&self, ctx: &NodeContext<'_>, inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        let scene = refine_scene(input(inputs, "scene")?, ctx.params.bool("separate")?, true);
        crate::record::emit(ctx, || crate::record::Artefact::Scene(&scene));
        Ok(NodeOutputs::new().with("scene", scene.to_value()))
    }
}

/// `scene` with the rules applied to its objects (`align_axes: false` is scene-graph-only
/// placement), labelled with the refinement it got.
pub(super) fn refine_scene(mut scene: Scene, separate: bool, align_axes: bool) -> Scene {
    let relations = Relations(std::mem::take(&mut scene.relations));
    refine(
        &mut scene.objects,
        &relations,
        &scene.walls,
        separate,
        align_axes,
    );
    scene.relations = relations.0;
    scene.refinement = if align_axes {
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

    fn cube(size: f32) -> Mesh {
        // Canonical frame: y up, origin at the bottom centre.
        let h = size / 2.0;
        let mut positions = Vec::new();
        for &x in &[-h, h] {
            for &y in &[0.0, size] {
                for &z in &[-h, h] {
                    positions.push([x, y, z]);
                }
            }
        }
        let indices = vec![
            [0, 1, 2],
            [1, 3, 2],
            [4, 6, 5],
            [5, 6, 7],
            [0, 4, 1],
            [1, 4, 5],
            [2, 3, 6],
            [3, 7, 6],
            [0, 2, 4],
            [2, 6, 4],
            [1, 5, 3],
            [3, 5, 7],
        ];
        Mesh {
            positions,
            indices,
            ..Mesh::default()
        }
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

    fn y_up_to_z_up() -> UnitQuaternion<f64> {
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2)
    }

    fn rel(object: usize, relation: &str, target_object: Option<usize>, target: &str) -> Relation {
        Relation {
            object,
            relation: relation.parse().expect("a canonical relation name"),
            target_object,
            target: target.into(),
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
        // The stray stays at its height, not dropped to the floor.
        let mut moved = objs.clone();
        refine(&mut moved, &relations, &[], false, true);
        assert_eq!(moved[2].pose.translation.z, objs[2].pose.translation.z);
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
        refine(&mut objs, &relations, &[], true, true);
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
        refine(&mut objs, &relations, &walls, false, true);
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
            false,
            false,
        );
        assert!((objs[0].pose.rotation.angle_to(&tilt)).abs() < 1e-12);
        let (lo, _) = posed_bounds(&objs[0].mesh, &objs[0].pose);
        assert!(lo[2].abs() < 1e-9);
    }
}
