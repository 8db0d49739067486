//! The aligned objects checked against their own lifted evidence, in the room frame.
//!
//! Stage 4 fits each asset to one instance's masks in the few views around its optimal view.
//! On hard scenes with look-alike neighbours (two boxes 35 cm apart on a desk, chairs 50 cm
//! apart around a table) the fit can lock onto the neighbour: measured on held-out hard
//! synthetic scenes, a box, a chair and a chair whose instances' lifted points (every
//! observation of every merged track, lifted with depth) lay 37-63 cm from where the
//! alignment put them, on top of another object of the same category, each leaving a
//! duplicate there and a miss at its own place. The lifted points are the instance's evidence
//! from all frames, but they are noisy (depth error at edges, points of the surface behind a
//! thin object, mask bleed), so they decide only where the aligned object and its evidence
//! plainly disagree: the object's box centre is farther from the points' median, horizontally,
//! than [`OFFSET_RATIO`] times its larger horizontal extent and [`MIN_OFFSET`], and fewer than
//! [`MAX_INSIDE`] of the points fall in its box grown by a tenth on each side. Then the
//! object is moved horizontally onto the median (height, rotation and scale are kept; the
//! relation rules set its contact afterwards). On the same scenes no correctly matched object
//! meets both conditions (the closest: a 9 cm bottle whose box centre lay 9 cm from its points).

use nalgebra::Point3;
use ras_scene::Sim3;

use crate::data::{Instance, Object};
use crate::refine::apply_rules::posed_bounds;

/// Least horizontal distance (metres) between an object and its lifted points that moves it.
pub const MIN_OFFSET: f64 = 0.2;
/// Least horizontal distance, as a multiple of the object's larger horizontal extent.
pub const OFFSET_RATIO: f64 = 0.8;
/// An object holding this share of its lifted points (in its box grown by [`GROW`]) stays.
pub const MAX_INSIDE: f64 = 0.25;
/// The box is grown by this fraction of its extent on each side for [`MAX_INSIDE`].
pub const GROW: f64 = 0.1;
/// Instances with fewer lifted points than this are not judged.
const MIN_POINTS: usize = 50;

/// One object moved onto its lifted points: by how much (metres, horizontal), and why.
#[derive(Clone, Debug, PartialEq)]
pub struct Moved {
    /// The object's id.
    pub object: usize,
    /// Horizontal distance moved.
    pub distance: f64,
    /// Share of its lifted points that were in its grown box before the move.
    pub inside: f64,
}

/// Moves every object of `objects` (room frame) that plainly disagrees with its instance's
/// lifted points (world frame, taken to the room by `world_to_room`) onto them (module docs).
pub fn onto_lifted_points(
    objects: &mut [Object],
    instances: &[Instance],
    world_to_room: &Sim3,
) -> Vec<Moved> {
    let mut moved = Vec::new();
    for o in objects.iter_mut() {
        let Some(inst) = instances.iter().find(|i| i.id == o.id) else {
            continue;
        };
        if inst.points.len() < MIN_POINTS {
            continue;
        }
        let pts: Vec<Point3<f64>> = inst
            .points
            .iter()
            .map(|p| world_to_room.apply(&Point3::new(p[0] as f64, p[1] as f64, p[2] as f64)))
            .collect();
        let (lo, hi) = posed_bounds(&o.mesh, &o.pose);
        let ext = [hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]];
        let centre = [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])];
        let median = [
            median(pts.iter().map(|p| p.x)),
            median(pts.iter().map(|p| p.y)),
        ];
        let (dx, dy) = (median[0] - centre[0], median[1] - centre[1]);
        let off = dx.hypot(dy);
        let inside = pts
            .iter()
            .filter(|p| {
                (0..3).all(|k| p[k] >= lo[k] - GROW * ext[k] && p[k] <= hi[k] + GROW * ext[k])
            })
            .count() as f64
            / pts.len() as f64;
        if off <= (OFFSET_RATIO * ext[0].max(ext[1])).max(MIN_OFFSET) || inside >= MAX_INSIDE {
            continue;
        }
        tracing::info!(
            object = o.id,
            label = %o.label,
            "aligned {off:.2} m from its lifted points (median), holding {:.0}% of them: moved onto them",
            100.0 * inside
        );
        o.pose.translation.x += dx;
        o.pose.translation.y += dy;
        o.alignment = format!("{}+lifted", o.alignment);
        moved.push(Moved {
            object: o.id,
            distance: off,
            inside,
        });
    }
    moved
}

fn median(values: impl Iterator<Item = f64>) -> f64 {
    let mut v: Vec<f64> = values.collect();
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::refine::contact::test_meshes::cuboid;
    use nalgebra::{UnitQuaternion, Vector3};

    fn object(id: usize, x: f64) -> Object {
        // A 36 cm box, canonical z up here (the pose is a plain translation).
        let mesh = cuboid([-0.18, -0.18, 0.0], [0.18, 0.18, 0.3]);
        let pose = Sim3::new(1.0, UnitQuaternion::identity(), Vector3::new(x, 0.0, 0.75));
        Object {
            id,
            label: "box".into(),
            mesh,
            pose,
            initial_pose: pose,
            view_frame: 0,
            iou_history: vec![0.8],
            alignment: "visual".into(),
        }
    }

    /// Points spread over a 36 cm box's visible faces around (x, 0), with 10% strays.
    fn points(id: usize, x: f64) -> Instance {
        let mut points = Vec::new();
        for i in 0..400 {
            let (u, v) = ((i % 20) as f64 / 19.0 - 0.5, (i / 20) as f64 / 19.0);
            let p = if i % 10 == 0 {
                [x + 1.5 * u, 0.6, 0.2]
            } else {
                [x + 0.36 * u, -0.18, 0.75 + 0.3 * v]
            };
            points.push([p[0] as f32, p[1] as f32, p[2] as f32]);
        }
        Instance {
            id,
            label: "box".into(),
            track_ids: vec![id],
            observations: vec![],
            points,
        }
    }

    #[test]
    fn an_object_aligned_onto_its_neighbour_moves_onto_its_own_points() {
        // Box 1 is where its points are; box 2's points are 40 cm to its right, but the
        // alignment put it on box 1.
        let mut objects = vec![object(1, 0.0), object(2, 0.02)];
        let instances = vec![points(1, 0.0), points(2, 0.4)];
        let moved = onto_lifted_points(&mut objects, &instances, &Sim3::identity());
        assert_eq!(moved.len(), 1, "{moved:?}");
        assert_eq!(moved[0].object, 2);
        assert!(
            (objects[1].pose.translation.x - 0.4).abs() < 0.03,
            "{}",
            objects[1].pose.translation.x
        );
        assert_eq!(objects[0].pose.translation.x, 0.0, "box 1 stays");
        assert_eq!(objects[1].pose.translation.z, 0.75, "height is kept");
        assert_eq!(objects[1].alignment, "visual+lifted");
    }

    #[test]
    fn noisy_evidence_near_the_object_moves_nothing() {
        // Points 15 cm off (depth bias of a thin object's evidence): below both thresholds.
        let mut objects = vec![object(1, 0.0)];
        let before = objects[0].pose;
        let moved = onto_lifted_points(&mut objects, &[points(1, 0.15)], &Sim3::identity());
        assert!(moved.is_empty(), "{moved:?}");
        assert_eq!(objects[0].pose, before);
    }
}
