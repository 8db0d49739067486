//! Deduplication of 200 fragments × 50k points: 40 box-shaped objects in a 10 m × 10 m room, each
//! split into 5 overlapping partial views (azimuth arcs of 180° every 72°), 12 categories shared
//! among the objects, 2 mm noise.

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::Point3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use ras_geometry::dedup::{deduplicate, DedupParams, Fragment};
use std::hint::black_box;

const CATEGORIES: [&str; 12] = [
    "chair", "table", "sofa", "lamp", "bed", "cabinet", "shelf", "tv", "plant", "desk", "stool",
    "box",
];

fn fragments() -> Vec<Fragment> {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut out = Vec::with_capacity(200);
    for obj in 0..40 {
        let category = CATEGORIES[obj % CATEGORIES.len()].to_string();
        let c = [
            rng.random_range(0.0..10.0f32),
            rng.random_range(0.0..10.0f32),
            0.0,
        ];
        let half = [
            rng.random_range(0.15..0.75f32),
            rng.random_range(0.15..0.75f32),
            rng.random_range(0.2..0.8f32),
        ];
        let areas = [half[1] * half[2], half[0] * half[2], half[0] * half[1]];
        let total: f32 = areas.iter().sum();
        for frag in 0..5 {
            let a0 = frag as f32 * 72.0;
            let mut points = Vec::with_capacity(50_000);
            while points.len() < 50_000 {
                // Uniform point on the box surface.
                let r: f32 = rng.random_range(0.0..total);
                let axis = if r < areas[0] {
                    0
                } else if r < areas[0] + areas[1] {
                    1
                } else {
                    2
                };
                let mut p = [0.0f32; 3];
                for (k, pk) in p.iter_mut().enumerate() {
                    *pk = rng.random_range(-half[k]..half[k]);
                }
                p[axis] = if rng.random::<bool>() {
                    half[axis]
                } else {
                    -half[axis]
                };
                let az = p[1].atan2(p[0]).to_degrees().rem_euclid(360.0);
                if (az - a0).rem_euclid(360.0) >= 180.0 {
                    continue;
                }
                let mut n = || rng.random_range(-0.002..0.002f32);
                let noise = [n(), n(), n()];
                points.push(Point3::new(
                    c[0] + p[0] + noise[0],
                    c[1] + p[1] + noise[1],
                    c[2] + half[2] + p[2] + noise[2],
                ));
            }
            out.push(Fragment {
                category: category.clone(),
                points,
            });
        }
    }
    out
}

fn bench(c: &mut Criterion) {
    let frags = fragments();
    let res = deduplicate(&frags, &DedupParams::default()).unwrap();
    eprintln!(
        "dedup: {} fragments -> {} instances, {} pairs examined",
        frags.len(),
        res.num_instances,
        res.overlaps.len()
    );
    let mut g = c.benchmark_group("dedup");
    g.sample_size(10);
    g.bench_function("200x50k_points", |b| {
        b.iter(|| deduplicate(black_box(&frags), &DedupParams::default()).unwrap())
    });
    let sampled = DedupParams {
        overlap_samples: 8192,
        ..Default::default()
    };
    g.bench_function("200x50k_points_overlap_samples_8192", |b| {
        b.iter(|| deduplicate(black_box(&frags), &sampled).unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
