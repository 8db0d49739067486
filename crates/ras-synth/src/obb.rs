//! World-space oriented boxes for z-rotated objects, and their interpenetration test.
//!
//! All synthetic objects rotate about world z only, so a world box is a rotated footprint
//! rectangle times a z interval; the separating-axis test then needs just the two footprint
//! axes of each box plus z.

use nalgebra::{UnitQuaternion, Vector3};
use ras_scene::Sim3;
use serde::{Deserialize, Serialize};

/// Axis-aligned box `(min, max)`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Aabb {
    /// Lower corner.
    pub min: [f64; 3],
    /// Upper corner.
    pub max: [f64; 3],
}

/// A z-rotated box: footprint centre, half extents along its two footprint axes, z range.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Obb {
    /// Footprint centre (world xy, metres).
    pub center: [f64; 2],
    /// Half extents along `axes[0]` and `axes[1]` (metres).
    pub half: [f64; 2],
    /// Unit footprint axes (world xy) matching `half`.
    pub axes: [[f64; 2]; 2],
    /// World z range `[bottom, top]` (metres).
    pub z: [f64; 2],
}

/// Canonical (y-up, +z front) to world (z-up) rotation with the object's front facing
/// `(sin yaw, -cos yaw)`: yaw 0 faces -y.
pub fn canonical_rotation(yaw: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2)
}

/// Yaw that makes an object's front face the horizontal direction `(fx, fy)`.
pub fn yaw_facing(fx: f64, fy: f64) -> f64 {
    fx.atan2(-fy)
}

/// Pose placing the canonical origin (bottom-centre) at `t` with the given yaw and scale.
pub fn pose(yaw: f64, scale: f64, t: [f64; 3]) -> Sim3 {
    Sim3::new(
        scale,
        canonical_rotation(yaw),
        Vector3::new(t[0], t[1], t[2]),
    )
}

impl Obb {
    /// World box of canonical bbox `cb` under a z-rotation pose built by [`pose`].
    pub fn from_pose(cb: &Aabb, pose: &Sim3) -> Obb {
        let s = pose.scale;
        let ex = pose.rotation * Vector3::x();
        let ey = pose.rotation * -Vector3::z();
        let cc = Vector3::new(
            (cb.min[0] + cb.max[0]) / 2.0,
            (cb.min[1] + cb.max[1]) / 2.0,
            (cb.min[2] + cb.max[2]) / 2.0,
        );
        let c = pose.translation + s * (pose.rotation * cc);
        let e = |v: Vector3<f64>| {
            let n = (v.x * v.x + v.y * v.y).sqrt();
            [v.x / n, v.y / n]
        };
        Obb {
            center: [c.x, c.y],
            half: [
                s * (cb.max[0] - cb.min[0]) / 2.0,
                s * (cb.max[2] - cb.min[2]) / 2.0,
            ],
            axes: [e(ex), e(ey)],
            z: [
                pose.translation.z + s * cb.min[1],
                pose.translation.z + s * cb.max[1],
            ],
        }
    }

    fn radius(&self, n: [f64; 2]) -> f64 {
        (0..2)
            .map(|k| self.half[k] * (self.axes[k][0] * n[0] + self.axes[k][1] * n[1]).abs())
            .sum()
    }

    /// Penetration depth along the least-overlapping axis; <= 0 means separated (or touching).
    pub fn penetration(&self, o: &Obb) -> f64 {
        let d = [o.center[0] - self.center[0], o.center[1] - self.center[1]];
        let mut pen = self.z[1].min(o.z[1]) - self.z[0].max(o.z[0]);
        for n in self.axes.iter().chain(o.axes.iter()) {
            let sep = (d[0] * n[0] + d[1] * n[1]).abs();
            pen = pen.min(self.radius(*n) + o.radius(*n) - sep);
        }
        pen
    }

    /// Footprint penetration only (ignores z): used for the walking-space check.
    pub fn footprint_distance(&self, x: f64, y: f64) -> f64 {
        let d = [x - self.center[0], y - self.center[1]];
        let mut out = 0.0f64;
        for k in 0..2 {
            let p = (d[0] * self.axes[k][0] + d[1] * self.axes[k][1]).abs() - self.half[k];
            out += p.max(0.0).powi(2);
        }
        out.sqrt()
    }

    /// World AABB of this box.
    pub fn aabb(&self) -> Aabb {
        let rx = self.radius([1.0, 0.0]);
        let ry = self.radius([0.0, 1.0]);
        Aabb {
            min: [self.center[0] - rx, self.center[1] - ry, self.z[0]],
            max: [self.center[0] + rx, self.center[1] + ry, self.z[1]],
        }
    }
}
