//! View selection over 300 candidate masks at 518×518 (VGGT resolution): each mask is a filled
//! ellipse covering 3–25% of the image over a slanted, noisy depth plane with a depth step.

use criterion::{criterion_group, criterion_main, Criterion};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use ras_geometry::view_select::{select_view, ViewCandidate, ViewCriterion};
use ras_scene::{FloatMap, Intrinsics, Mask};
use std::hint::black_box;

const S: u32 = 518;

fn candidates() -> Vec<(Mask, FloatMap)> {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    (0..300)
        .map(|_| {
            let mut mask = Mask::new(S, S);
            let mut depth = FloatMap::new(S, S);
            let (cx, cy) = (
                rng.random_range(150.0..370.0f32),
                rng.random_range(150.0..370.0f32),
            );
            let (ax, ay) = (
                rng.random_range(60.0..150.0f32),
                rng.random_range(60.0..150.0f32),
            );
            let (z0, gx, gy) = (
                rng.random_range(1.0..5.0f32),
                rng.random_range(-0.004..0.004f32),
                rng.random_range(-0.004..0.004f32),
            );
            for v in 0..S {
                for u in 0..S {
                    let i = (v * S + u) as usize;
                    let (du, dv) = ((u as f32 - cx) / ax, (v as f32 - cy) / ay);
                    let mut z =
                        z0 + gx * u as f32 + gy * v as f32 + rng.random_range(-0.002..0.002);
                    if u as f32 > cx + 0.5 * ax {
                        z += 0.5; // depth step inside the mask
                    }
                    depth.data[i] = z.max(0.1);
                    mask.data[i] = (du * du + dv * dv <= 1.0) as u8;
                }
            }
            (mask, depth)
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let data = candidates();
    let k = Intrinsics::from_fov(S, S, 60.0);
    let cands: Vec<ViewCandidate<'_>> = data
        .iter()
        .map(|(m, d)| ViewCandidate {
            mask: m,
            depth: d,
            intrinsics: &k,
        })
        .collect();
    let mut g = c.benchmark_group("view_select");
    g.sample_size(10);
    g.bench_function("300x518x518_lifted_area", |b| {
        b.iter(|| select_view(black_box(&cands), ViewCriterion::default()).unwrap())
    });
    g.bench_function("300x518x518_pixel_area", |b| {
        b.iter(|| select_view(black_box(&cands), ViewCriterion::PixelArea).unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
