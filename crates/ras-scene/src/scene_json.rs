//! `ras.scene/1`: the scene a run writes as `scene.json`, and the scene-graph vocabulary that the
//! refiner, the exporters, the evaluation and the synthetic generator share.
//!
//! One set of serde structs, so that the writer (`export.scene`) and the readers (`ras eval`,
//! the sim exporter, user tools) cannot drift apart: a field renamed here is renamed for all.
//! Readers are tolerant of *missing* optional fields (other methods' outputs and older runs
//! lack them) and of *extra* fields (serde ignores them); they are strict about what a metric
//! needs, through [`Pose::to_checked_sim3`].
//!
//! ```json
//! { "schema": "ras.scene/1",
//!   "frame": "room frame: metres when a scale source was used, z up, floor z = 0; ...",
//!   "objects": [ { "id": 3, "label": "desk", "file": "objects/3_desk.glb",
//!                  "pose": { "scale": 1.0, "rotation_xyzw": [0,0,0,1], "translation": [0,0,0],
//!                            "matrix": [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]] },
//!                  "initial_pose": { ... }, "alignment": "visual", "iou_history": [0.71, 0.83],
//!                  "view_frame": 17 } ],
//!   "relations": [ { "object": 7, "relation": "supported_by", "target_object": 3,
//!                    "target": "desk" } ],
//!   "walls": [ { "normal": [1,0,0], "offset": -2.0 } ],
//!   "refinement": "rules", "world_to_room": { ... }, "provenance": { ... } }
//! ```

use std::fmt;
use std::str::FromStr;

use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::Sim3;

/// The `schema` value of a `scene.json` this crate writes.
pub const SCENE_SCHEMA: &str = "ras.scene/1";

/// The paper's refinement vocabulary: how an object relates to what holds it (Sec. 3.5).
///
/// Serialised as the snake-case names below, the strings `scene.json` has always carried.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RelationKind {
    /// Rests on the floor or on another object's top.
    SupportedBy,
    /// Back flush with a wall (paintings, shelves on brackets).
    AttachedTo,
    /// Part of a wall (windows, doors): straddles the wall plane.
    EmbeddedIn,
    /// No relation was found or asked; refinement leaves the object where it is.
    None,
}

impl RelationKind {
    /// Every kind, in the order prompts and reports list them.
    pub const ALL: [RelationKind; 4] = [
        RelationKind::SupportedBy,
        RelationKind::AttachedTo,
        RelationKind::EmbeddedIn,
        RelationKind::None,
    ];

    /// The `scene.json` / prompt spelling (`supported_by`, ...).
    pub fn as_str(self) -> &'static str {
        match self {
            RelationKind::SupportedBy => "supported_by",
            RelationKind::AttachedTo => "attached_to",
            RelationKind::EmbeddedIn => "embedded_in",
            RelationKind::None => "none",
        }
    }

    /// A relation to a wall rather than to something below the object.
    pub fn is_wall_mount(self) -> bool {
        matches!(self, RelationKind::AttachedTo | RelationKind::EmbeddedIn)
    }
}

impl fmt::Display for RelationKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The canonical name was not one of the four; synonyms (`on`, `mounted on`) are the VLM
/// parser's business (`ras_backends::vlm_prompts::normalise_relation`), not this type's.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct UnknownRelation(pub String);

impl fmt::Display for UnknownRelation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "unknown relation {:?} (expected supported_by, attached_to, embedded_in or none)",
            self.0
        )
    }
}

impl std::error::Error for UnknownRelation {}

impl FromStr for RelationKind {
    type Err = UnknownRelation;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        RelationKind::ALL
            .into_iter()
            .find(|k| k.as_str() == s)
            .ok_or_else(|| UnknownRelation(s.to_string()))
    }
}

/// One edge of the scene graph: `object` is `relation` to `target`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Relation {
    /// Id of the object the relation is about.
    pub object: usize,
    /// What holds it in place.
    pub relation: RelationKind,
    /// Object id of the other party, when it is an object of the scene.
    #[serde(default)]
    pub target_object: Option<usize>,
    /// `floor`, `wall`, an object label, or empty (for `none`).
    #[serde(default)]
    pub target: String,
    /// Why the refiner gave the object this edge when the VLM did not (geometry's evidence:
    /// a wall mount, a support under the footprint); empty for the VLM's own answers. Always
    /// written (port values are bincode, which cannot skip a field); absent reads as empty.
    #[serde(default)]
    pub reason: String,
}

impl Relation {
    /// The "nothing known" edge: refinement leaves such an object in place.
    pub fn none(object: usize) -> Relation {
        Relation {
            object,
            relation: RelationKind::None,
            target_object: None,
            target: String::new(),
            reason: String::new(),
        }
    }
}

/// A plane `normal . p = offset`, the normal pointing into the room (room points have
/// `normal . p >= offset`). Walls of the room frame are planes.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Plane {
    /// Unit normal, pointing into the room.
    pub normal: [f64; 3],
    /// Offset along the normal (room frame units).
    pub offset: f64,
}

/// A room wall: a [`Plane`] whose normal is horizontal.
pub type Wall = Plane;

impl Plane {
    /// Signed distance of `p` from the plane, positive inside the room.
    pub fn distance(&self, p: [f64; 3]) -> f64 {
        self.normal[0] * p[0] + self.normal[1] * p[1] + self.normal[2] * p[2] - self.offset
    }
}

/// The gravity-aligned room frame the refinement stage estimates from geometry.
///
/// `world_to_room` maps the geometry's world into a frame with the floor at z = 0, z up and the
/// walls axis-aligned, in metres when a scale source was used. It is a JSON port, so a user may
/// supply their own.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Room {
    /// Geometry world -> room frame.
    pub world_to_room: Sim3,
    /// The walls found, in the room frame.
    pub walls: Vec<Wall>,
    /// Room units per world unit applied by `world_to_room` (1 when no scale source was used).
    pub metric_scale: f64,
    /// Floor points that supported the floor plane (RANSAC inliers), a confidence signal.
    pub floor_inliers: usize,
}

/// A similarity `x -> scale * R * x + translation` as `scene.json` writes it.
///
/// `matrix` (row-major 4x4) repeats the transform for tools that want a matrix; readers use the
/// components and ignore it, since the two could disagree in a hand-edited file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Uniform scale.
    pub scale: f64,
    /// Unit quaternion (x, y, z, w).
    pub rotation_xyzw: [f64; 4],
    /// Translation, in the room frame.
    pub translation: [f64; 3],
    /// Row-major 4x4 of the same transform, written for tools; ignored on read.
    #[serde(default)]
    pub matrix: [[f64; 4]; 4],
}

impl From<&Sim3> for Pose {
    fn from(p: &Sim3) -> Pose {
        let q = p.rotation.coords;
        let m = p.to_matrix();
        Pose {
            scale: p.scale,
            rotation_xyzw: [q.x, q.y, q.z, q.w],
            translation: [p.translation.x, p.translation.y, p.translation.z],
            matrix: std::array::from_fn(|r| std::array::from_fn(|c| m[(r, c)])),
        }
    }
}

impl Pose {
    /// The pose as a [`Sim3`], normalising the quaternion (for poses this project wrote).
    pub fn to_sim3(&self) -> Sim3 {
        let [x, y, z, w] = self.rotation_xyzw;
        Sim3::new(
            self.scale,
            UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z)),
            Vector3::from(self.translation),
        )
    }

    /// As [`Pose::to_sim3`], but refuses what would poison a metric: a non-positive or
    /// non-finite scale, a non-finite component or a zero quaternion (for foreign files).
    pub fn to_checked_sim3(&self) -> Result<Sim3, &'static str> {
        let [x, y, z, w] = self.rotation_xyzw;
        let finite = self.scale.is_finite()
            && self.rotation_xyzw.iter().all(|v| v.is_finite())
            && self.translation.iter().all(|v| v.is_finite());
        if !finite || self.scale <= 0.0 || Quaternion::new(w, x, y, z).norm() < 1e-9 {
            return Err("pose needs a positive finite scale and a non-zero quaternion");
        }
        Ok(self.to_sim3())
    }
}

/// One object of `scene.json`: its canonical mesh file and its canonical -> room pose.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SceneObject {
    /// Object id, unique in the scene (the instance id through the pipeline).
    pub id: usize,
    /// Category label (the canonical concept the VLM named).
    pub label: String,
    /// GLB of the canonical mesh, relative to the folder holding `scene.json`.
    pub file: String,
    /// Canonical -> room pose.
    pub pose: Pose,
    /// The pose before alignment (the asset generator's layout estimate).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initial_pose: Option<Pose>,
    /// How the final pose was obtained (`visual`, `icp`, `initial`, ...); `+lifted` appended
    /// when assembly moved the object onto its instance's lifted points (it had been aligned
    /// onto a look-alike neighbour).
    #[serde(default)]
    pub alignment: String,
    /// Mean mask IoU of every alignment iterate (index 0 = the initial pose).
    #[serde(default)]
    pub iou_history: Vec<f64>,
    /// The video frame the asset was generated from.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub view_frame: Option<usize>,
    /// Material, density, friction, mass and hulls, when `export.sim` ran (its schema is
    /// `ras_simready::physics_json`'s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub physics: Option<serde_json::Value>,
}

/// `scene.json` (`ras.scene/1`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SceneJson {
    /// [`SCENE_SCHEMA`]; an empty value is accepted on read (hand-written files).
    #[serde(default)]
    pub schema: String,
    /// Human-readable statement of the frame conventions.
    #[serde(default)]
    pub frame: String,
    /// The reconstructed objects.
    pub objects: Vec<SceneObject>,
    /// Scene-graph edges used by refinement.
    #[serde(default)]
    pub relations: Vec<Relation>,
    /// Room walls, room frame.
    #[serde(default)]
    pub walls: Vec<Wall>,
    /// Which refinement ran (`rules`, `none`, ...).
    #[serde(default)]
    pub refinement: String,
    /// Geometry world -> room frame, when the room frame was estimated.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub world_to_room: Option<Pose>,
    /// Graph hash, node versions and backends of the run that wrote it.
    #[serde(default)]
    pub provenance: serde_json::Value,
    /// What `export.sim` wrote under `sim/`, when it ran.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sim: Option<serde_json::Value>,
}

impl SceneJson {
    /// Whether `schema` names a version of this format a reader can take: `ras.scene/<n>` or
    /// empty.
    pub fn schema_ok(&self) -> bool {
        self.schema.is_empty() || self.schema.starts_with("ras.scene/")
    }

    /// The edges whose subject is `object`.
    pub fn relations_of(&self, object: usize) -> impl Iterator<Item = &Relation> {
        self.relations.iter().filter(move |r| r.object == object)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relation_kinds_keep_their_wire_names() {
        for k in RelationKind::ALL {
            let v = serde_json::to_value(k).unwrap();
            assert_eq!(v, serde_json::json!(k.as_str()));
            assert_eq!(k.as_str().parse::<RelationKind>().unwrap(), k);
        }
        assert!("on top of".parse::<RelationKind>().is_err());
    }

    #[test]
    fn relation_reads_without_optional_fields() {
        let r: Relation =
            serde_json::from_str(r#"{"object": 4, "relation": "attached_to"}"#).unwrap();
        assert_eq!(r.relation, RelationKind::AttachedTo);
        assert_eq!(r.target_object, None);
        assert!(r.relation.is_wall_mount());
        let bad = serde_json::from_str::<Relation>(r#"{"object": 4, "relation": "hovering"}"#);
        assert!(bad.is_err());
    }

    #[test]
    fn pose_round_trips_and_refuses_degenerate_poses() {
        let s = Sim3::new(
            1.5,
            UnitQuaternion::from_euler_angles(0.1, -0.2, 0.3),
            Vector3::new(1.0, 2.0, -3.0),
        );
        let p = Pose::from(&s);
        let back = p.to_checked_sim3().unwrap();
        assert!((back.to_matrix() - s.to_matrix()).norm() < 1e-12);
        let m = s.to_matrix();
        assert!((p.matrix[1][3] - m[(1, 3)]).abs() < 1e-15);
        let mut zero = p.clone();
        zero.scale = 0.0;
        assert!(zero.to_checked_sim3().is_err());
        let mut nan = p;
        nan.translation[0] = f64::NAN;
        assert!(nan.to_checked_sim3().is_err());
    }

    #[test]
    fn scene_json_round_trips_and_tolerates_minimal_files() {
        let minimal = r#"{ "objects": [ { "id": 1, "label": "chair", "file": "o.glb",
            "pose": { "scale": 1, "rotation_xyzw": [0,0,0,1], "translation": [0,0,0] } } ] }"#;
        let s: SceneJson = serde_json::from_str(minimal).unwrap();
        assert!(s.schema_ok());
        assert!(s.relations.is_empty() && s.walls.is_empty());
        let text = serde_json::to_string(&s).unwrap();
        let again: SceneJson = serde_json::from_str(&text).unwrap();
        assert_eq!(again, s);
        let foreign = SceneJson {
            schema: "other/2".into(),
            ..s
        };
        assert!(!foreign.schema_ok());
    }

    #[test]
    fn plane_distance_is_positive_inside() {
        let w = Plane {
            normal: [1.0, 0.0, 0.0],
            offset: -2.0,
        };
        assert!(w.distance([0.0, 0.0, 0.0]) > 0.0);
        assert!(w.distance([-2.5, 0.0, 0.0]) < 0.0);
    }
}
