//! Umeyama on 10k correspondences, and robust_umeyama with 30% gross outliers.

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{Point3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use ras_geometry::robust::{robust_umeyama, RobustParams};
use ras_geometry::umeyama::umeyama;
use ras_scene::Sim3;
use std::hint::black_box;

fn data(outliers: f64) -> (Vec<Point3<f64>>, Vec<Point3<f64>>) {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let t = Sim3::new(
        1.7,
        UnitQuaternion::from_scaled_axis(Vector3::new(0.2, 0.9, -0.4)),
        Vector3::new(1.0, -2.0, 0.5),
    );
    let mut r = |a: f64| rng.random_range(-a..a);
    let src: Vec<Point3<f64>> = (0..10_000)
        .map(|_| Point3::new(r(2.0), r(2.0), r(2.0)))
        .collect();
    let dst = src
        .iter()
        .enumerate()
        .map(|(i, p)| {
            if (i as f64) < outliers * src.len() as f64 {
                Point3::new(r(10.0), r(10.0), r(10.0))
            } else {
                t.apply(p) + Vector3::new(r(0.005), r(0.005), r(0.005))
            }
        })
        .collect();
    (src, dst)
}

fn bench(c: &mut Criterion) {
    let (src, dst) = data(0.0);
    let (osrc, odst) = data(0.3);
    let params = RobustParams {
        inlier_threshold: 0.03,
        ..Default::default()
    };
    let mut g = c.benchmark_group("umeyama");
    g.sample_size(10);
    g.bench_function("umeyama_10k", |b| {
        b.iter(|| umeyama(black_box(&src), black_box(&dst), true).unwrap())
    });
    g.bench_function("robust_umeyama_10k_30pct_outliers", |b| {
        b.iter(|| robust_umeyama(black_box(&osrc), black_box(&odst), &params).unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
