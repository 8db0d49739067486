//! Rigid-body settle test (feature `physics`): drop the predicted scene into a simulator and
//! measure how far objects move. A plausible scene is already at rest, so large displacements
//! reveal floating, unsupported or interpenetrating objects that static checks may miss.
//!
//! The feature is on by default (rapier3d 0.22 adds about 3 minutes to a cold build on 2 cores
//! and a second nalgebra, 0.33). Built with `--no-default-features`, the report says the test
//! did not run (`available: false` with a note).

use crate::physical::{Mount, PhysObject, PhysicalOptions, SettleReport, MOVING_THRESHOLD};

#[cfg(not(feature = "physics"))]
pub fn settle(_objects: &[PhysObject], _mounts: &[Mount], opts: &PhysicalOptions) -> SettleReport {
    SettleReport {
        available: false,
        seconds: opts.settle_seconds,
        moving_threshold: MOVING_THRESHOLD,
        note: Some("settle test needs ras-eval's `physics` feature (rapier3d)".into()),
        ..SettleReport::default()
    }
}

/// Each object becomes a dynamic cuboid collider of its posed canonical bbox (an exact OBB, so
/// tilted objects stay tilted); objects attached to or embedded in walls are fixed (the
/// simulator has no walls to hold them; which ones is decided as for the gaps, see
/// [`crate::physical::mounts`]); the floor is a fixed slab with its top at z = 0.
/// Gravity 9.81 m/s², 60 Hz steps; displacement of each dynamic body's centre is reported.
#[cfg(feature = "physics")]
pub fn settle(objects: &[PhysObject], mounts: &[Mount], opts: &PhysicalOptions) -> SettleReport {
    use rapier3d::na::{Quaternion, UnitQuaternion};
    use rapier3d::prelude::*;
    let mut rep = SettleReport {
        available: true,
        seconds: opts.settle_seconds,
        moving_threshold: MOVING_THRESHOLD,
        ..SettleReport::default()
    };
    if !opts.settle {
        rep.available = false;
        rep.note = Some("settle test disabled by options".into());
        return rep;
    }
    let mut bodies = RigidBodySet::new();
    let mut colliders = ColliderSet::new();
    colliders.insert(
        ColliderBuilder::cuboid(100.0, 100.0, 0.5)
            .translation(vector![0.0, 0.0, -0.5])
            .build(),
    );
    let mut handles = Vec::new();
    // Bodies enter the solver in id order, so the result does not depend on list order.
    let mut order: Vec<usize> = (0..objects.len()).collect();
    order.sort_by_key(|&i| objects[i].id);
    for (o, mount) in order.iter().map(|&i| (&objects[i], &mounts[i])) {
        let half: Vec<f64> = (0..3)
            .map(|k| 0.5 * o.pose.scale * (o.canonical_max[k] - o.canonical_min[k]))
            .collect();
        let c_local = ::nalgebra::Point3::new(
            0.5 * (o.canonical_min[0] + o.canonical_max[0]),
            0.5 * (o.canonical_min[1] + o.canonical_max[1]),
            0.5 * (o.canonical_min[2] + o.canonical_max[2]),
        );
        let c = o.pose.apply(&c_local);
        let q = o.pose.rotation;
        if !(c.coords.iter().all(|v| v.is_finite()) && half.iter().all(|h| h.is_finite())) {
            continue;
        }
        let fixed = *mount != Mount::Resting;
        let rot = UnitQuaternion::from_quaternion(Quaternion::new(
            q.w as f32, q.i as f32, q.j as f32, q.k as f32,
        ));
        let iso = Isometry::from_parts(Translation::new(c.x as f32, c.y as f32, c.z as f32), rot);
        let body = if fixed {
            RigidBodyBuilder::fixed()
        } else {
            RigidBodyBuilder::dynamic()
        }
        .position(iso)
        .build();
        let h = bodies.insert(body);
        let hx = |k: usize| (half[k] as f32).max(1e-3);
        colliders.insert_with_parent(
            ColliderBuilder::cuboid(hx(0), hx(1), hx(2))
                .friction(0.8)
                .build(),
            h,
            &mut bodies,
        );
        if !fixed {
            handles.push((h, iso));
        }
    }
    let gravity = vector![0.0, 0.0, -9.81];
    let params = IntegrationParameters::default();
    let mut pipeline = PhysicsPipeline::new();
    let mut islands = IslandManager::new();
    let mut broad = DefaultBroadPhase::new();
    let mut narrow = NarrowPhase::new();
    let mut impulse = ImpulseJointSet::new();
    let mut multibody = MultibodyJointSet::new();
    let mut ccd = CCDSolver::new();
    let mut query = QueryPipeline::new();
    let steps = (opts.settle_seconds / f64::from(params.dt)).round() as usize;
    for _ in 0..steps {
        pipeline.step(
            &gravity,
            &params,
            &mut islands,
            &mut broad,
            &mut narrow,
            &mut bodies,
            &mut colliders,
            &mut impulse,
            &mut multibody,
            &mut ccd,
            Some(&mut query),
            &(),
            &(),
        );
    }
    let mut disp = Vec::new();
    let mut rot = Vec::new();
    for (h, start) in &handles {
        let Some(b) = bodies.get(*h) else { continue };
        let end = b.position();
        disp.push(f64::from(
            (end.translation.vector - start.translation.vector).norm(),
        ));
        rot.push(f64::from(end.rotation.angle_to(&start.rotation)).to_degrees());
    }
    rep.dynamic_bodies = disp.len();
    rep.moved_share = if disp.is_empty() {
        0.0
    } else {
        disp.iter().filter(|&&d| d > MOVING_THRESHOLD).count() as f64 / disp.len() as f64
    };
    rep.displacement = crate::physical::Stat::of(&disp);
    rep.rotation_degrees = crate::physical::Stat::of(&rot);
    rep
}
