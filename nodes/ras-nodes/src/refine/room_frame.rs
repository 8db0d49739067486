//! `refine.room_frame`: the gravity-aligned room frame — floor plane at z = 0, z up, walls
//! axis-aligned — estimated from the geometry's points.
//!
//! Up starts from the cameras (a handheld camera is held roughly level: the mean of their
//! image-up axes), the floor is a RANSAC plane among the lowest points, the wall directions are
//! the yaw that minimises the area of the points' floor-plane bounding box, and walls sit at the
//! 1st/99th percentiles of the points along those axes. Geometry models report an arbitrary
//! scale; `camera_height` (the typical eye height of a handheld capture) is the scale source,
//! or set it to 0 to keep the model's units.

use nalgebra::{Matrix3, Point3, Rotation3, UnitQuaternion, Vector3};
use ras_engine::{
    Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs, ParamKind, PortType,
};
use ras_geometry::plane::{fit_plane_ransac, PlaneParams};
use ras_scene::Sim3;

use crate::data::{input, Geometry, Plane, PortData, Room};

/// The `refine.room_frame` node type: floor, gravity, wall yaw and metric scale (module docs).
pub struct RoomFrame(NodeManifest);

impl RoomFrame {
    /// The node type with its manifest (ports, params), for the registry.
    pub fn new() -> Self {
        RoomFrame(
            NodeManifest::new("refine.room_frame", "1", "Estimates the gravity-aligned room frame (floor z = 0, z up, walls axis-aligned) from geometry.")
                .input("geometry", PortType::Geometry, "depth and cameras")
                .output("room", PortType::Json, "room frame (see the Room schema)")
                .param("camera_height", ParamKind::Float { min: Some(0.0), max: None }, Some(serde_json::json!(1.55)), "metres of the median camera above the floor (scale source; 0 = keep model units)")
                .param("pixel_stride", ParamKind::Int { min: Some(1), max: None }, Some(serde_json::json!(8)), "pixel subsampling"),
        )
    }
}

impl Default for RoomFrame {
    fn default() -> Self {
        Self::new()
    }
}

fn percentile(v: &mut [f64], q: f64) -> f64 {
    let k = ((v.len() - 1) as f64 * q).round() as usize;
    *v.select_nth_unstable_by(k, f64::total_cmp).1
}

/// Positions of the two walls along one axis.
///
/// An extreme percentile alone is biased outwards by depth noise (the noisiest wall points are
/// the most extreme), and the median of a band inside it is biased inwards by whatever stands
/// against the wall (shelf fronts, frames, paintings). A wall is the largest surface at that
/// end of the room, so it is the densest slab there: the mode of a fine histogram of the band,
/// refined by the median of the points within a few bins of it.
fn wall_pair(v: &mut [f64]) -> (f64, f64) {
    let lo = percentile(v, 0.01);
    let hi = percentile(v, 0.99);
    let band = 0.04 * (hi - lo);
    let near_lo: Vec<f64> = v
        .iter()
        .copied()
        .filter(|x| *x >= lo - band && *x <= lo + band)
        .collect();
    let near_hi: Vec<f64> = v
        .iter()
        .copied()
        .filter(|x| *x >= hi - band && *x <= hi + band)
        .collect();
    let bin = (hi - lo) / 500.0;
    (
        densest_slab(near_lo, lo - band, bin).unwrap_or(lo),
        densest_slab(near_hi, hi - band, bin).unwrap_or(hi),
    )
}

/// Median of the points within 3 bins of the fullest 3-bin window of a histogram starting at
/// `start`; `None` without points.
fn densest_slab(mut pts: Vec<f64>, start: f64, bin: f64) -> Option<f64> {
    if pts.is_empty() || bin.is_nan() || bin <= 0.0 {
        return None;
    }
    let idx = |x: f64| ((x - start) / bin).floor().max(0.0) as usize;
    let n = pts.iter().map(|x| idx(*x)).max().unwrap_or(0) + 1;
    let mut hist = vec![0usize; n];
    for x in &pts {
        hist[idx(*x)] += 1;
    }
    let window = |i: usize| {
        hist[i.saturating_sub(1)..(i + 2).min(n)]
            .iter()
            .sum::<usize>()
    };
    let peak = (0..n).max_by_key(|&i| (window(i), std::cmp::Reverse(i)))?;
    let centre = start + (peak as f64 + 0.5) * bin;
    pts.retain(|x| (x - centre).abs() <= 3.0 * bin);
    (!pts.is_empty()).then(|| percentile(&mut pts, 0.5))
}

/// The room frame of `g`'s points (every `stride`-th pixel), scaled so the median camera height is `camera_height` metres (0 keeps model units); fails with too few points.
pub fn estimate(g: &Geometry, stride: u32, camera_height: f64) -> Result<Room, NodeError> {
    let mut pts: Vec<Point3<f64>> = Vec::new();
    for s in 0..g.frames.len() {
        let (w, h) = (g.depth[s].width, g.depth[s].height);
        for y in (0..h).step_by(stride as usize) {
            for x in (0..w).step_by(stride as usize) {
                if let Some(p) = g.lift(s, x, y) {
                    pts.push(p);
                }
            }
        }
    }
    // Percentiles and the yaw search do not need every point; 20k keep them well inside 1%.
    let keep = (pts.len() / 20_000).max(1);
    let pts: Vec<Point3<f64>> = pts.into_iter().step_by(keep).collect();
    if pts.len() < 100 {
        return Err(NodeError::input(
            "geometry",
            "too few valid points to find the floor",
        ));
    }
    let mut up = Vector3::zeros();
    for c in &g.cameras {
        up += c.world_to_camera.rotation.inverse() * Vector3::new(0.0, -1.0, 0.0);
    }
    let up0 = up.normalize();
    let mut heights: Vec<f64> = pts.iter().map(|p| p.coords.dot(&up0)).collect();
    let h20 = percentile(&mut heights.clone(), 0.2);
    let extent = percentile(&mut heights.clone(), 0.98) - percentile(&mut heights, 0.02);
    let low: Vec<Point3<f32>> = pts
        .iter()
        .filter(|p| p.coords.dot(&up0) <= h20)
        .map(|p| p.cast::<f32>())
        .collect();
    let fit = fit_plane_ransac(
        &low,
        &PlaneParams {
            threshold: (0.01 * extent).max(1e-6),
            ..PlaneParams::default()
        },
    )
    .ok();
    let (mut n, mut d, inliers) = match fit {
        Some(f) if f.normal.dot(&up0).abs() > 0.8 => {
            (f.normal, f.offset, f.inliers.iter().filter(|b| **b).count())
        }
        _ => {
            let mut hs: Vec<f64> = pts.iter().map(|p| p.coords.dot(&up0)).collect();
            (up0, -percentile(&mut hs, 0.02), 0)
        }
    };
    if n.dot(&up0) < 0.0 {
        n = -n;
        d = -d;
    }
    // Plane: n·p + d = 0, so height above floor = n·p + d.
    let e1 = {
        let a = if n.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        };
        (a - n * a.dot(&n)).normalize()
    };
    let e2 = n.cross(&e1);
    let flat: Vec<(f64, f64)> = pts
        .iter()
        .map(|p| (p.coords.dot(&e1), p.coords.dot(&e2)))
        .collect();
    let mut best = (f64::MAX, 0.0);
    let flat: Vec<(f64, f64)> = flat
        .into_iter()
        .step_by((pts.len() / 5000).max(1))
        .collect();
    for k in 0..180 {
        let th = (k as f64 * 0.5).to_radians();
        let (c, s) = (th.cos(), th.sin());
        let mut xs: Vec<f64> = flat.iter().map(|(u, v)| c * u + s * v).collect();
        let mut ys: Vec<f64> = flat.iter().map(|(u, v)| -s * u + c * v).collect();
        let area = (percentile(&mut xs, 0.98) - percentile(&mut xs.clone(), 0.02))
            * (percentile(&mut ys, 0.98) - percentile(&mut ys.clone(), 0.02));
        if area < best.0 {
            best = (area, th);
        }
    }
    let (c, s) = (best.1.cos(), best.1.sin());
    let ax = e1 * c + e2 * s;
    let ay = n.cross(&ax);
    // Rotation taking world to room axes: rows are the room axes in world coordinates.
    let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
        Matrix3::from_rows(&[ax.transpose(), ay.transpose(), n.transpose()]),
    ));
    let mut xs: Vec<f64> = pts.iter().map(|p| p.coords.dot(&ax)).collect();
    let mut ys: Vec<f64> = pts.iter().map(|p| p.coords.dot(&ay)).collect();
    let (x0, x1) = wall_pair(&mut xs);
    let (y0, y1) = wall_pair(&mut ys);
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    let mut cam_h: Vec<f64> = g
        .cameras
        .iter()
        .map(|cam| cam.center().coords.dot(&n) + d)
        .collect();
    let median_h = percentile(&mut cam_h, 0.5);
    let scale = if camera_height > 0.0 && median_h > 1e-9 {
        camera_height / median_h
    } else {
        1.0
    };
    // room = scale * (rot * p - (cx, cy, -d)).
    let world_to_room = Sim3::new(scale, rot, -scale * Vector3::new(cx, cy, -d));
    let (hx, hy) = (scale * (x1 - x0) / 2.0, scale * (y1 - y0) / 2.0);
    let walls = vec![
        Plane {
            normal: [1.0, 0.0, 0.0],
            offset: -hx,
        },
        Plane {
            normal: [-1.0, 0.0, 0.0],
            offset: -hx,
        },
        Plane {
            normal: [0.0, 1.0, 0.0],
            offset: -hy,
        },
        Plane {
            normal: [0.0, -1.0, 0.0],
            offset: -hy,
        },
    ];
    Ok(Room {
        world_to_room,
        walls,
        metric_scale: scale,
        floor_inliers: inliers,
    })
}

impl Node for RoomFrame {
    fn manifest(&self) -> &NodeManifest {
        &self.0
    }

    fn run(&self, ctx: &NodeContext<'_>, inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        let g: Geometry = input(inputs, "geometry")?;
        let room = estimate(
            &g,
            ctx.params.usize("pixel_stride")? as u32,
            ctx.params.f64("camera_height")?,
        )?;
        Ok(NodeOutputs::new().with("room", room.to_value()))
    }
}

#[cfg(test)]
mod wall_tests {
    use super::*;

    #[test]
    fn walls_sit_on_the_densest_slab_not_on_what_stands_against_them() {
        // A 4 m room along x: walls at -2 and +2 (3000 points each, ±5 mm noise), the floor
        // and other surfaces in between, a shelf front 12 cm inside the +2 wall (1500 points)
        // and a few far outliers.
        let mut v = Vec::new();
        let noise = |i: usize| ((i * 7919) % 101) as f64 / 100.0 * 0.01 - 0.005;
        for i in 0..3000 {
            v.push(-2.0 + noise(i));
            v.push(2.0 + noise(i + 1));
        }
        for i in 0..1500 {
            v.push(1.88 + noise(i + 2));
        }
        for i in 0..20000 {
            v.push(-1.9 + 3.8 * (i as f64 / 20000.0));
        }
        v.extend([2.3, 2.4, -2.35]);
        let (a, b) = wall_pair(&mut v);
        assert!((a + 2.0).abs() < 0.003, "{a}");
        assert!((b - 2.0).abs() < 0.003, "{b}");
    }
}
