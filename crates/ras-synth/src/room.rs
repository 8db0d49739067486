//! The room shell: a rectangular box centred on the origin with the floor at z = 0.
//!
//! Walls are single inward-facing surfaces (the camera is always inside), subdivided and
//! textured like every other surface so that the geometry stage has features on them too.

use crate::primitives::MeshBuilder;
use crate::textures::{Style, Texture};
use rand_chacha::ChaCha8Rng;
use ras_scene::Mesh;
use serde::{Deserialize, Serialize};

/// Instance id of the floor in `instances/*.png`; structure ids start here so object ids
/// (1, 2, ...) never collide with them.
pub const STRUCTURE_ID_BASE: u32 = 1000;
/// Instance id of the floor.
pub const FLOOR_ID: u32 = STRUCTURE_ID_BASE;
/// Instance id of the ceiling.
pub const CEILING_ID: u32 = STRUCTURE_ID_BASE + 1;
/// Wall `i` has id `WALL_ID_BASE + i`.
pub const WALL_ID_BASE: u32 = STRUCTURE_ID_BASE + 2;

/// A wall plane: points p in the room satisfy `normal . p >= offset`; the normal points into
/// the room. `tangent` runs along the wall (right-handed with the normal and z).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Wall {
    /// Position in `Room::walls` (south, east, north, west).
    pub index: usize,
    /// Instance id ([`WALL_ID_BASE`] + `index`).
    pub id: u32,
    /// Inward unit normal (horizontal).
    pub normal: [f64; 3],
    /// Plane offset (metres): see the type's docs.
    pub offset: f64,
    /// Unit direction along the wall.
    pub tangent: [f64; 3],
    /// Centre of the wall's footprint segment (z = 0).
    pub center: [f64; 3],
    /// Length along `tangent` (metres).
    pub length: f64,
}

impl Wall {
    /// Signed distance of a point from the wall plane (positive inside the room).
    pub fn distance(&self, p: [f64; 3]) -> f64 {
        self.normal[0] * p[0] + self.normal[1] * p[1] + self.normal[2] * p[2] - self.offset
    }

    /// Point on the wall at tangent coordinate `s`, `d` metres into the room, height `z`.
    pub fn point(&self, s: f64, d: f64, z: f64) -> [f64; 3] {
        [
            self.center[0] + self.tangent[0] * s + self.normal[0] * d,
            self.center[1] + self.tangent[1] * s + self.normal[1] * d,
            z,
        ]
    }
}

/// Room dimensions: x in [-width/2, width/2], y in [-depth/2, depth/2], z in [0, height].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Room {
    /// Extent along x (metres).
    pub width: f64,
    /// Extent along y (metres).
    pub depth: f64,
    /// Floor-to-ceiling height (metres).
    pub height: f64,
    /// The four walls, counter-clockwise seen from above: south, east, north, west.
    pub walls: Vec<Wall>,
}

/// A piece of room structure (floor, ceiling, wall) with its world-space mesh.
#[derive(Clone, Debug, PartialEq)]
pub struct Structure {
    /// Instance id ([`FLOOR_ID`], [`CEILING_ID`] or a wall's id).
    pub id: u32,
    /// `floor`, `ceiling` or `wall_<i>`.
    pub name: String,
    /// World-space mesh (the inward-facing surface).
    pub mesh: Mesh,
}

impl Room {
    /// A room of the given size (metres) centred on the origin, its four walls computed.
    pub fn new(width: f64, depth: f64, height: f64) -> Room {
        let (hw, hd) = (width / 2.0, depth / 2.0);
        // Walls counter-clockwise seen from above: south (y=-hd), east, north, west.
        let spec = [
            ([0.0, 1.0, 0.0], -hd, [0.0, -hd, 0.0], width),
            ([-1.0, 0.0, 0.0], -hw, [hw, 0.0, 0.0], depth),
            ([0.0, -1.0, 0.0], -hd, [0.0, hd, 0.0], width),
            ([1.0, 0.0, 0.0], -hw, [-hw, 0.0, 0.0], depth),
        ];
        let walls = spec
            .iter()
            .enumerate()
            .map(|(i, &(n, off, c, len))| Wall {
                index: i,
                id: WALL_ID_BASE + i as u32,
                normal: n,
                offset: off,
                // tangent = z x n: walking along +tangent keeps the room on the left.
                tangent: [-n[1], n[0], 0.0],
                center: c,
                length: len,
            })
            .collect();
        Room {
            width,
            depth,
            height,
            walls,
        }
    }

    /// Whether a point's footprint lies inside the room, `margin` metres from every wall.
    pub fn contains_xy(&self, x: f64, y: f64, margin: f64) -> bool {
        x.abs() <= self.width / 2.0 - margin && y.abs() <= self.depth / 2.0 - margin
    }

    /// World-space meshes of floor, ceiling and walls, each with its own texture.
    pub fn structure(&self, rng: &mut ChaCha8Rng, spacing: f32) -> Vec<Structure> {
        let (w, d, h) = (self.width as f32, self.depth as f32, self.height as f32);
        let (hw, hd) = (w / 2.0, d / 2.0);
        let mut out = Vec::new();
        let mut floor = MeshBuilder::new(spacing);
        let ft = Texture::random(rng, Style::Floor);
        floor.quad(
            [-hw, -hd, 0.0],
            [w, 0.0, 0.0],
            [0.0, d, 0.0],
            [0.0, 0.0, 1.0],
            (0.0, 0.0),
            &ft,
        );
        out.push(Structure {
            id: FLOOR_ID,
            name: "floor".into(),
            mesh: floor.mesh,
        });
        let mut ceil = MeshBuilder::new(spacing * 2.0);
        let ct = Texture::random(rng, Style::Ceiling);
        ceil.quad(
            [-hw, -hd, h],
            [w, 0.0, 0.0],
            [0.0, d, 0.0],
            [0.0, 0.0, -1.0],
            (0.0, 0.0),
            &ct,
        );
        out.push(Structure {
            id: CEILING_ID,
            name: "ceiling".into(),
            mesh: ceil.mesh,
        });
        // Adjacent walls share a texture family but not a palette: corners stay visible.
        for wall in &self.walls {
            let wt = Texture::random(rng, Style::Wall);
            let mut m = MeshBuilder::new(spacing);
            let l = wall.length as f32;
            let t = [wall.tangent[0] as f32, wall.tangent[1] as f32, 0.0];
            let start = wall.point(-wall.length / 2.0, 0.0, 0.0);
            let n = [wall.normal[0] as f32, wall.normal[1] as f32, 0.0];
            m.quad(
                [start[0] as f32, start[1] as f32, 0.0],
                [t[0] * l, t[1] * l, 0.0],
                [0.0, 0.0, h],
                n,
                (0.0, 0.0),
                &wt,
            );
            out.push(Structure {
                id: wall.id,
                name: format!("wall_{}", wall.index),
                mesh: m.mesh,
            });
        }
        out
    }
}
