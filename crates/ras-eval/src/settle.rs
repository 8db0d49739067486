//! Rigid-body settle test (feature `physics`): drop the predicted scene into a simulator and
//! measure how far objects move. A plausible scene is already at rest, so large displacements
//! reveal floating, unsupported or interpenetrating objects that static checks may miss.
//!
//! The feature is on by default (rapier3d 0.22 adds about 3 minutes to a cold build on 2 cores
//! and a second nalgebra, 0.33). Built with `--no-default-features`, the report says the test
//! did not run (`available: false` with a note).

use crate::physical::{Mount, PhysObject, PhysicalOptions, SettleReport, MOVING_THRESHOLD};
use ras_scene::Wall;

#[cfg(not(feature = "physics"))]
pub fn settle(
    _objects: &[PhysObject],
    _mounts: &[Mount],
    _walls: &[Wall],
    opts: &PhysicalOptions,
) -> SettleReport {
    SettleReport {
        available: false,
        seconds: opts.settle_seconds,
        moving_threshold: MOVING_THRESHOLD,
        note: Some("settle test needs ras-eval's `physics` feature (rapier3d)".into()),
        ..SettleReport::default()
    }
}

/// What the colliders are, as written into the report.
#[cfg(feature = "physics")]
pub const COLLIDER: &str = "convex hull of each connected component of the posed mesh (vertices welded at 0.1 mm; at most 256 parts per object), density 1000 kg/m^3, friction 0.8";

/// Each object becomes a rigid body whose colliders are the convex hulls of its posed mesh's
/// connected components ([`crate::physical::convex_parts`]): the predicted geometry itself,
/// not a box of its canonical bbox (a generated asset's canonical frame can be a few degrees
/// off its geometry, so that box is a different solid, standing on an edge where the mesh
/// stands on its base). Objects attached to or embedded in walls are fixed (the simulator has
/// no walls to hold them; which ones is decided as for the gaps, see
/// [`crate::physical::mounts`]); the floor (z <= 0) and the prediction's walls (behind each
/// wall plane) are fixed half-spaces, as the MuJoCo export's floor and wall boxes are.
/// Gravity 9.81 m/s², 60 Hz steps; each dynamic body's centre-of-mass displacement, whole
/// rotation and tip (angle between its up direction before and after) are reported.
#[cfg(feature = "physics")]
pub fn settle(
    objects: &[PhysObject],
    mounts: &[Mount],
    walls: &[Wall],
    opts: &PhysicalOptions,
) -> SettleReport {
    use rapier3d::na::Point3 as P;
    use rapier3d::prelude::*;
    let mut rep = SettleReport {
        available: true,
        seconds: opts.settle_seconds,
        collider: COLLIDER.into(),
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
    // The floor is a half-space (z <= 0): a 100 m slab against a centimetre hull loses f32
    // precision in the polyhedral contact and pushes resting objects sideways.
    colliders.insert(
        ColliderBuilder::halfspace(Vector::z_axis())
            .friction(0.8)
            .build(),
    );
    for w in walls {
        let n = vector![w.normal[0] as f32, w.normal[1] as f32, w.normal[2] as f32];
        if n.norm() < 0.5 || !w.offset.is_finite() {
            continue;
        }
        let n = UnitVector::new_normalize(n);
        colliders.insert(
            ColliderBuilder::halfspace(n)
                .translation(n.into_inner() * w.offset as f32)
                .friction(0.8)
                .build(),
        );
    }
    let mut handles = Vec::new();
    // Bodies enter the solver in id order, so the result does not depend on list order.
    let mut order: Vec<usize> = (0..objects.len()).collect();
    order.sort_by_key(|&i| objects[i].id);
    for (o, mount) in order.iter().map(|&i| (&objects[i], &mounts[i])) {
        if o.vertices.is_empty()
            || !o
                .vertices
                .iter()
                .all(|v| v.coords.iter().all(|c| c.is_finite()))
        {
            continue;
        }
        let parts = crate::physical::convex_parts(&o.vertices, &o.triangles);
        if parts.is_empty() {
            continue;
        }
        // Body origin at the posed bbox centre, identity rotation: colliders are the posed
        // geometry relative to it.
        let c = nalgebra::Point3::new(
            0.5 * (o.min[0] + o.max[0]),
            0.5 * (o.min[1] + o.max[1]),
            0.5 * (o.min[2] + o.max[2]),
        );
        let fixed = *mount != Mount::Resting;
        let iso = Isometry::translation(c.x as f32, c.y as f32, c.z as f32);
        let body = if fixed {
            RigidBodyBuilder::fixed()
        } else {
            RigidBodyBuilder::dynamic()
        }
        .position(iso)
        .build();
        let h = bodies.insert(body);
        let n = parts.len();
        for part in &parts {
            let local: Vec<P<f32>> = part
                .iter()
                .map(|p| P::new((p.x - c.x) as f32, (p.y - c.y) as f32, (p.z - c.z) as f32))
                .collect();
            // A hull that leaves a point out by more than 1 mm or has no volume (quickhull on a
            // flat or degenerate part: a pane, a thin handle) is replaced by the part's bbox,
            // at least 2 mm thick.
            let hull = SharedShape::convex_hull(&local).filter(|sh| {
                sh.as_convex_polyhedron().is_some_and(|poly| {
                    sh.mass_properties(1.0).mass() > 0.0
                        && local.iter().all(|q| {
                            let pp = poly.project_local_point(q, true);
                            pp.is_inside || (pp.point - q).norm() < 1e-3
                        })
                })
            });
            let builder = match hull {
                Some(sh) => ColliderBuilder::new(sh),
                None => {
                    let (mut lo, mut hi) = (local[0], local[0]);
                    for p in &local {
                        for k in 0..3 {
                            lo[k] = lo[k].min(p[k]);
                            hi[k] = hi[k].max(p[k]);
                        }
                    }
                    let half = (hi - lo) * 0.5;
                    let mid = lo + half;
                    ColliderBuilder::cuboid(half.x.max(1e-3), half.y.max(1e-3), half.z.max(1e-3))
                        .translation(mid.coords)
                }
            };
            colliders.insert_with_parent(
                builder.density(1000.0).friction(0.8).build(),
                h,
                &mut bodies,
            );
        }
        if !fixed {
            handles.push((h, iso, o.id, o.label.clone(), n));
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
    let mut tip = Vec::new();
    for (h, start, id, label, parts) in &handles {
        let Some(b) = bodies.get(*h) else { continue };
        let end = b.position();
        let com = b.mass_properties().local_mprops.local_com;
        let d = f64::from((end * com - start * com).norm());
        let up = vector![0.0, 0.0, 1.0];
        let turned = end.rotation * start.rotation.inverse();
        let t = f64::from((turned * up).dot(&up).clamp(-1.0, 1.0))
            .acos()
            .to_degrees();
        disp.push(d);
        rot.push(f64::from(end.rotation.angle_to(&start.rotation)).to_degrees());
        tip.push(t);
        rep.objects.push(crate::physical::SettledObject {
            object: *id,
            label: label.clone(),
            displacement: d,
            tip_degrees: t,
            parts: *parts,
        });
    }
    rep.dynamic_bodies = disp.len();
    rep.moved_share = if disp.is_empty() {
        0.0
    } else {
        disp.iter().filter(|&&d| d > MOVING_THRESHOLD).count() as f64 / disp.len() as f64
    };
    rep.displacement = crate::physical::Stat::of(&disp);
    rep.rotation_degrees = crate::physical::Stat::of(&rot);
    rep.tip_degrees = crate::physical::Stat::of(&tip);
    rep
}
