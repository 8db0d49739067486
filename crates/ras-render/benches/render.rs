//! Renderer throughput figures (prints numbers; no criterion statistics, because a run must
//! stay within a CI-sized budget on 2 CPU cores through lavapipe).
//!
//! `cargo bench -p ras-render --bench render` runs:
//! (a) video: 120 frames at 640x480 (RGB + depth + ids) of the 8-object indoor demo scene
//!     (~20k triangles), all cameras in one `render_handles` call (batched); and the same
//!     frames one call per frame, as a frame-by-frame generator would;
//! (b) alignment loop: one object in 7 views at 256x256, 50 iterations (depth + ids + RGB).
//!
//! `RAS_BENCH_FRAMES` overrides the frame count of (a).

use std::time::Instant;

use ras_render::{demo, RenderOptions, Renderer};

/// Process CPU seconds (user + system, all threads, lavapipe's rasteriser threads included)
/// from /proc/self/stat, so figures stay interpretable on a machine shared with builds.
fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the parenthesised command name; utime and stime are fields 14 and 15.
    let rest = stat.rsplit_once(')')?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

fn cpu_note(before: Option<f64>) -> String {
    match (before, cpu_seconds()) {
        (Some(a), Some(b)) => format!(", {:.2} s CPU", b - a),
        _ => String::new(),
    }
}

fn main() {
    let r = match Renderer::new() {
        Ok(r) => r,
        Err(e) => {
            eprintln!("render bench: {e}");
            std::process::exit(1);
        }
    };
    println!("adapter: {}", r.adapter_info());
    if let Ok(load) = std::fs::read_to_string("/proc/loadavg") {
        println!("load average: {}", load.trim());
    }
    println!(
        "threads available: {}",
        std::thread::available_parallelism().map_or(0, |n| n.get())
    );
    let frames: usize = std::env::var("RAS_BENCH_FRAMES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(120);

    let scene = demo::indoor_scene(8);
    let tris: usize = scene.iter().map(|(m, _, _)| m.triangle_count()).sum();
    let t0 = Instant::now();
    let handles: Vec<_> = scene
        .iter()
        .map(|(m, p, id)| (r.upload(m).expect("upload"), *p, *id))
        .collect();
    println!(
        "upload: {} meshes, {tris} triangles in {:.1} ms",
        handles.len(),
        t0.elapsed().as_secs_f64() * 1e3
    );
    let cams = demo::orbit_cameras(frames, 640, 480);
    let opts = RenderOptions::default();
    // Warm-up: builds the targets and readback buffers once.
    r.render_handles(&handles, &cams[..1], &opts)
        .expect("warm-up");

    let t = Instant::now();
    let c = cpu_seconds();
    let out = r.render_handles(&handles, &cams, &opts).expect("render");
    let cpu = cpu_note(c);
    let batched = t.elapsed().as_secs_f64();
    assert_eq!(out.len(), frames);
    let fg: usize = out.iter().map(|o| o.foreground().area()).sum();
    println!(
        "(a) batched: {frames} frames 640x480 rgb+depth+ids in {batched:.2} s{cpu} ({:.1} ms/frame, {:.1} fps); foreground {:.0}%",
        batched * 1e3 / frames as f64,
        frames as f64 / batched,
        100.0 * fg as f64 / (frames * 640 * 480) as f64
    );
    drop(out);

    let t = Instant::now();
    let c = cpu_seconds();
    for cam in &cams {
        let o = r
            .render_handles(&handles, std::slice::from_ref(cam), &opts)
            .expect("render");
        std::hint::black_box(o);
    }
    let single = t.elapsed().as_secs_f64();
    println!(
        "(a) per-frame calls: {frames} frames in {single:.2} s{} ({:.1} ms/frame)",
        cpu_note(c),
        single * 1e3 / frames as f64
    );

    // (b) Alignment-loop shape: one object, 7 views, many iterations.
    let object = &handles[2];
    let views: Vec<_> = demo::orbit_cameras(7, 256, 256);
    let iterations = 50;
    let t = Instant::now();
    let c = cpu_seconds();
    for i in 0..iterations {
        let mut pose = object.1;
        pose.translation.x += 0.001 * i as f64;
        let o = r
            .render_handles(&[(object.0.clone(), pose, object.2)], &views, &opts)
            .expect("render");
        std::hint::black_box(o);
    }
    let align = t.elapsed().as_secs_f64();
    println!(
        "(b) alignment: {iterations} x 7 views 256x256 in {align:.2} s{} ({:.2} ms/view)",
        cpu_note(c),
        align * 1e3 / (iterations * 7) as f64
    );
}
