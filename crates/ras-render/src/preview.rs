//! Cameras for preview images: a bird's-eye view over a set of posed meshes, and a camera on a
//! single asset. Pure camera math, shared by `export.previews` and `ras eval`'s overview.

use nalgebra::{Point3, Vector3};
use ras_scene::{Camera, Intrinsics, Mesh, Sim3};

/// Horizontal field of view of the preview cameras, degrees.
pub const PREVIEW_HFOV: f64 = 50.0;

/// Bounds of posed meshes (their bounding boxes' corners, posed); `None` when all are empty.
pub fn posed_bounds(objects: &[(&Mesh, Sim3)]) -> Option<([f64; 3], [f64; 3])> {
    let mut lo = [f64::MAX; 3];
    let mut hi = [f64::MIN; 3];
    for (mesh, pose) in objects {
        let Some((a, b)) = mesh.bounds() else {
            continue;
        };
        for corner in 0..8 {
            let q = Point3::new(
                if corner & 1 == 0 { a[0] } else { b[0] } as f64,
                if corner & 2 == 0 { a[1] } else { b[1] } as f64,
                if corner & 4 == 0 { a[2] } else { b[2] } as f64,
            );
            let p = pose.apply(&q);
            for (k, v) in p.iter().enumerate() {
                lo[k] = lo[k].min(*v);
                hi[k] = hi[k].max(*v);
            }
        }
    }
    (lo[0] <= hi[0]).then_some((lo, hi))
}

/// A camera looking straight down −z (image up = +y) on the box `lo..hi` of a z-up frame, far
/// enough that the whole box fits a `w` × `h` image with a margin.
pub fn birds_eye(lo: [f64; 3], hi: [f64; 3], w: u32, h: u32) -> Camera {
    let k = Intrinsics::from_fov(w, h, PREVIEW_HFOV);
    let half_x = ((hi[0] - lo[0]) / 2.0).max(1e-3);
    let half_y = ((hi[1] - lo[1]) / 2.0).max(1e-3);
    // Distance from the box's top at which each half-extent fills its half of the image.
    let dist = (half_x * k.fx / (w as f64 / 2.0)).max(half_y * k.fy / (h as f64 / 2.0)) * 1.15;
    let c = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0];
    Camera::look_at(
        k,
        Point3::new(c[0], c[1], hi[2] + dist),
        Point3::new(c[0], c[1], (lo[2] + hi[2]) / 2.0),
        Vector3::y(),
    )
}

/// A `size` × `size` camera on a mesh in its own frame (y up, +z front): from the front-right
/// and a little above, its whole bounding sphere in view. `None` for an empty mesh.
pub fn asset_camera(mesh: &Mesh, size: u32) -> Option<Camera> {
    let (a, b) = mesh.bounds()?;
    let c = Point3::new(
        (a[0] + b[0]) as f64 / 2.0,
        (a[1] + b[1]) as f64 / 2.0,
        (a[2] + b[2]) as f64 / 2.0,
    );
    let radius = (0..3)
        .map(|k| ((b[k] - a[k]) as f64 / 2.0).powi(2))
        .sum::<f64>()
        .sqrt()
        .max(1e-3);
    let dist = radius / (PREVIEW_HFOV.to_radians() / 2.0).sin() * 1.05;
    let dir = Vector3::new(0.6, 0.45, 1.0).normalize();
    Some(Camera::look_at(
        Intrinsics::from_fov(size, size, PREVIEW_HFOV),
        c + dir * dist,
        c,
        Vector3::y(),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_birds_eye_camera_sees_the_whole_box() {
        let (lo, hi) = ([-2.0, -1.0, 0.0], [3.0, 2.0, 1.0]);
        let cam = birds_eye(lo, hi, 320, 240);
        for corner in 0..8 {
            let p = Point3::new(
                if corner & 1 == 0 { lo[0] } else { hi[0] },
                if corner & 2 == 0 { lo[1] } else { hi[1] },
                if corner & 4 == 0 { lo[2] } else { hi[2] },
            );
            let q = cam.world_to_camera * p;
            assert!(q.z > 0.0, "in front");
            let k = &cam.intrinsics;
            let (u, v) = (k.fx * q.x / q.z + k.cx, k.fy * q.y / q.z + k.cy);
            assert!(
                (0.0..320.0).contains(&u) && (0.0..240.0).contains(&v),
                "{u} {v}"
            );
        }
    }
}
