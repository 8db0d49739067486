//! What recording costs a node when no recorder is set (`ras run` without `--record`): the
//! same per-item work with and without an `emit` per item, side by side.
//!
//! `cargo bench -p ras-nodes --bench record_off`

use criterion::{criterion_group, criterion_main, Criterion};
use ras_engine::params::Params;
use ras_engine::NodeContext;
use ras_nodes::record::{emit, Artefact};

/// Per-item work of a plausible size for a node's inner loop (a few hundred ns).
fn work(xs: &[f64]) -> f64 {
    xs.iter().map(|x| (x * 1.000_1).sqrt()).sum()
}

fn bench(c: &mut Criterion) {
    let params = Params::default();
    let items: Vec<Vec<f64>> = (0..256)
        .map(|i| (0..64).map(|j| (i * 64 + j) as f64).collect())
        .collect();
    let keys: Vec<usize> = (0..256).collect();
    let mut g = c.benchmark_group("record_off");
    NodeContext::standalone("node", &params, |ctx| {
        g.bench_function("without_emit", |b| {
            b.iter(|| {
                let mut s = 0.0;
                for it in &items {
                    s += work(std::hint::black_box(it));
                }
                s
            })
        });
        g.bench_function("with_emit_no_recorder", |b| {
            b.iter(|| {
                let mut s = 0.0;
                for it in &items {
                    s += work(std::hint::black_box(it));
                    emit(ctx, || Artefact::Keyframes(&keys));
                }
                s
            })
        });
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
