//! One iteration of the render-match-optimise loop (paper Stage 4) over 7 views at 518x518,
//! the matcher excluded: render the asset at the current pose in every view (depth + ids, and
//! the mask IoU against the real masks), lift the matches on both sides, robust Umeyama.
//! Target: under 50 ms on CPU (lavapipe). Matches come from the simulated matcher, computed
//! before timing.

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{UnitQuaternion, Vector3};
use ras_nodes::align::render_match_optimize::{lift_matches, mean_iou, solve_update, AlignView};
use ras_nodes::data::Geometry;
use ras_render::{RenderOptions, Renderer};
use ras_scene::Sim3;
use ras_sim::matcher::{simulate, SimMatcherConfig};

fn bench(c: &mut Criterion) {
    let r = Renderer::new().expect("renderer (set XDG_RUNTIME_DIR and install lavapipe)");
    let mesh =
        ras_render::demo::subdivided_box([-0.4, -0.3, 0.0], [0.4, 0.3, 0.9], 12, [0.6, 0.5, 0.4]);
    let cams = ras_render::demo::orbit_cameras(7, 518, 518);
    let truth = Sim3::new(1.0, UnitQuaternion::identity(), Vector3::new(0.0, 0.0, 0.2));
    let current = Sim3::new(
        1.08,
        UnitQuaternion::from_euler_angles(0.05, -0.04, 0.12),
        Vector3::new(0.06, -0.05, 0.22),
    );
    let handle = r.upload(&mesh).unwrap();
    let opts = RenderOptions {
        want_rgb: false,
        ..RenderOptions::default()
    };
    let real = r
        .render_handles(&[(handle.clone(), truth, 1)], &cams, &opts)
        .unwrap();
    let g = Geometry {
        frames: (0..7).collect(),
        cameras: cams.clone(),
        depth: real.iter().map(|o| o.depth.clone()).collect(),
        confidence: real.iter().map(|o| o.depth.clone()).collect(),
        backend: "bench".into(),
    };
    let views: Vec<AlignView> = real
        .iter()
        .enumerate()
        .map(|(i, o)| AlignView {
            slot: i,
            frame: i,
            mask: o.mask(1),
        })
        .collect();
    let rendered = r
        .render_handles(&[(handle.clone(), current, 1)], &cams, &opts)
        .unwrap();
    let mut rng = ras_sim::rng(0, "bench");
    let cfg = SimMatcherConfig::default();
    let matches: Vec<_> = (0..7)
        .map(|i| {
            simulate(
                &cfg,
                &cams[i],
                &g.depth[i],
                &rendered[i].depth,
                &current,
                &truth,
                &mut rng,
            )
        })
        .collect();
    let n: usize = matches.iter().map(Vec::len).sum();
    eprintln!(
        "align_iteration: {n} matches over 7 views on {}",
        r.adapter_info()
    );
    let mut group = c.benchmark_group("align");
    group.sample_size(20);
    group.bench_function("iteration_7_views_518", |b| {
        b.iter(|| {
            let (iou, outs) = mean_iou(&r, &handle, &current, &views, &g, false).unwrap();
            let (mut src, mut dst) = (Vec::new(), Vec::new());
            for (i, out) in outs.iter().enumerate() {
                lift_matches(
                    &cams[i],
                    &g.depth[i],
                    &out.depth,
                    &matches[i],
                    &mut src,
                    &mut dst,
                );
            }
            let next = solve_update(&src, &dst, &current, 0.03, 0).expect("enough matches");
            (iou, next)
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
