//! Plausibility checks on crafted scenes with known answers.

use nalgebra::{Point3, Vector3};
use ras_eval::physical::{
    bbox_overlap_depth, evaluate_physical, Mount, PhysObject, PhysicalOptions,
};
use ras_eval::prediction::Wall;
use ras_eval::sampling::sample_meshes;
use ras_scene::{Mesh, Sim3};

/// Axis-aligned box mesh [lo, hi] with outward (counter-clockwise) winding.
fn cuboid(lo: [f32; 3], hi: [f32; 3]) -> Mesh {
    let p = |i: usize| {
        [
            if i & 1 == 0 { lo[0] } else { hi[0] },
            if i & 2 == 0 { lo[1] } else { hi[1] },
            if i & 4 == 0 { lo[2] } else { hi[2] },
        ]
    };
    Mesh {
        positions: (0..8).map(p).collect(),
        indices: vec![
            [0, 2, 1],
            [1, 2, 3], // z-
            [4, 5, 6],
            [5, 7, 6], // z+
            [0, 1, 4],
            [1, 5, 4], // y-
            [2, 6, 3],
            [3, 6, 7], // y+
            [0, 4, 2],
            [2, 4, 6], // x-
            [1, 3, 5],
            [3, 7, 5], // x+
        ],
        ..Mesh::default()
    }
}

fn object(id: u64, lo: [f32; 3], hi: [f32; 3]) -> PhysObject {
    let m = cuboid(lo, hi);
    let bounds = m.bounds().unwrap();
    posed(id, &m, Sim3::identity(), bounds)
}

/// `mesh` (room frame) as an object with the given canonical pose and canonical bbox.
fn posed(id: u64, m: &Mesh, pose: Sim3, canonical: ([f32; 3], [f32; 3])) -> PhysObject {
    let samples = sample_meshes(std::slice::from_ref(m), 20_000, id).unwrap();
    let (a, b) = m.bounds().unwrap();
    PhysObject {
        id,
        label: format!("obj{id}"),
        pose,
        canonical_min: canonical.0.map(f64::from),
        canonical_max: canonical.1.map(f64::from),
        min: a.map(f64::from),
        max: b.map(f64::from),
        samples,
        vertices: m
            .positions
            .iter()
            .map(|p| Point3::new(p[0] as f64, p[1] as f64, p[2] as f64))
            .collect(),
        triangles: m.indices.clone(),
    }
}

/// Several boxes as one mesh (separate components), optionally with every corner repeated per
/// triangle, as flat-shaded meshes store them.
fn boxes(parts: &[([f32; 3], [f32; 3])], unwelded: bool) -> Mesh {
    let mut out = Mesh::default();
    for (lo, hi) in parts {
        let c = cuboid(*lo, *hi);
        for t in &c.indices {
            if unwelded {
                let base = out.positions.len() as u32;
                for &k in t {
                    out.positions.push(c.positions[k as usize]);
                }
                out.indices.push([base, base + 1, base + 2]);
            } else {
                let base = out.positions.len() as u32;
                out.indices.push(t.map(|k| k + base));
            }
        }
        if !unwelded {
            out.positions.extend_from_slice(&c.positions);
        }
    }
    out
}

fn resting(n: usize) -> Vec<Mount> {
    vec![Mount::Resting; n]
}

#[test]
fn crafted_floating_and_penetrating_objects() {
    // Table 1 m³ on the floor; box 2 floats 0.1 m above the table; box 3 on the floor
    // penetrates the table by 0.2 m along x; box 4 sinks 0.05 m through the floor and 0.3 m
    // through the wall x >= -2.
    let objs = vec![
        object(1, [0.0, 0.0, 0.0], [1.0, 1.0, 1.0]),
        object(2, [0.2, 0.2, 1.1], [0.6, 0.6, 1.3]),
        object(3, [0.8, 0.0, 0.0], [1.8, 1.0, 1.0]),
        object(4, [-2.3, 0.0, -0.05], [-1.5, 0.5, 0.5]),
    ];
    let walls = vec![Wall {
        normal: [1.0, 0.0, 0.0],
        offset: -2.0,
    }];
    let r = evaluate_physical(&objs, &resting(4), &walls, &PhysicalOptions::default());
    assert!(
        (r.floating_gap.max - 0.1).abs() < 1e-6,
        "{:?}",
        r.support_gaps
    );
    assert!((r.floating_gap.mean - 0.1 / 4.0).abs() < 1e-6);
    assert!((r.sinking_depth.max - 0.05).abs() < 1e-6);
    assert!((r.floor_penetration.max - 0.05).abs() < 1e-6);
    assert!((r.wall_penetration.max - 0.3).abs() < 1e-6);
    // Identity poses leave canonical up (+y) horizontal: 90° from gravity.
    assert!((r.canonical_tilt_degrees.max - 90.0).abs() < 1e-6);
    // One penetrating pair (1, 3): depth 0.2 m (box 3's face at x = 0.8 is 0.2 m behind the
    // table's face at x = 1; the distance is to the triangles, so no sampling noise).
    assert_eq!(r.penetrating_pairs.len(), 1, "{:?}", r.penetrating_pairs);
    let p = &r.penetrating_pairs[0];
    assert_eq!((p.a, p.b), (1, 3));
    assert!((p.depth - 0.2).abs() < 1e-3, "{p:?}");
    assert!((bbox_overlap_depth(&objs[0], &objs[2]) - 0.2).abs() < 1e-6);
    // Resting contact (box 2 on the table would be 0 gap) is not penetration.
    let touching = vec![objs[0].clone(), object(5, [0.2, 0.2, 1.0], [0.6, 0.6, 1.2])];
    let r = evaluate_physical(&touching, &resting(2), &[], &PhysicalOptions::default());
    assert!(r.penetrating_pairs.is_empty(), "{:?}", r.penetrating_pairs);
    assert!(r.floating_gap.max.abs() < 1e-6);
}

#[test]
fn contact_on_a_sparsely_sampled_top_is_not_deep_interpenetration() {
    // A 3 m x 3 m table top and a book lying 2 mm into it, sampled as the fast evaluation
    // samples (3000 per object: about 5 cm apart on the top). The depth is to the table's
    // triangles, so the book is 2 mm in, not "one sample spacing" in.
    let sparse = |id: u64, lo: [f32; 3], hi: [f32; 3]| {
        let mut o = object(id, lo, hi);
        o.samples = sample_meshes(&[cuboid(lo, hi)], 3_000, id).unwrap();
        o
    };
    let objs = vec![
        sparse(1, [0.0, 0.0, 0.0], [3.0, 3.0, 0.8]),
        sparse(2, [1.0, 1.2, 0.798], [1.2, 1.5, 0.83]),
    ];
    let opts = PhysicalOptions {
        contact_tolerance: 0.001,
        ..PhysicalOptions::default()
    };
    let r = evaluate_physical(&objs, &resting(2), &[], &opts);
    assert_eq!(r.penetrating_pairs.len(), 1, "{:?}", r.penetrating_pairs);
    let depth = r.penetrating_pairs[0].depth;
    assert!((depth - 0.002).abs() < 5e-4, "depth {depth}");
}

#[test]
fn tilt_of_a_rotated_upright_object() {
    let mut o = object(1, [0.0, 0.0, 0.0], [1.0, 1.0, 1.0]);
    // Canonical up is +y; a pose mapping y to z is upright, 10° more is tilted by 10°.
    let upright = nalgebra::UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 90f64.to_radians());
    let extra = nalgebra::UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 10f64.to_radians());
    o.pose = Sim3::new(1.0, extra * upright, Vector3::zeros());
    let r = evaluate_physical(&[o], &resting(1), &[], &PhysicalOptions::default());
    assert!(
        (r.canonical_tilt_degrees.max - 10.0).abs() < 1e-6,
        "{:?}",
        r.canonical_tilts
    );
}

#[cfg(feature = "physics")]
#[test]
fn settle_test_moves_a_floating_box_by_its_gap() {
    use ras_eval::settle::settle;
    // Canonical y-up box, posed upright (+y to +z) on the floor, and a copy 0.4 m up.
    let upright = nalgebra::UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 90f64.to_radians());
    let canonical = ([-0.25, 0.0, -0.25], [0.25, 0.5, 0.25]);
    let at = |id: u64, t: Vector3<f64>| {
        let pose = Sim3::new(1.0, upright, t);
        let mut m = cuboid(canonical.0, canonical.1);
        m.transform(&pose);
        posed(id, &m, pose, canonical)
    };
    let resting = at(1, Vector3::zeros());
    let floating = at(2, Vector3::new(3.0, 0.0, 0.4));
    let opts = PhysicalOptions {
        settle_seconds: 1.5,
        ..PhysicalOptions::default()
    };
    let r = settle(
        std::slice::from_ref(&resting),
        &[Mount::Resting],
        &[],
        &opts,
    );
    assert!(r.available && r.displacement.max < 0.01, "{r:?}");
    let r = settle(&[resting, floating], &[Mount::Resting; 2], &[], &opts);
    assert!((r.displacement.max - 0.4).abs() < 0.03, "{r:?}");
    assert!(r.tip_degrees.max < 1.0, "{r:?}");
    // Walls are solid: a box pushed 5 cm through the wall x >= 3.2 is pushed back out.
    let wall = Wall {
        normal: [-1.0, 0.0, 0.0],
        offset: -3.2,
    };
    let mut through = at(3, Vector3::new(3.0, 0.0, 0.0));
    through.label = "through".into();
    let r = settle(
        std::slice::from_ref(&through),
        &[Mount::Resting],
        &[],
        &opts,
    );
    assert!(r.displacement.max < 0.01, "no wall, no push: {r:?}");
    let r = settle(&[through], &[Mount::Resting], &[wall], &opts);
    assert!(r.displacement.max > 0.04, "{r:?}");
}

#[test]
fn convex_parts_are_the_welded_components() {
    let legs_and_top = [
        ([0.0, 0.0, 0.0], [0.05, 0.05, 0.7]),
        ([0.95, 0.0, 0.0], [1.0, 0.05, 0.7]),
        ([-0.02, -0.02, 0.7], [1.02, 0.07, 0.75]),
    ];
    for unwelded in [false, true] {
        let m = boxes(&legs_and_top, unwelded);
        let o = object_of(&m);
        let parts = ras_eval::physical::convex_parts(&o.vertices, &o.triangles);
        // The legs touch the overhanging top but share no vertex: three parts, eight
        // corners each once welded.
        assert_eq!(parts.len(), 3, "unwelded {unwelded}");
        assert!(
            parts.iter().all(|p| p.len() == 8),
            "{:?}",
            parts.iter().map(Vec::len).collect::<Vec<_>>()
        );
    }
}

fn object_of(m: &Mesh) -> PhysObject {
    posed(1, m, Sim3::identity(), ([0.0; 3], [1.0; 3]))
}

/// The settle test collides the mesh, not a box of its canonical bbox: a slab whose asset frame
/// is 8° off its geometry, lying flat on its base, stays put, although its canonical tilt is 8°
/// and a box of its canonical bbox would stand on an edge.
#[cfg(feature = "physics")]
#[test]
fn settle_collides_the_mesh_not_the_canonical_box() {
    use ras_eval::settle::settle;
    let slab = cuboid([-0.4, -0.3, 0.0], [0.4, 0.3, 0.2]);
    // Canonical frame: y up, rotated 8° about x against the geometry.
    let upright = nalgebra::UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 90f64.to_radians());
    let off = nalgebra::UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 8f64.to_radians());
    let pose = Sim3::new(1.0, off * upright, Vector3::zeros());
    let o = posed(1, &slab, pose, ([-0.45, 0.0, -0.35], [0.45, 0.25, 0.35]));
    let opts = PhysicalOptions {
        settle_seconds: 1.5,
        ..PhysicalOptions::default()
    };
    let p = evaluate_physical(std::slice::from_ref(&o), &resting(1), &[], &opts);
    assert!(
        (p.canonical_tilt_degrees.max - 8.0).abs() < 1e-6,
        "{:?}",
        p.canonical_tilts
    );
    let r = settle(&[o], &[Mount::Resting], &[], &opts);
    assert!(r.displacement.max < 0.005, "{r:?}");
    assert!(r.tip_degrees.max < 0.5, "{r:?}");
    assert_eq!(r.objects[0].parts, 1);
}

/// A tall thin slab standing on an edge, 15° off vertical, falls over: the tip catches it.
#[cfg(feature = "physics")]
#[test]
fn settle_tip_catches_an_object_that_falls_over() {
    use ras_eval::settle::settle;
    let lean = nalgebra::UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 15f64.to_radians());
    let mut slab = cuboid([-0.05, -0.3, 0.0], [0.05, 0.3, 1.0]);
    slab.transform(&Sim3::new(1.0, lean, Vector3::zeros()));
    let lowest = slab
        .positions
        .iter()
        .map(|p| p[2])
        .fold(f32::INFINITY, f32::min);
    slab.transform(&Sim3::new(
        1.0,
        nalgebra::UnitQuaternion::identity(),
        Vector3::new(0.0, 0.0, -f64::from(lowest)),
    ));
    let o = posed(1, &slab, Sim3::identity(), ([0.0; 3], [1.0; 3]));
    let r = settle(
        &[o],
        &[Mount::Resting],
        &[],
        &PhysicalOptions {
            settle_seconds: 2.0,
            ..PhysicalOptions::default()
        },
    );
    assert!(r.tip_degrees.max > 45.0, "{r:?}");
    assert!(r.displacement.max > 0.1, "{r:?}");
}
