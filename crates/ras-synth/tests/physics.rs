//! Physical validity of generated placements and cameras, for many seeds and all presets.

use ras_synth::placement::OVERLAP_TOLERANCE;
use ras_synth::{generate, Mount, Preset, Relation, SupportTarget, SynthOptions, SynthScene};

const MM: f64 = 1e-3;

fn opts() -> SynthOptions {
    SynthOptions {
        frames: Some(60),
        width: 160,
        height: 120,
        // Coarse meshes: placement does not depend on vertex density beyond the bbox.
        vertex_spacing: 0.08,
        ..Default::default()
    }
}

fn check(scene: &SynthScene) {
    let tag = format!("seed {} {}", scene.seed, scene.preset);
    let room = &scene.room;
    for (i, a) in scene.objects.iter().enumerate() {
        let (oa, ba) = (a.obb(), a.world_bbox());
        for b in &scene.objects[i + 1..] {
            let pen = oa.penetration(&b.obb());
            assert!(
                pen <= MM.max(OVERLAP_TOLERANCE),
                "{tag}: {} #{} and {} #{} interpenetrate by {pen}",
                a.label(),
                a.id,
                b.label(),
                b.id
            );
        }
        let embedded = a.mount() == Mount::Embedded;
        let slack = if embedded { 0.1 } else { MM };
        assert!(
            ba.min[0] >= -room.width / 2.0 - slack
                && ba.max[0] <= room.width / 2.0 + slack
                && ba.min[1] >= -room.depth / 2.0 - slack
                && ba.max[1] <= room.depth / 2.0 + slack
                && ba.min[2] >= -MM
                && ba.max[2] <= room.height + MM,
            "{tag}: {} #{} outside the room: {ba:?}",
            a.label(),
            a.id
        );
        assert!(
            !a.relations.is_empty(),
            "{tag}: {} has no relation",
            a.label()
        );
        for r in &a.relations {
            match *r {
                Relation::SupportedBy {
                    target: SupportTarget::Floor,
                } => {
                    assert!(
                        ba.min[2].abs() <= MM,
                        "{tag}: {} not on the floor",
                        a.label()
                    )
                }
                Relation::SupportedBy {
                    target: SupportTarget::Object(s),
                } => {
                    let sup = scene.objects.iter().find(|o| o.id == s).expect("supporter");
                    let top = sup.world_bbox().max[2];
                    assert!(
                        (ba.min[2] - top).abs() <= MM,
                        "{tag}: {} #{} floats {} above {}",
                        a.label(),
                        a.id,
                        ba.min[2] - top,
                        sup.label()
                    );
                    // The footprint centre lies over the supporter.
                    let c = [(ba.min[0] + ba.max[0]) / 2.0, (ba.min[1] + ba.max[1]) / 2.0];
                    assert!(
                        sup.obb().footprint_distance(c[0], c[1]) == 0.0,
                        "{tag}: overhang"
                    );
                }
                Relation::AttachedTo { wall } => {
                    let w = &room.walls[wall];
                    let o = a.obb();
                    // Back face = minimum signed distance over the footprint corners.
                    let d = corners(&o)
                        .iter()
                        .map(|p| w.distance([p[0], p[1], 0.0]))
                        .fold(f64::INFINITY, f64::min);
                    assert!(d.abs() <= MM, "{tag}: {} not flush ({d})", a.label());
                }
                Relation::EmbeddedIn { wall } => {
                    let w = &room.walls[wall];
                    let o = a.obb();
                    let d = w.distance([o.center[0], o.center[1], 0.0]);
                    assert!(d.abs() <= MM, "{tag}: {} not in its wall ({d})", a.label());
                }
            }
        }
    }
    // Cameras: inside the room, at eye height, never inside (or within 20 cm of) furniture.
    for (f, cam) in scene.cameras.iter().enumerate() {
        let c = cam.center();
        assert!(
            room.contains_xy(c.x, c.y, 0.3),
            "{tag}: camera {f} near a wall: {c}"
        );
        assert!(
            (1.3..1.8).contains(&c.z),
            "{tag}: camera {f} height {}",
            c.z
        );
        for o in &scene.objects {
            let d = o.obb().footprint_distance(c.x, c.y);
            let b = o.world_bbox();
            let inside_z = c.z >= b.min[2] - 0.2 && c.z <= b.max[2] + 0.2;
            assert!(
                d > 0.2 || !inside_z,
                "{tag}: camera {f} inside {} #{}",
                o.label(),
                o.id
            );
        }
    }
}

fn corners(o: &ras_synth::Obb) -> Vec<[f64; 2]> {
    let mut v = Vec::new();
    for sx in [-1.0, 1.0] {
        for sy in [-1.0, 1.0] {
            v.push([
                o.center[0] + sx * o.half[0] * o.axes[0][0] + sy * o.half[1] * o.axes[1][0],
                o.center[1] + sx * o.half[0] * o.axes[0][1] + sy * o.half[1] * o.axes[1][1],
            ]);
        }
    }
    v
}

#[test]
fn placements_are_physically_valid_for_many_seeds() {
    for preset in [Preset::Small, Preset::Medium, Preset::Hard] {
        let n = if preset == Preset::Hard { 6 } else { 12 };
        for seed in 0..n {
            check(&generate(seed, preset, &opts()));
        }
    }
}

#[test]
fn object_counts_match_presets() {
    for seed in 0..8 {
        let s = generate(seed, Preset::Small, &opts()).objects.len();
        assert!((6..=10).contains(&s), "small seed {seed}: {s} objects");
        let m = generate(seed, Preset::Medium, &opts()).objects.len();
        assert!((12..=18).contains(&m), "medium seed {seed}: {m} objects");
    }
    for seed in 0..4 {
        let h = generate(seed, Preset::Hard, &opts()).objects.len();
        assert!(h >= 30, "hard seed {seed}: {h} objects");
    }
}

#[test]
fn generation_is_deterministic_and_seed_dependent() {
    let a = generate(7, Preset::Small, &opts());
    let b = generate(7, Preset::Small, &opts());
    let c = generate(8, Preset::Small, &opts());
    assert_eq!(a.objects, b.objects);
    assert_eq!(a.cameras, b.cameras);
    assert_ne!(a.objects, c.objects);
}

#[test]
fn cameras_look_at_objects() {
    for seed in 0..6 {
        let scene = generate(seed, Preset::Small, &opts());
        let mut blind = 0;
        for cam in &scene.cameras {
            // An object counts as seen when its bbox centre or one of its corners projects
            // into the image in front of the camera (occlusion ignored).
            let sees = scene.objects.iter().any(|o| {
                let b = o.world_bbox();
                let mut pts = vec![[
                    (b.min[0] + b.max[0]) / 2.0,
                    (b.min[1] + b.max[1]) / 2.0,
                    (b.min[2] + b.max[2]) / 2.0,
                ]];
                for k in 0..8 {
                    pts.push([
                        if k & 1 == 0 { b.min[0] } else { b.max[0] },
                        if k & 2 == 0 { b.min[1] } else { b.max[1] },
                        if k & 4 == 0 { b.min[2] } else { b.max[2] },
                    ]);
                }
                pts.iter().any(|p| {
                    let (u, v, z) = cam.project(&nalgebra::Point3::new(p[0], p[1], p[2]));
                    z > 0.1 && (0.0..160.0).contains(&u) && (0.0..120.0).contains(&v)
                })
            });
            blind += (!sees) as usize;
        }
        assert!(
            blind * 10 <= scene.cameras.len(),
            "seed {seed}: {blind} frames see no object"
        );
    }
}

/// Wide sweep (slow-ish): `cargo test -p ras-synth --test physics -- --ignored`.
#[test]
#[ignore = "wide sweep over 200 seeds per preset, minutes on 2 cores; the default suite checks a sample of seeds; run with --ignored"]
fn sweep_many_seeds() {
    for seed in 0..200 {
        check(&generate(seed, Preset::Small, &opts()));
        check(&generate(seed, Preset::Medium, &opts()));
        let n = generate(seed, Preset::Small, &opts()).objects.len();
        assert!((6..=10).contains(&n), "small seed {seed}: {n}");
    }
    for seed in 0..60 {
        let s = generate(seed, Preset::Hard, &opts());
        check(&s);
        assert!(
            s.objects.len() >= 30,
            "hard seed {seed}: {}",
            s.objects.len()
        );
    }
}
