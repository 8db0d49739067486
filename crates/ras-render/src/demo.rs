//! Deterministic indoor-like demo scenes for benchmarks and the `fps` example.
//!
//! They live in the library (not in the bench) so the criterion-free bench, the `fps` example
//! carried to the GPU machine and any caller comparing figures all draw exactly the same
//! geometry: a room box seen from inside plus boxes of furniture size, every face subdivided
//! so triangle counts resemble generated assets.

use nalgebra::{Point3, UnitQuaternion, Vector3};
use ras_scene::{Camera, Intrinsics, Mesh, Sim3};

/// Axis-aligned box with every face split into `n` x `n` quads (12 n² triangles), flat normals
/// (computed by the renderer), one colour.
pub fn subdivided_box(min: [f32; 3], max: [f32; 3], n: u32, color: [f32; 3]) -> Mesh {
    let n = n.max(1);
    let mut m = Mesh::default();
    for axis in 0..3 {
        for side in 0..2 {
            let (a1, a2) = ((axis + 1) % 3, (axis + 2) % 3);
            let fixed = if side == 0 { min[axis] } else { max[axis] };
            let base = m.positions.len() as u32;
            for j in 0..=n {
                for i in 0..=n {
                    let mut p = [0.0f32; 3];
                    p[axis] = fixed;
                    p[a1] = min[a1] + (max[a1] - min[a1]) * i as f32 / n as f32;
                    p[a2] = min[a2] + (max[a2] - min[a2]) * j as f32 / n as f32;
                    m.positions.push(p);
                    m.colors.push(color);
                }
            }
            for j in 0..n {
                for i in 0..n {
                    let a = base + j * (n + 1) + i;
                    let (b, c, d) = (a + 1, a + n + 2, a + n + 1);
                    if side == 1 {
                        m.indices.push([a, b, c]);
                        m.indices.push([a, c, d]);
                    } else {
                        m.indices.push([a, c, b]);
                        m.indices.push([a, d, c]);
                    }
                }
            }
        }
    }
    m
}

/// A room (6 m x 5 m x 2.8 m, floor at z = 0) and `objects` furniture boxes on a jittered grid.
///
/// With `objects = 8` the scene has about 20k triangles (room 3k, boxes 2k each). Returns
/// `(mesh, pose, id)` with ids 1 (room) and 2.. (objects).
pub fn indoor_scene(objects: usize) -> Vec<(Mesh, Sim3, u32)> {
    let mut out = vec![(
        subdivided_box([-3.0, -2.5, 0.0], [3.0, 2.5, 2.8], 16, [0.75, 0.72, 0.68]),
        Sim3::identity(),
        1,
    )];
    let cols = (objects as f64).sqrt().ceil().max(1.0) as usize;
    for k in 0..objects {
        // Cheap deterministic hash for sizes, colours and jitter.
        let h = |s: u32| {
            let x = (k as u32)
                .wrapping_mul(2654435761)
                .wrapping_add(s.wrapping_mul(40503));
            ((x ^ (x >> 13)).wrapping_mul(1274126177) >> 8) as f32 / (1u32 << 24) as f32
        };
        let (sx, sy, sz) = (0.3 + 0.5 * h(1), 0.3 + 0.5 * h(2), 0.3 + 0.9 * h(3));
        let mesh = subdivided_box(
            [-sx / 2.0, -sy / 2.0, 0.0],
            [sx / 2.0, sy / 2.0, sz],
            13,
            [0.2 + 0.7 * h(4), 0.2 + 0.7 * h(5), 0.2 + 0.7 * h(6)],
        );
        let (ci, cj) = ((k % cols) as f64, (k / cols) as f64);
        let cell_x = 5.0 / cols as f64;
        let cell_y = 4.0 / cols as f64;
        let x = -2.5 + cell_x * (ci + 0.5) + (h(7) as f64 - 0.5) * 0.3 * cell_x;
        let y = -2.0 + cell_y * (cj + 0.5) + (h(8) as f64 - 0.5) * 0.3 * cell_y;
        let pose = Sim3::new(
            1.0,
            UnitQuaternion::from_euler_angles(0.0, 0.0, h(9) as f64 * 3.0),
            Vector3::new(x, y, 0.0),
        );
        out.push((mesh, pose, k as u32 + 2));
    }
    out
}

/// `frames` cameras on an orbit inside the room at eye height, looking at the centre, as a
/// handheld walk-through would.
pub fn orbit_cameras(frames: usize, width: u32, height: u32) -> Vec<Camera> {
    let k = Intrinsics::from_fov(width, height, 70.0);
    (0..frames)
        .map(|i| {
            let a = i as f64 / frames.max(1) as f64 * std::f64::consts::TAU;
            Camera::look_at(
                k,
                Point3::new(2.3 * a.cos(), 1.9 * a.sin(), 1.5 + 0.1 * (3.0 * a).sin()),
                Point3::new(0.0, 0.0, 0.6),
                Vector3::z(),
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn indoor_scene_has_about_20k_triangles() {
        let tris: usize = indoor_scene(8)
            .iter()
            .map(|(m, _, _)| m.triangle_count())
            .sum();
        assert!((18_000..22_000).contains(&tris), "{tris}");
    }
}
