//! Plain data shared by every crate that touches 3D: meshes, pinhole cameras, similarity
//! transforms and images, and the scene vocabulary of `scene.json` ([`scene_json`]).
//!
//! This crate has no behaviour beyond small conversions. It exists so that the renderer, the
//! geometry algorithms and the synthetic-scene generator agree on one vocabulary without
//! depending on each other or on the engine.
//!
//! Conventions (used everywhere in the project):
//! - World frame: right-handed, metres, z up, floor at z = 0.
//! - Cameras: OpenCV convention. `extrinsics` maps world to camera (x right, y down, z forward);
//!   pixel (u, v) has its centre at (u + 0.5, v + 0.5).
//! - Object canonical frame (assets): y up, -z forward... see [`CANONICAL_AXES`].

use nalgebra::{Isometry3, Matrix3, Matrix4, Point3, Rotation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

pub mod gltf;
pub mod scene_json;

pub use scene_json::{Plane, Relation, RelationKind, Room, Wall};

/// Documentation of the asset canonical frame, shared with the glTF exporter.
///
/// Assets (generated or ground truth) are expressed y-up, as glTF and SAM 3D Objects emit them:
/// +y is the object's up axis, +z its front (the side a person faces), +x its right, origin at the
/// centre of the bounding box's bottom face.
pub const CANONICAL_AXES: &str = "y-up, +z front, +x right, origin at bottom-centre of the bbox";

/// A triangle mesh with per-vertex attributes.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Mesh {
    /// Vertex positions in the mesh's own frame (for assets, the canonical frame, y up).
    pub positions: Vec<[f32; 3]>,
    /// Per-vertex normals; empty means "compute flat normals when needed".
    pub normals: Vec<[f32; 3]>,
    /// Per-vertex linear RGB in [0, 1]; empty means uniform grey.
    pub colors: Vec<[f32; 3]>,
    /// Per-vertex texture coordinates; empty unless `texture` is set.
    pub uvs: Vec<[f32; 2]>,
    /// Triangles as indices into `positions` (and the other per-vertex arrays).
    pub indices: Vec<[u32; 3]>,
    /// Optional base-colour texture (sRGB 8-bit).
    pub texture: Option<Image>,
}

impl Mesh {
    /// Number of vertices.
    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }

    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.indices.len()
    }

    /// Axis-aligned bounds `(min, max)`; `None` for an empty mesh.
    pub fn bounds(&self) -> Option<([f32; 3], [f32; 3])> {
        let first = *self.positions.first()?;
        let mut lo = first;
        let mut hi = first;
        for p in &self.positions {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        Some((lo, hi))
    }

    /// Centre of the axis-aligned bounds (the origin for an empty mesh): the pivot that
    /// rotations about "the object" use.
    pub fn bbox_center(&self) -> Point3<f64> {
        let (lo, hi) = self.bounds().unwrap_or(([0.0; 3], [0.0; 3]));
        Point3::new(
            ((lo[0] + hi[0]) / 2.0) as f64,
            ((lo[1] + hi[1]) / 2.0) as f64,
            ((lo[2] + hi[2]) / 2.0) as f64,
        )
    }

    /// Length of the bounds' diagonal (0 for an empty mesh): the object's size, in mesh units.
    pub fn bbox_diagonal(&self) -> f64 {
        let (lo, hi) = self.bounds().unwrap_or(([0.0; 3], [0.0; 3]));
        ((hi[0] - lo[0]).powi(2) + (hi[1] - lo[1]).powi(2) + (hi[2] - lo[2]).powi(2)).sqrt() as f64
    }

    /// Applies a similarity transform to positions and normals in place.
    pub fn transform(&mut self, t: &Sim3) {
        let r = t.rotation.to_rotation_matrix();
        for p in &mut self.positions {
            let q = t.apply(&Point3::new(p[0] as f64, p[1] as f64, p[2] as f64));
            *p = [q.x as f32, q.y as f32, q.z as f32];
        }
        for n in &mut self.normals {
            let m = r * Vector3::new(n[0] as f64, n[1] as f64, n[2] as f64);
            *n = [m.x as f32, m.y as f32, m.z as f32];
        }
    }

    /// Appends another mesh (attributes are padded so the result stays consistent).
    pub fn append(&mut self, other: &Mesh) {
        let base = self.positions.len() as u32;
        let had_colors = !self.colors.is_empty() || self.positions.is_empty();
        self.positions.extend_from_slice(&other.positions);
        if !other.normals.is_empty()
            && self.normals.len() + other.normals.len() == self.positions.len()
        {
            self.normals.extend_from_slice(&other.normals);
        } else {
            self.normals.clear();
        }
        if had_colors {
            if other.colors.is_empty() {
                self.colors
                    .extend(std::iter::repeat_n([0.7, 0.7, 0.7], other.positions.len()));
            } else {
                self.colors.extend_from_slice(&other.colors);
            }
        }
        self.uvs.clear();
        self.texture = None;
        self.indices.extend(
            other
                .indices
                .iter()
                .map(|t| [t[0] + base, t[1] + base, t[2] + base]),
        );
    }

    /// Total surface area (same units as positions, squared).
    pub fn area(&self) -> f64 {
        self.indices
            .iter()
            .map(|t| {
                let a = v3(self.positions[t[0] as usize]);
                let b = v3(self.positions[t[1] as usize]);
                let c = v3(self.positions[t[2] as usize]);
                0.5 * (b - a).cross(&(c - a)).norm()
            })
            .sum()
    }
}

fn v3(p: [f32; 3]) -> Vector3<f64> {
    Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64)
}

/// Pinhole intrinsics in pixels (OpenCV convention, no distortion).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Horizontal focal length, pixels.
    pub fx: f64,
    /// Vertical focal length, pixels.
    pub fy: f64,
    /// Principal point x, pixels, continuous coordinates (pixel u spans [u, u + 1)).
    pub cx: f64,
    /// Principal point y, pixels, continuous coordinates.
    pub cy: f64,
}

impl Intrinsics {
    /// Square pixels, principal point at the centre, horizontal field of view in degrees.
    pub fn from_fov(width: u32, height: u32, hfov_deg: f64) -> Self {
        let fx = (width as f64 / 2.0) / (hfov_deg.to_radians() / 2.0).tan();
        Intrinsics {
            width,
            height,
            fx,
            fy: fx,
            cx: width as f64 / 2.0,
            cy: height as f64 / 2.0,
        }
    }

    /// The 3x3 calibration matrix K.
    pub fn matrix(&self) -> Matrix3<f64> {
        Matrix3::new(self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0)
    }

    /// Rescales to a new resolution (principal point and focal lengths scale with the axes).
    pub fn scaled(&self, width: u32, height: u32) -> Self {
        let sx = width as f64 / self.width as f64;
        let sy = height as f64 / self.height as f64;
        Intrinsics {
            width,
            height,
            fx: self.fx * sx,
            fy: self.fy * sy,
            cx: self.cx * sx,
            cy: self.cy * sy,
        }
    }
}

/// A camera: intrinsics plus world-to-camera extrinsics (OpenCV).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    /// Pixel size and focal lengths.
    pub intrinsics: Intrinsics,
    /// World-to-camera rigid transform.
    pub world_to_camera: Isometry3<f64>,
}

impl Camera {
    /// Builds a camera at `eye` looking at `target` with world `up` (z up in the room frame).
    pub fn look_at(
        intrinsics: Intrinsics,
        eye: Point3<f64>,
        target: Point3<f64>,
        up: Vector3<f64>,
    ) -> Self {
        let forward = (target - eye).normalize();
        let right = forward.cross(&up).normalize();
        let down = forward.cross(&right);
        // Rows of R (world -> camera) are the camera axes expressed in world coordinates.
        let r = Matrix3::from_rows(&[right.transpose(), down.transpose(), forward.transpose()]);
        let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
        let t = -(rot * eye.coords);
        Camera {
            intrinsics,
            world_to_camera: Isometry3::from_parts(t.into(), rot),
        }
    }

    /// The camera centre in world coordinates.
    pub fn center(&self) -> Point3<f64> {
        self.world_to_camera.inverse() * Point3::origin()
    }

    /// Projects a world point; returns pixel coordinates and camera-space depth (z).
    pub fn project(&self, p: &Point3<f64>) -> (f64, f64, f64) {
        let c = self.world_to_camera * p;
        let k = &self.intrinsics;
        (k.fx * c.x / c.z + k.cx, k.fy * c.y / c.z + k.cy, c.z)
    }

    /// Lifts pixel (u, v) (continuous coordinates) at camera-space depth `z` to world space.
    pub fn unproject(&self, u: f64, v: f64, z: f64) -> Point3<f64> {
        let k = &self.intrinsics;
        let c = Point3::new((u - k.cx) / k.fx * z, (v - k.cy) / k.fy * z, z);
        self.world_to_camera.inverse() * c
    }

    /// 3x4 [R|t] as rows, the layout of `cameras.json` and of VGGT's extrinsics.
    pub fn extrinsics_3x4(&self) -> [[f64; 4]; 3] {
        let m = self.world_to_camera.to_homogeneous();
        let mut out = [[0.0; 4]; 3];
        for (r, row) in out.iter_mut().enumerate() {
            for (c, v) in row.iter_mut().enumerate() {
                *v = m[(r, c)];
            }
        }
        out
    }

    /// The inverse of [`Camera::extrinsics_3x4`]: a camera from [R|t] rows (R re-orthonormalised
    /// through a quaternion).
    pub fn from_extrinsics_3x4(intrinsics: Intrinsics, e: &[[f64; 4]; 3]) -> Self {
        let r = Matrix3::new(
            e[0][0], e[0][1], e[0][2], e[1][0], e[1][1], e[1][2], e[2][0], e[2][1], e[2][2],
        );
        let rot = UnitQuaternion::from_matrix(&r);
        Camera {
            intrinsics,
            world_to_camera: Isometry3::from_parts(
                Vector3::new(e[0][3], e[1][3], e[2][3]).into(),
                rot,
            ),
        }
    }
}

/// A similarity transform x -> s R x + t (the paper's object pose T = (s, R, t)).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Sim3 {
    /// Uniform scale s (> 0).
    pub scale: f64,
    /// Rotation R.
    pub rotation: UnitQuaternion<f64>,
    /// Translation t, in the target frame's units.
    pub translation: Vector3<f64>,
}

impl Default for Sim3 {
    fn default() -> Self {
        Self::identity()
    }
}

impl Sim3 {
    /// x -> x.
    pub fn identity() -> Self {
        Sim3 {
            scale: 1.0,
            rotation: UnitQuaternion::identity(),
            translation: Vector3::zeros(),
        }
    }

    /// `s R x + t`.
    pub fn new(scale: f64, rotation: UnitQuaternion<f64>, translation: Vector3<f64>) -> Self {
        Sim3 {
            scale,
            rotation,
            translation,
        }
    }

    /// `s R p + t`.
    pub fn apply(&self, p: &Point3<f64>) -> Point3<f64> {
        Point3::from(self.scale * (self.rotation * p.coords) + self.translation)
    }

    /// `self ∘ other`: apply `other` first.
    pub fn compose(&self, other: &Sim3) -> Sim3 {
        Sim3 {
            scale: self.scale * other.scale,
            rotation: self.rotation * other.rotation,
            translation: self.scale * (self.rotation * other.translation) + self.translation,
        }
    }

    /// The inverse similarity, x -> s⁻¹ R⁻¹ (x - t).
    pub fn inverse(&self) -> Sim3 {
        let inv_r = self.rotation.inverse();
        let inv_s = 1.0 / self.scale;
        Sim3 {
            scale: inv_s,
            rotation: inv_r,
            translation: -(inv_s * (inv_r * self.translation)),
        }
    }

    /// Homogeneous 4x4 `[sR t; 0 1]`.
    pub fn to_matrix(&self) -> Matrix4<f64> {
        let mut m = Matrix4::identity();
        let r = self.rotation.to_rotation_matrix().into_inner() * self.scale;
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&self.translation);
        m
    }
}

/// An 8-bit sRGB image, row-major, `channels` interleaved (3 = RGB, 4 = RGBA, 1 = grey).
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Image {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Channels per pixel (1, 3 or 4).
    pub channels: u8,
    /// `height * width * channels` bytes, row-major, channels interleaved.
    pub data: Vec<u8>,
}

impl Image {
    /// An all-black (all-zero) image.
    pub fn new(width: u32, height: u32, channels: u8) -> Self {
        Image {
            width,
            height,
            channels,
            data: vec![0; (width * height * channels as u32) as usize],
        }
    }

    /// The `channels` bytes of pixel (x, y); panics outside the image.
    pub fn pixel(&self, x: u32, y: u32) -> &[u8] {
        let c = self.channels as usize;
        let i = (y as usize * self.width as usize + x as usize) * c;
        &self.data[i..i + c]
    }
}

/// A dense single-channel f32 map (depth, confidence), row-major.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FloatMap {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// `height * width` values, row-major.
    pub data: Vec<f32>,
}

impl FloatMap {
    /// A map of zeros.
    pub fn new(width: u32, height: u32) -> Self {
        FloatMap {
            width,
            height,
            data: vec![0.0; (width * height) as usize],
        }
    }

    /// The value at (x, y); panics outside the map.
    pub fn get(&self, x: u32, y: u32) -> f32 {
        self.data[y as usize * self.width as usize + x as usize]
    }
}

/// A binary mask, row-major, one byte per pixel (0 or 1).
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Mask {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// `height * width` bytes, row-major, 0 or 1.
    pub data: Vec<u8>,
}

impl Mask {
    /// An empty mask (all 0).
    pub fn new(width: u32, height: u32) -> Self {
        Mask {
            width,
            height,
            data: vec![0; (width * height) as usize],
        }
    }

    /// Whether pixel (x, y) is set; panics outside the mask.
    pub fn get(&self, x: u32, y: u32) -> bool {
        self.data[y as usize * self.width as usize + x as usize] != 0
    }

    /// Pixels set.
    pub fn area(&self) -> usize {
        self.data.iter().filter(|&&v| v != 0).count()
    }

    /// Intersection over union; 0 when both are empty.
    pub fn iou(&self, other: &Mask) -> f64 {
        let (mut i, mut u) = (0usize, 0usize);
        for (a, b) in self.data.iter().zip(&other.data) {
            let (a, b) = (*a != 0, *b != 0);
            i += (a && b) as usize;
            u += (a || b) as usize;
        }
        if u == 0 {
            0.0
        } else {
            i as f64 / u as f64
        }
    }
}

/// Object files are named `id + sanitise(label)` by every exporter (`export.scene`, the sim
/// export), because labels come from models and are data, never paths.
/// A file-name-safe version of a model-produced label: lowercase ASCII letters, digits and
/// `_` only, at most 48 characters, never empty, never `.` or `..`.
pub fn sanitise(label: &str) -> String {
    let mut s: String = label
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() {
                c.to_ascii_lowercase()
            } else {
                '_'
            }
        })
        .collect::<String>()
        .split('_')
        .filter(|p| !p.is_empty())
        .collect::<Vec<_>>()
        .join("_");
    s.truncate(48);
    if s.is_empty() {
        "object".into()
    } else {
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sim3_inverse_and_compose_round_trip() {
        let t = Sim3::new(
            2.5,
            UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1),
            Vector3::new(1.0, -2.0, 0.5),
        );
        let p = Point3::new(0.3, 0.4, -0.7);
        let q = t.inverse().apply(&t.apply(&p));
        assert!((p - q).norm() < 1e-12);
        let id = t.compose(&t.inverse());
        assert!((id.scale - 1.0).abs() < 1e-12 && id.translation.norm() < 1e-12);
    }

    #[test]
    fn camera_projects_what_it_unprojects() {
        let k = Intrinsics::from_fov(640, 480, 60.0);
        let cam = Camera::look_at(
            k,
            Point3::new(3.0, 1.0, 1.5),
            Point3::new(0.0, 0.0, 0.8),
            Vector3::z(),
        );
        let p = cam.unproject(100.5, 200.25, 2.0);
        let (u, v, z) = cam.project(&p);
        assert!((u - 100.5).abs() < 1e-9 && (v - 200.25).abs() < 1e-9 && (z - 2.0).abs() < 1e-9);
        // The look-at target projects to the image centre.
        let (u, v, _) = cam.project(&Point3::new(0.0, 0.0, 0.8));
        assert!((u - 320.0).abs() < 1e-9 && (v - 240.0).abs() < 1e-9);
        // z up in the world is "up" in the image (negative v direction).
        let (_, v_up, _) = cam.project(&Point3::new(0.0, 0.0, 1.0));
        assert!(v_up < 240.0);
    }
}
