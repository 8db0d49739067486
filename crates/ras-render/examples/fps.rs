//! Frames per second of the renderer on whatever adapter it picks, readback included.
//!
//! `cargo run --release -p ras-render --example fps -- --objects 50 --frames 1000 --size 518`
//!
//! Built once here, the binary (`target/release/examples/fps`) can be carried to a GPU machine
//! without cargo. Options: `--objects N` furniture boxes (~2k triangles each, plus the room),
//! `--frames F`, `--size S` (square frames), `--batch B` cameras per render call (default:
//! all frames in one call), `--normals` to also render normals, `--no-rgb` to skip the colour
//! readback, `--path P`, `--readback-buffers K`, `--budget-mb M` (readback per GPU batch),
//! `--multiview` (`RendererConfig::multiview`), `--repeat R` timed runs, `--check` to compare
//! paths, and multiview against single-view passes, on the first frames before timing.
//!
//! Paths (every one brings RGB, depth and ids to the CPU and reads every pixel of each:
//! foreground count from the ids, sums of depth and of the colour bytes):
//! - `stream` (default): `Renderer::render_stream`, frames borrowed from mapped memory;
//! - `stream-par`: `Renderer::render_stream_par`, frames consumed on the rayon pool;
//! - `into`: `Renderer::render_handles_into`, owned outputs recycled between calls;
//! - `owned`: `Renderer::render_handles`, fresh owned outputs per call (the original API);
//! - `untouched`: `render_stream` whose callback reads nothing (not an honest figure: it
//!   shows the renderer's ceiling when breaking down where the time goes).

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use ras_render::{demo, FrameView, RenderOptions, RenderOutput, Renderer, RendererConfig};

#[derive(Clone, Copy, Debug, PartialEq)]
enum Path {
    Stream,
    StreamPar,
    Into,
    Owned,
    /// Frames reach the CPU but are not read: the renderer's own ceiling, not an honest
    /// figure (for breaking down where time goes).
    Untouched,
}

struct Args {
    objects: usize,
    frames: usize,
    size: u32,
    batch: usize,
    normals: bool,
    rgb: bool,
    path: Path,
    config: RendererConfig,
    repeat: usize,
    check: bool,
}

const USAGE: &str = "usage: fps [--objects N] [--frames F] [--size S] [--batch B] [--normals] \
    [--no-rgb] [--path stream|stream-par|into|owned|untouched] [--readback-buffers K] [--budget-mb M] \
    [--multiview|--no-multiview] [--repeat R] [--check]";

fn parse() -> Result<Args, String> {
    let mut a = Args {
        objects: 50,
        frames: 1000,
        size: 518,
        batch: 0,
        normals: false,
        rgb: true,
        path: Path::Stream,
        config: RendererConfig::default(),
        repeat: 1,
        check: false,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut text = |name: &str| it.next().ok_or_else(|| format!("{name} needs a value"));
        let number = |name: &str, v: String| {
            v.parse::<usize>()
                .map_err(|e| format!("{name}: {e}; {USAGE}"))
        };
        match flag.as_str() {
            "--objects" => a.objects = number("--objects", text("--objects")?)?,
            "--frames" => a.frames = number("--frames", text("--frames")?)?.max(1),
            "--size" => a.size = number("--size", text("--size")?)?.max(1) as u32,
            "--batch" => a.batch = number("--batch", text("--batch")?)?,
            "--repeat" => a.repeat = number("--repeat", text("--repeat")?)?.max(1),
            "--readback-buffers" => {
                a.config.readback_buffers =
                    number("--readback-buffers", text("--readback-buffers")?)?.max(1)
            }
            "--budget-mb" => {
                a.config.readback_budget_bytes =
                    (number("--budget-mb", text("--budget-mb")?)?.max(1) as u64) << 20
            }
            "--path" => {
                a.path = match text("--path")?.as_str() {
                    "stream" => Path::Stream,
                    "stream-par" => Path::StreamPar,
                    "into" => Path::Into,
                    "owned" => Path::Owned,
                    "untouched" => Path::Untouched,
                    other => return Err(format!("unknown path {other}; {USAGE}")),
                }
            }
            "--normals" => a.normals = true,
            "--no-rgb" => a.rgb = false,
            "--multiview" => a.config.multiview = true,
            "--no-multiview" => a.config.multiview = false,
            "--check" => a.check = true,
            "--bench" => {}
            "-h" | "--help" => return Err(USAGE.into()),
            other => return Err(format!("unknown argument {other}; {USAGE}")),
        }
    }
    Ok(a)
}

/// Per-run checksums: they make every output's every pixel a dependency of what is printed.
#[derive(Default)]
struct Touch {
    foreground: AtomicU64,
    depth_sum: AtomicU64,
    rgb_sum: AtomicU64,
}

impl Touch {
    fn add(&self, fg: u64, depth: f64, rgb: u64) {
        self.foreground.fetch_add(fg, Ordering::Relaxed);
        self.depth_sum.fetch_add(depth as u64, Ordering::Relaxed);
        self.rgb_sum.fetch_add(rgb, Ordering::Relaxed);
    }

    fn frame(&self, f: &FrameView) {
        let (mut fg, mut depth, mut rgb) = (0u64, 0f64, 0u64);
        for y in 0..f.height() {
            fg += f.ids_row(y).iter().filter(|&&v| v != 0).count() as u64;
            depth += f.depth_row(y).iter().sum::<f32>() as f64;
            if let Some(row) = f.rgba_row(y) {
                // Alpha is always 255; leave it out so the sum matches the owned RGB8 paths.
                let all = row.iter().map(|&b| b as u32).sum::<u32>();
                rgb += (all - 255 * f.width()) as u64;
            }
        }
        self.add(fg, depth, rgb);
    }

    fn output(&self, o: &RenderOutput) {
        // Row by row, as `frame` does, so both give the same checksums.
        let w = o.width() as usize;
        let fg = o.ids.iter().filter(|&&v| v != 0).count() as u64;
        let depth = (o.depth.data.chunks(w))
            .map(|row| row.iter().sum::<f32>() as f64)
            .sum();
        let rgb = (o.rgb.data.chunks(w * 3))
            .map(|row| row.iter().map(|&b| b as u32).sum::<u32>() as u64)
            .sum();
        self.add(fg, depth, rgb);
    }
}

fn fail(what: &str, e: impl std::fmt::Display) -> ! {
    eprintln!("fps: {what}: {e}");
    std::process::exit(1);
}

fn differing(a: &RenderOutput, b: &RenderOutput) -> (usize, usize, usize) {
    let ids = a.ids.iter().zip(&b.ids).filter(|(x, y)| x != y).count();
    let depth = a
        .depth
        .data
        .iter()
        .zip(&b.depth.data)
        .filter(|(x, y)| x != y)
        .count();
    let rgb = a
        .rgb
        .data
        .chunks(3)
        .zip(b.rgb.data.chunks(3))
        .filter(|(x, y)| x != y)
        .count();
    (ids, depth, rgb)
}

fn main() {
    let args = match parse() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(2);
        }
    };
    let t_start = Instant::now();
    let r = Renderer::with_config(args.config).unwrap_or_else(|e| fail("renderer", e));
    let startup = t_start.elapsed().as_secs_f64();
    println!("adapter: {}", r.adapter_info());
    let scene = demo::indoor_scene(args.objects);
    let tris: usize = scene.iter().map(|(m, _, _)| m.triangle_count()).sum();
    let handles: Vec<_> = scene
        .iter()
        .map(|(m, p, id)| (r.upload(m).unwrap_or_else(|e| fail("upload", e)), *p, *id))
        .collect();
    let cams = demo::orbit_cameras(args.frames, args.size, args.size);
    let opts = RenderOptions {
        want_rgb: args.rgb,
        want_normals: args.normals,
        ..Default::default()
    };
    let batch = if args.batch == 0 {
        args.frames
    } else {
        args.batch
    };

    if args.check {
        // Paths, and this renderer against one with multiview flipped, on the first frames.
        let n = args.frames.min(64);
        let owned = r
            .render_handles(&handles, &cams[..n], &opts)
            .unwrap_or_else(|e| fail("check", e));
        let mut streamed = vec![RenderOutput::default(); n];
        r.render_stream(&handles, &cams[..n], &opts, |i, f| {
            f.write_into(&mut streamed[i])
        })
        .unwrap_or_else(|e| fail("check", e));
        let same = owned.iter().zip(&streamed).filter(|(a, b)| a == b).count();
        println!("check: stream == owned for {same}/{n} frames");
        let plain = Renderer::with_config(RendererConfig {
            multiview: !args.config.multiview,
            ..args.config
        })
        .unwrap_or_else(|e| fail("check renderer", e));
        let plain_handles: Vec<_> = scene
            .iter()
            .map(|(m, p, id)| {
                (
                    plain.upload(m).unwrap_or_else(|e| fail("upload", e)),
                    *p,
                    *id,
                )
            })
            .collect();
        let reference = plain
            .render_handles(&plain_handles, &cams[..n], &opts)
            .unwrap_or_else(|e| fail("check", e));
        let (mut ids, mut depth, mut rgb, mut equal) = (0, 0, 0, 0);
        for (a, b) in owned.iter().zip(&reference) {
            let d = differing(a, b);
            ids += d.0;
            depth += d.1;
            rgb += d.2;
            equal += (a == b) as usize;
        }
        println!(
            "check: {} views/pass vs {}: {equal}/{n} frames identical; differing pixels: ids {ids}, depth {depth}, rgb {rgb} (of {})",
            r.views_per_pass(),
            plain.views_per_pass(),
            n * (args.size * args.size) as usize
        );
    }

    // Warm-up: one full call builds targets, readback buffers and pipelines.
    let warm = batch.min(args.frames);
    r.render_handles(&handles, &cams[..warm], &opts)
        .unwrap_or_else(|e| fail("warm-up", e));
    println!(
        "scene: {} objects + room, {tris} triangles; {} frames {}x{}; path {:?}, {} cameras per call, \
         {} views per pass, {} readback buffers of {} MiB, rgb {}, normals {}",
        args.objects,
        args.frames,
        args.size,
        args.size,
        args.path,
        batch,
        r.views_per_pass(),
        args.config.readback_buffers,
        args.config.readback_budget_bytes >> 20,
        args.rgb,
        args.normals
    );
    let mut recycled: Vec<RenderOutput> = Vec::new();
    for _ in 0..args.repeat {
        let touch = Touch::default();
        let t = Instant::now();
        for chunk in cams.chunks(batch) {
            let res = match args.path {
                Path::Stream => r.render_stream(&handles, chunk, &opts, |_, f| touch.frame(f)),
                Path::StreamPar => {
                    r.render_stream_par(&handles, chunk, &opts, |_, f| touch.frame(f))
                }
                Path::Into => r
                    .render_handles_into(&handles, chunk, &opts, &mut recycled)
                    .map(|_| recycled.iter().for_each(|o| touch.output(o))),
                Path::Untouched => r.render_stream(&handles, chunk, &opts, |_, f| {
                    std::hint::black_box(f);
                }),
                Path::Owned => r
                    .render_handles(&handles, chunk, &opts)
                    .map(|outs| outs.iter().for_each(|o| touch.output(o))),
            };
            res.unwrap_or_else(|e| fail("render", e));
        }
        let secs = t.elapsed().as_secs_f64();
        let fg = touch.foreground.load(Ordering::Relaxed);
        println!(
            "startup {:.0} ms; {:.3} s total, {:.3} ms/frame, {:.1} fps (readback included, path {:?}); \
             foreground {:.0}%, checksums depth {} rgb {}",
            startup * 1e3,
            secs,
            secs * 1e3 / args.frames as f64,
            args.frames as f64 / secs,
            args.path,
            100.0 * fg as f64 / (args.frames as f64 * (args.size * args.size) as f64),
            touch.depth_sum.load(Ordering::Relaxed),
            touch.rgb_sum.load(Ordering::Relaxed),
        );
    }
}
