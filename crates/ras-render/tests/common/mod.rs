//! Scene builders and an independent CPU ray caster shared by the integration tests.
#![allow(dead_code)]

use nalgebra::{Point3, Vector3};
use ras_scene::{Camera, Image, Intrinsics, Mesh, Sim3};
use std::sync::OnceLock;

/// One renderer for the whole test binary (tests run on parallel threads, which also
/// exercises the renderer's `Sync` contract). Fails loudly when no adapter exists: CI installs
/// lavapipe, so a missing adapter is a broken environment, not a reason to skip.
pub fn renderer() -> &'static ras_render::Renderer {
    static R: OnceLock<ras_render::Renderer> = OnceLock::new();
    R.get_or_init(|| match ras_render::Renderer::new() {
        Ok(r) => {
            eprintln!("ras-render tests use adapter: {}", r.adapter_info());
            r
        }
        Err(e) => {
            panic!("no render adapter ({e}); install mesa-vulkan-drivers + libvulkan1 (lavapipe)")
        }
    })
}

/// Axis-aligned box with one colour per face (-x, +x, -y, +y, -z, +z), outward winding,
/// no normals (so the renderer computes flat ones).
pub fn box_mesh(min: [f32; 3], max: [f32; 3], face_colors: [[f32; 3]; 6]) -> Mesh {
    let mut m = Mesh::default();
    for axis in 0..3 {
        for side in 0..2 {
            let (a1, a2) = ((axis + 1) % 3, (axis + 2) % 3);
            let fixed = if side == 0 { min[axis] } else { max[axis] };
            let corner = |s: usize, t: usize| {
                let mut p = [0.0f32; 3];
                p[axis] = fixed;
                p[a1] = if s == 0 { min[a1] } else { max[a1] };
                p[a2] = if t == 0 { min[a2] } else { max[a2] };
                p
            };
            let quad = [corner(0, 0), corner(1, 0), corner(1, 1), corner(0, 1)];
            let base = m.positions.len() as u32;
            m.positions.extend_from_slice(&quad);
            let c = face_colors[axis * 2 + side];
            m.colors.extend_from_slice(&[c; 4]);
            // (a1 x a2) = +axis for the cyclic order; flip for the min side.
            if side == 1 {
                m.indices.push([base, base + 1, base + 2]);
                m.indices.push([base, base + 2, base + 3]);
            } else {
                m.indices.push([base, base + 2, base + 1]);
                m.indices.push([base, base + 3, base + 2]);
            }
        }
    }
    m
}

pub fn uniform_box(min: [f32; 3], max: [f32; 3], c: [f32; 3]) -> Mesh {
    box_mesh(min, max, [c; 6])
}

/// The classic test cube: distinct colour per face, unit size, bottom on z = 0.
pub fn coloured_cube() -> Mesh {
    box_mesh(
        [-0.5, -0.5, 0.0],
        [0.5, 0.5, 1.0],
        [
            [0.8, 0.1, 0.1],
            [0.1, 0.8, 0.1],
            [0.1, 0.1, 0.8],
            [0.8, 0.8, 0.1],
            [0.8, 0.1, 0.8],
            [0.1, 0.8, 0.8],
        ],
    )
}

/// Horizontal square at z = 0 of half-size `h`, as a 2x2 grid so it has interior vertices.
pub fn floor_plane(h: f32, color: [f32; 3]) -> Mesh {
    let mut m = Mesh::default();
    for j in 0..3 {
        for i in 0..3 {
            m.positions
                .push([-h + h * i as f32, -h + h * j as f32, 0.0]);
            m.colors.push(color);
        }
    }
    for j in 0..2u32 {
        for i in 0..2u32 {
            let a = j * 3 + i;
            m.indices.push([a, a + 1, a + 4]);
            m.indices.push([a, a + 4, a + 3]);
        }
    }
    m.normals = vec![[0.0, 0.0, 1.0]; m.positions.len()];
    m
}

/// Vertical textured quad in the plane y = 0 facing -y, x in [-h, h], z in [0, 2h].
/// uv (0,0) at the top-left as seen from -y (x = -h, z = 2h).
pub fn textured_quad(h: f32, texture: Image) -> Mesh {
    Mesh {
        positions: vec![
            [-h, 0.0, 2.0 * h],
            [h, 0.0, 2.0 * h],
            [h, 0.0, 0.0],
            [-h, 0.0, 0.0],
        ],
        normals: vec![],
        colors: vec![],
        uvs: vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]],
        indices: vec![[0, 1, 2], [0, 2, 3]],
        texture: Some(texture),
    }
}

/// 8x8 texture, four 4x4 quadrants: red (top-left), green (top-right), blue (bottom-left),
/// white (bottom-right).
pub fn quadrant_texture() -> Image {
    let mut img = Image::new(8, 8, 3);
    for y in 0..8 {
        for x in 0..8 {
            let c: [u8; 3] = match (x < 4, y < 4) {
                (true, true) => [230, 20, 20],
                (false, true) => [20, 200, 40],
                (true, false) => [30, 40, 220],
                (false, false) => [250, 250, 250],
            };
            let i = (y * 8 + x) * 3;
            img.data[i..i + 3].copy_from_slice(&c);
        }
    }
    img
}

pub fn test_camera(width: u32, height: u32) -> Camera {
    Camera::look_at(
        Intrinsics::from_fov(width, height, 60.0),
        Point3::new(3.0, -2.5, 2.2),
        Point3::new(0.0, 0.0, 0.4),
        Vector3::z(),
    )
}

/// World-space triangles of a posed mesh.
pub fn world_triangles(mesh: &Mesh, pose: &Sim3) -> Vec<[Vector3<f64>; 3]> {
    mesh.indices
        .iter()
        .map(|t| {
            t.map(|i| {
                let p = mesh.positions[i as usize];
                pose.apply(&Point3::new(p[0] as f64, p[1] as f64, p[2] as f64))
                    .coords
            })
        })
        .collect()
}

/// Möller–Trumbore; returns the ray parameter t.
fn intersect(o: &Vector3<f64>, d: &Vector3<f64>, tri: &[Vector3<f64>; 3]) -> Option<f64> {
    let e1 = tri[1] - tri[0];
    let e2 = tri[2] - tri[0];
    let p = d.cross(&e2);
    let det = e1.dot(&p);
    if det.abs() < 1e-14 {
        return None;
    }
    let inv = 1.0 / det;
    let s = o - tri[0];
    let u = s.dot(&p) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = s.cross(&e1);
    let v = d.dot(&q) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    let t = e2.dot(&q) * inv;
    (t > 0.0).then_some(t)
}

/// Result of the CPU reference: camera z, id and |tan| of the incidence angle per pixel.
pub struct RayCast {
    pub depth: Vec<f64>,
    pub ids: Vec<u32>,
    pub slope: Vec<f64>,
}

/// Casts one ray through each pixel centre (u + 0.5, v + 0.5). The camera-space ray direction
/// has z = 1, so the ray parameter at the hit is the camera z directly.
pub fn ray_cast(objects: &[(Vec<[Vector3<f64>; 3]>, u32)], cam: &Camera) -> RayCast {
    let k = cam.intrinsics;
    let (w, h) = (k.width as usize, k.height as usize);
    let inv = cam.world_to_camera.inverse();
    let origin = cam.center().coords;
    let mut out = RayCast {
        depth: vec![0.0; w * h],
        ids: vec![0; w * h],
        slope: vec![0.0; w * h],
    };
    for y in 0..h {
        for x in 0..w {
            let dc = Vector3::new(
                (x as f64 + 0.5 - k.cx) / k.fx,
                (y as f64 + 0.5 - k.cy) / k.fy,
                1.0,
            );
            let d = inv.rotation * dc;
            let mut best = f64::INFINITY;
            for (tris, id) in objects {
                for tri in tris {
                    if let Some(t) = intersect(&origin, &d, tri) {
                        if t < best {
                            best = t;
                            let n = (tri[1] - tri[0]).cross(&(tri[2] - tri[0])).normalize();
                            let c = n.dot(&d.normalize()).abs().max(1e-3);
                            out.slope[y * w + x] = (1.0 - c * c).sqrt() / c;
                            out.ids[y * w + x] = *id;
                        }
                    }
                }
            }
            if best.is_finite() {
                out.depth[y * w + x] = best;
            }
        }
    }
    out
}

/// Pixels whose 3x3 neighbourhood has one id in `ids` (silhouette edges excluded).
pub fn interior(ids: &[u32], w: usize, h: usize) -> Vec<bool> {
    let mut out = vec![false; w * h];
    for y in 1..h - 1 {
        for x in 1..w - 1 {
            let c = ids[y * w + x];
            let mut same = true;
            for dy in 0..3 {
                for dx in 0..3 {
                    same &= ids[(y + dy - 1) * w + (x + dx - 1)] == c;
                }
            }
            out[y * w + x] = same;
        }
    }
    out
}
