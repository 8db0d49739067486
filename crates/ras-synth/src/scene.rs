//! The generated scene and its ground truth, and the top-level [`generate`] function.

use crate::camera_path;
use crate::furniture::Category;
use crate::obb::{Aabb, Obb};
use crate::options::{Preset, SynthOptions};
use crate::placement;
use crate::room::{Room, Structure};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use ras_scene::{Camera, Mesh, Sim3};
use serde::{Deserialize, Serialize};

/// Version of the generator's output; bump when the same seed would give a different scene.
pub const GENERATOR_VERSION: u32 = 1;

/// What an object rests on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SupportTarget {
    /// The floor (z = 0).
    Floor,
    /// Another object, by id.
    Object(u32),
}

/// Ground-truth scene-graph relations, with typed targets (a wall index, a supporter id) that
/// a prediction cannot know. Their kinds are [`ras_scene::RelationKind`]'s, and serialise to
/// the same names.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "relation", rename_all = "snake_case")]
pub enum Relation {
    /// Bottom of the object's bbox touches the top of the target (within 1 mm).
    SupportedBy {
        /// The floor or the supporting object.
        target: SupportTarget,
    },
    /// Back face flush with wall `wall` (index into `Room::walls`).
    AttachedTo {
        /// Index into `Room::walls`.
        wall: usize,
    },
    /// Part of wall `wall`: the bbox straddles the wall plane, centred on it.
    EmbeddedIn {
        /// Index into `Room::walls`.
        wall: usize,
    },
}

impl Relation {
    /// The relation's kind in the vocabulary `scene.json` and the refiner use.
    pub fn kind(&self) -> ras_scene::RelationKind {
        match self {
            Relation::SupportedBy { .. } => ras_scene::RelationKind::SupportedBy,
            Relation::AttachedTo { .. } => ras_scene::RelationKind::AttachedTo,
            Relation::EmbeddedIn { .. } => ras_scene::RelationKind::EmbeddedIn,
        }
    }

    /// This relation of object `object` as a `scene.json` edge: what a perfect prediction would
    /// write (the wall index, which a prediction cannot know, becomes the target `wall`).
    pub fn to_edge(&self, object: u32) -> ras_scene::Relation {
        let (target_object, target) = match self {
            Relation::SupportedBy {
                target: SupportTarget::Object(id),
            } => (Some(*id as usize), String::new()),
            Relation::SupportedBy {
                target: SupportTarget::Floor,
            } => (None, "floor".to_string()),
            Relation::AttachedTo { .. } | Relation::EmbeddedIn { .. } => (None, "wall".to_string()),
        };
        ras_scene::Relation {
            object: object as usize,
            relation: self.kind(),
            target_object,
            target,
            reason: String::new(),
        }
    }
}

/// One ground-truth object.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneObject {
    /// Instance id (> 0) as rendered in `instances/*.png`.
    pub id: u32,
    /// Category (label, synonyms, mount).
    pub category: Category,
    /// Canonical -> world similarity transform.
    pub pose: Sim3,
    /// Mesh in the canonical frame (y up, +z front, origin bottom-centre), metres.
    pub mesh: Mesh,
    /// Bbox of `mesh` in its canonical frame.
    pub canonical_bbox: Aabb,
    /// Ground-truth scene-graph edges (at most one support, attachment or embedding).
    pub relations: Vec<Relation>,
}

impl SceneObject {
    /// The category's label.
    pub fn label(&self) -> &'static str {
        self.category.label()
    }

    /// World-space oriented box.
    pub fn obb(&self) -> Obb {
        Obb::from_pose(&self.canonical_bbox, &self.pose)
    }

    /// World-space axis-aligned box.
    pub fn world_bbox(&self) -> Aabb {
        self.obb().aabb()
    }

    /// How this instance is mounted (from its relations: a plant may stand on the floor or
    /// on a table).
    pub fn mount(&self) -> crate::furniture::Mount {
        use crate::furniture::Mount;
        match self.relations.first() {
            Some(Relation::SupportedBy {
                target: SupportTarget::Object(_),
            }) => Mount::Small,
            Some(Relation::AttachedTo { .. }) => Mount::Wall,
            Some(Relation::EmbeddedIn { .. }) => Mount::Embedded,
            _ => Mount::Floor,
        }
    }

    /// The supporter, if the object rests on one.
    pub fn support(&self) -> Option<SupportTarget> {
        self.relations.iter().find_map(|r| match r {
            Relation::SupportedBy { target } => Some(*target),
            _ => None,
        })
    }
}

/// A generated scene: room, objects with ground truth, and the camera trajectory.
#[derive(Clone, Debug)]
pub struct SynthScene {
    /// Seed the scene was generated from.
    pub seed: u64,
    /// Difficulty preset.
    pub preset: Preset,
    /// Rendering and camera options.
    pub options: SynthOptions,
    /// The room shell.
    pub room: Room,
    /// Floor, ceiling and wall meshes with their instance ids.
    pub structure: Vec<Structure>,
    /// Every object, ids 1..N in order.
    pub objects: Vec<SceneObject>,
    /// Camera of each video frame (world → camera, OpenCV axes).
    pub cameras: Vec<Camera>,
}

impl SynthScene {
    /// Everything the renderer should draw: structure (ids >= 1000, identity pose) then
    /// objects (ids 1..N, canonical mesh + pose). This is exactly what `write_scene` renders,
    /// so re-rendering ground truth from any camera matches the written frames.
    pub fn render_objects(&self) -> Vec<ras_render::RenderObject<'_>> {
        self.structure
            .iter()
            .map(|s| ras_render::RenderObject {
                mesh: &s.mesh,
                pose: Sim3::identity(),
                id: s.id,
            })
            .chain(self.objects.iter().map(|o| ras_render::RenderObject {
                mesh: &o.mesh,
                pose: o.pose,
                id: o.id,
            }))
            .collect()
    }
}

pub(crate) fn bbox_of(mesh: &Mesh) -> Aabb {
    let (lo, hi) = mesh.bounds().unwrap_or(([0.0; 3], [0.0; 3]));
    Aabb {
        min: lo.map(|v| v as f64),
        max: hi.map(|v| v as f64),
    }
}

/// Generates a scene. Deterministic in `(seed, preset, opts)`: one ChaCha stream per concern
/// (room, objects, camera), so changing e.g. the frame count does not move the furniture.
pub fn generate(seed: u64, preset: Preset, opts: &SynthOptions) -> SynthScene {
    let stream = |k: u64| {
        let mut r = ChaCha8Rng::seed_from_u64(seed);
        r.set_stream(k);
        r
    };
    let mut room_rng = stream(1);
    let room = placement::random_room(&mut room_rng, preset);
    let structure = room.structure(&mut room_rng, opts.vertex_spacing * 2.0);
    let objects = placement::place_objects(&mut stream(2), &room, preset, opts.vertex_spacing);
    let cameras = camera_path::generate_path(&mut stream(3), &room, &objects, preset, opts);
    SynthScene {
        seed,
        preset,
        options: opts.clone(),
        room,
        structure,
        objects,
        cameras,
    }
}
