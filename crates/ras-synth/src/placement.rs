//! Physically valid object placement by rejection sampling.
//!
//! Invariants every placement keeps (and `tests/physics.rs` checks): no two objects'
//! world boxes interpenetrate by more than 0.1 mm; floor objects have bottom z = 0; small
//! objects sit exactly on their supporter's top; wall items have their back face on the wall
//! plane; doors and windows are centred on it; everything else is inside the room; enough
//! connected floor space remains for the person filming to walk around.

use crate::freespace::FreeGrid;
use crate::furniture::{self, Category, Mount};
use crate::obb::{pose, yaw_facing, Aabb, Obb};
use crate::options::Preset;
use crate::room::{Room, Wall};
use crate::scene::{bbox_of, Relation, SceneObject, SupportTarget};
use nalgebra::Point3;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use ras_scene::Sim3;

/// Interpenetration tolerated between any two objects (metres).
pub const OVERLAP_TOLERANCE: f64 = 1e-4;
/// Clearance the camera operator keeps from furniture footprints (metres).
pub const WALK_CLEARANCE: f64 = 0.35;
/// Distance the camera operator keeps from walls (metres).
pub const WALL_MARGIN: f64 = 0.45;
/// Walking-space grid resolution (metres).
pub const GRID_CELL: f64 = 0.1;

/// Draws the room dimensions for a preset.
pub fn random_room(rng: &mut ChaCha8Rng, preset: Preset) -> Room {
    let (lo, hi) = preset.room_sides();
    let w = (rng.random_range(lo..hi) * 20.0f64).round() / 20.0;
    let d = (rng.random_range(lo..hi) * 20.0f64).round() / 20.0;
    let h = (rng.random_range(2.6..3.0) * 20.0f64).round() / 20.0;
    Room::new(w, d, h)
}

#[derive(Clone, Copy)]
enum RoomType {
    Living,
    Bedroom,
    Office,
    Dining,
}

fn furniture_pool(t: RoomType) -> &'static [Category] {
    use Category::*;
    match t {
        RoomType::Living => &[
            Sofa,
            CoffeeTable,
            Cabinet,
            Shelf,
            FloorLamp,
            Plant,
            Table,
            Chair,
            TrashCan,
            Chair,
            Cabinet,
            Shelf,
            Plant,
            Desk,
            Chair,
        ],
        RoomType::Bedroom => &[
            Bed, Nightstand, Cabinet, Desk, Chair, Shelf, Nightstand, FloorLamp, Plant, TrashCan,
            Table, Chair, Cabinet, Shelf,
        ],
        RoomType::Office => &[
            Desk, Chair, Shelf, Cabinet, Desk, Chair, TrashCan, Plant, Table, Chair, Chair,
            Cabinet, Shelf, FloorLamp, Sofa,
        ],
        RoomType::Dining => &[
            Table,
            Chair,
            Chair,
            Cabinet,
            Chair,
            Shelf,
            Plant,
            Chair,
            FloorLamp,
            Cabinet,
            CoffeeTable,
            TrashCan,
            Sofa,
            Shelf,
        ],
    }
}

const SMALL_POOL: &[Category] = &[
    Category::Cup,
    Category::Book,
    Category::Box,
    Category::Bottle,
    Category::TableLamp,
    Category::Plant,
    Category::Cup,
    Category::Book,
];

const WALL_POOL: &[Category] = &[
    Category::Painting,
    Category::Map,
    Category::Board,
    Category::Painting,
];

struct Placer<'a> {
    room: &'a Room,
    spacing: f32,
    objects: Vec<SceneObject>,
    /// Footprints kept clear of floor furniture (in front of doors).
    keepouts: Vec<Obb>,
    min_free_area: f64,
}

struct Candidate {
    category: Category,
    mesh: ras_scene::Mesh,
    bbox: Aabb,
}

impl Placer<'_> {
    fn candidate(&self, cat: Category, rng: &mut ChaCha8Rng) -> Candidate {
        let mesh = furniture::build(cat, rng, self.spacing);
        let bbox = bbox_of(&mesh);
        Candidate {
            category: cat,
            mesh,
            bbox,
        }
    }

    /// Whether `obb` can be added: no interpenetration (with the footprint grown by `gap`),
    /// inside the room (unless embedded), clear of keep-outs and walking space (floor objects).
    fn fits(&self, obb: &Obb, gap: f64, mount: Mount) -> bool {
        let room = self.room;
        if mount != Mount::Embedded {
            let a = obb.aabb();
            let e = 1e-9;
            if a.min[0] < -room.width / 2.0 - e
                || a.max[0] > room.width / 2.0 + e
                || a.min[1] < -room.depth / 2.0 - e
                || a.max[1] > room.depth / 2.0 + e
                || a.max[2] > room.height - 0.05
            {
                return false;
            }
        }
        let mut grown = *obb;
        grown.half = [obb.half[0] + gap, obb.half[1] + gap];
        if self
            .objects
            .iter()
            .any(|o| grown.penetration(&o.obb()) > OVERLAP_TOLERANCE)
        {
            return false;
        }
        if mount == Mount::Floor {
            if self.keepouts.iter().any(|k| obb.penetration(k) > 0.0) {
                return false;
            }
            let mut floor: Vec<Obb> = self.floor_footprints();
            floor.push(*obb);
            let grid = FreeGrid::new(room, &floor, WALK_CLEARANCE, WALL_MARGIN, GRID_CELL);
            if grid.largest_area() < self.min_free_area {
                return false;
            }
        }
        true
    }

    fn floor_footprints(&self) -> Vec<Obb> {
        floor_footprints(&self.objects)
    }

    fn push(&mut self, c: Candidate, pose: Sim3, relations: Vec<Relation>) -> u32 {
        let id = self.objects.len() as u32 + 1;
        self.objects.push(SceneObject {
            id,
            category: c.category,
            pose,
            mesh: c.mesh,
            canonical_bbox: c.bbox,
            relations,
        });
        id
    }

    fn half_x(c: &Candidate) -> f64 {
        (c.bbox.max[0] - c.bbox.min[0]) / 2.0
    }

    fn half_z(c: &Candidate) -> f64 {
        (c.bbox.max[2] - c.bbox.min[2]) / 2.0
    }

    /// Door or window centred on a wall plane.
    fn place_embedded(&mut self, cat: Category, rng: &mut ChaCha8Rng) -> bool {
        let c = self.candidate(cat, rng);
        for _ in 0..40 {
            let wall = self.room.walls[rng.random_range(0..4)];
            let hx = Self::half_x(&c);
            let lim = wall.length / 2.0 - hx - 0.25;
            if lim <= 0.0 {
                continue;
            }
            let s = rng.random_range(-lim..lim);
            let h = c.bbox.max[1];
            let z0 = if cat == Category::Door {
                0.0
            } else {
                let top = (self.room.height - 0.25 - h).max(0.8);
                rng.random_range(0.75..top.max(0.76))
            };
            let t = wall.point(s, 0.0, z0);
            let p = pose(yaw_facing(wall.normal[0], wall.normal[1]), 1.0, t);
            let obb = Obb::from_pose(&c.bbox, &p);
            if obb.z[1] > self.room.height - 0.1 || !self.fits(&obb, 0.15, Mount::Embedded) {
                continue;
            }
            if cat == Category::Door {
                let front = wall.point(s, 0.55, 0.0);
                self.keepouts.push(Obb {
                    center: [front[0], front[1]],
                    half: [hx + 0.15, 0.55],
                    axes: obb.axes,
                    z: [0.0, 2.3],
                });
            }
            self.push(c, p, vec![Relation::EmbeddedIn { wall: wall.index }]);
            return true;
        }
        false
    }

    /// Painting, map or board hanging flush on a wall.
    fn place_wall_item(&mut self, cat: Category, rng: &mut ChaCha8Rng) -> bool {
        let c = self.candidate(cat, rng);
        for _ in 0..40 {
            let wall = self.room.walls[rng.random_range(0..4)];
            let scale = rng.random_range(0.9..1.1);
            let hx = Self::half_x(&c) * scale;
            let lim = wall.length / 2.0 - hx - 0.1;
            if lim <= 0.0 {
                continue;
            }
            let s = rng.random_range(-lim..lim);
            let h = c.bbox.max[1] * scale;
            let centre = match cat {
                Category::Board => rng.random_range(1.3..1.5),
                _ => rng.random_range(1.4..1.8),
            };
            let z0 = (centre - h / 2.0).max(0.3);
            let t = wall.point(s, Self::half_z(&c) * scale, z0);
            let p = pose(yaw_facing(wall.normal[0], wall.normal[1]), scale, t);
            let obb = Obb::from_pose(&c.bbox, &p);
            if obb.z[1] > self.room.height - 0.1 || !self.fits(&obb, 0.05, Mount::Wall) {
                continue;
            }
            self.push(c, p, vec![Relation::AttachedTo { wall: wall.index }]);
            return true;
        }
        false
    }

    /// Floor furniture: against a wall, next to a table/desk (chairs) or free-standing.
    fn place_floor(&mut self, cat: Category, rng: &mut ChaCha8Rng) -> bool {
        let c = self.candidate(cat, rng);
        let hosts: Vec<usize> = self
            .objects
            .iter()
            .enumerate()
            .filter(|(_, o)| matches!(o.category, Category::Table | Category::Desk))
            .map(|(i, _)| i)
            .collect();
        for attempt in 0..60 {
            let scale = rng.random_range(0.92..1.08);
            let (hx, hz) = (Self::half_x(&c) * scale, Self::half_z(&c) * scale);
            let (yaw, t) = if cat == Category::Chair && !hosts.is_empty() && attempt < 40 {
                // Chairs face a table or desk from one of its sides (desks: the front only).
                let host = &self.objects[hosts[rng.random_range(0..hosts.len())]];
                let hobb = host.obb();
                let side = if host.category == Category::Desk {
                    1
                } else {
                    rng.random_range(0..4)
                };
                // Host axes: axes[0] = right (+x canonical), axes[1] = back (-z canonical).
                let (dir, along, reach, span) = match side {
                    0 => (hobb.axes[1], hobb.axes[0], hobb.half[1], hobb.half[0]),
                    1 => (
                        [-hobb.axes[1][0], -hobb.axes[1][1]],
                        hobb.axes[0],
                        hobb.half[1],
                        hobb.half[0],
                    ),
                    2 => (hobb.axes[0], hobb.axes[1], hobb.half[0], hobb.half[1]),
                    _ => (
                        [-hobb.axes[0][0], -hobb.axes[0][1]],
                        hobb.axes[1],
                        hobb.half[0],
                        hobb.half[1],
                    ),
                };
                let off = rng.random_range(-1.0..1.0) * (span - hx).max(0.0) * 0.8;
                let dist = reach + hz + rng.random_range(0.03..0.2);
                let t = [
                    hobb.center[0] + dir[0] * dist + along[0] * off,
                    hobb.center[1] + dir[1] * dist + along[1] * off,
                    0.0,
                ];
                (yaw_facing(-dir[0], -dir[1]), t)
            } else if cat.against_wall() || (attempt % 2 == 0 && cat != Category::Table) {
                let wall: Wall = self.room.walls[rng.random_range(0..4)];
                let lim = wall.length / 2.0 - hx - 0.02;
                if lim <= 0.0 {
                    continue;
                }
                let s = rng.random_range(-lim..lim);
                let gap = if cat.against_wall() {
                    0.05
                } else {
                    rng.random_range(0.05..0.3)
                };
                let t = wall.point(s, gap + hz, 0.0);
                (yaw_facing(wall.normal[0], wall.normal[1]), t)
            } else {
                let mx = self.room.width / 2.0 - 0.8;
                let my = self.room.depth / 2.0 - 0.8;
                let t = [rng.random_range(-mx..mx), rng.random_range(-my..my), 0.0];
                let quarter = rng.random_range(0..4) as f64 * std::f64::consts::FRAC_PI_2;
                (quarter + rng.random_range(-0.2..0.2), t)
            };
            let p = pose(yaw, scale, t);
            let obb = Obb::from_pose(&c.bbox, &p);
            if !self.fits(&obb, 0.02, Mount::Floor) {
                continue;
            }
            self.push(
                c,
                p,
                vec![Relation::SupportedBy {
                    target: SupportTarget::Floor,
                }],
            );
            return true;
        }
        false
    }

    /// Small object on the top surface of a supporter (or on the floor when `on_floor`).
    fn place_small(&mut self, cat: Category, rng: &mut ChaCha8Rng) -> bool {
        let supporters: Vec<usize> = self
            .objects
            .iter()
            .enumerate()
            .filter(|(_, o)| o.category.is_supporter())
            .map(|(i, _)| i)
            .collect();
        if supporters.is_empty() {
            return false;
        }
        let c = self.candidate(cat, rng);
        for _ in 0..40 {
            let sup = &self.objects[supporters[rng.random_range(0..supporters.len())]];
            let scale = rng.random_range(0.9..1.1);
            let r = (Self::half_x(&c).powi(2) + Self::half_z(&c).powi(2)).sqrt() * scale
                / sup.pose.scale;
            let sb = &sup.canonical_bbox;
            let (ax, az) = (
                (sb.max[0] - sb.min[0]) / 2.0 - 0.03 - r,
                (sb.max[2] - sb.min[2]) / 2.0 - 0.05 - r,
            );
            if ax <= 0.0 || az <= 0.0 {
                continue;
            }
            let (cx, cz) = ((sb.max[0] + sb.min[0]) / 2.0, (sb.max[2] + sb.min[2]) / 2.0);
            let local = Point3::new(
                cx + rng.random_range(-ax..ax),
                sb.max[1],
                cz + rng.random_range(-az..az),
            );
            let w = sup.pose.apply(&local);
            // Resting contact is exact: z is the supporter's top, not a rotated estimate.
            let top = sup.obb().z[1];
            let p = pose(
                rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
                scale,
                [w.x, w.y, top],
            );
            let obb = Obb::from_pose(&c.bbox, &p);
            if !self.fits(&obb, 0.005, Mount::Small) {
                continue;
            }
            let target = SupportTarget::Object(sup.id);
            self.push(c, p, vec![Relation::SupportedBy { target }]);
            return true;
        }
        false
    }
}

/// Footprints of everything standing on the floor (obstacles for walking).
pub fn floor_footprints(objects: &[SceneObject]) -> Vec<Obb> {
    objects
        .iter()
        .filter(|o| o.support() == Some(SupportTarget::Floor))
        .map(|o| o.obb())
        .collect()
}

/// Places the preset's objects in `room`. Ids are 1.. in placement order.
pub fn place_objects(
    rng: &mut ChaCha8Rng,
    room: &Room,
    preset: Preset,
    spacing: f32,
) -> Vec<SceneObject> {
    let floor_area = room.width * room.depth;
    let mut p = Placer {
        room,
        spacing,
        objects: Vec::new(),
        keepouts: Vec::new(),
        min_free_area: (floor_area * 0.3).max(2.5),
    };
    let (n_embedded, n_furniture, n_small, n_wall) = preset.quotas();
    p.place_embedded(Category::Door, rng);
    for _ in 1..n_embedded {
        p.place_embedded(Category::Window, rng);
    }
    let room_type = match rng.random_range(0..4) {
        0 => RoomType::Living,
        1 => RoomType::Bedroom,
        2 => RoomType::Office,
        _ => RoomType::Dining,
    };
    let pool = furniture_pool(room_type);
    let mut placed = 0;
    for &cat in pool.iter().cycle().take(pool.len() * 2) {
        if placed >= n_furniture {
            break;
        }
        if p.place_floor(cat, rng) {
            placed += 1;
        }
    }
    // A scene without any supporter cannot hold small objects: add a coffee table or cabinet.
    if !p.objects.iter().any(|o| o.category.is_supporter()) {
        let _ = p.place_floor(Category::Cabinet, rng) || p.place_floor(Category::CoffeeTable, rng);
    }
    let mut walls = 0;
    for k in 0..n_wall * 3 {
        if walls >= n_wall {
            break;
        }
        if p.place_wall_item(
            WALL_POOL[(k + rng.random_range(0..2)) % WALL_POOL.len()],
            rng,
        ) {
            walls += 1;
        }
    }
    let mut smalls = 0;
    for _ in 0..n_small * 4 {
        if smalls >= n_small {
            break;
        }
        if p.place_small(SMALL_POOL[rng.random_range(0..SMALL_POOL.len())], rng) {
            smalls += 1;
        }
    }
    // Top up to the preset's target with floor-standing small things and more wall items.
    let target = preset.target_objects();
    for _ in 0..40 {
        if p.objects.len() >= target {
            break;
        }
        let _ = match rng.random_range(0..4) {
            0 => p.place_floor(Category::Plant, rng),
            1 => p.place_floor(Category::TrashCan, rng),
            2 => p.place_wall_item(WALL_POOL[rng.random_range(0..WALL_POOL.len())], rng),
            _ => p.place_small(SMALL_POOL[rng.random_range(0..SMALL_POOL.len())], rng),
        };
    }
    p.objects
}
