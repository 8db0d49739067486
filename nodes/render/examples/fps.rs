//! Frames per second of the renderer on whatever adapter it picks.
//!
//! `cargo run --release -p ras-render --example fps -- --objects 50 --frames 1000 --size 518`
//!
//! Built once here, the binary (`target/release/examples/fps`) can be carried to a GPU machine
//! without cargo. Options: `--objects N` furniture boxes (~2k triangles each, plus the room),
//! `--frames F`, `--size S` (square frames), `--batch B` views per `render_handles` call
//! (default 32), `--normals` to also render normals, `--no-rgb` to skip the colour readback.

use std::time::Instant;

use ras_render::{demo, RenderOptions, Renderer};

struct Args {
    objects: usize,
    frames: usize,
    size: u32,
    batch: usize,
    normals: bool,
    rgb: bool,
}

fn parse() -> Result<Args, String> {
    let mut a = Args {
        objects: 50,
        frames: 1000,
        size: 518,
        batch: 32,
        normals: false,
        rgb: true,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = |name: &str| {
            it.next()
                .ok_or_else(|| format!("{name} needs a value"))?
                .parse::<usize>()
                .map_err(|e| format!("{name}: {e}"))
        };
        match flag.as_str() {
            "--objects" => a.objects = value("--objects")?,
            "--frames" => a.frames = value("--frames")?.max(1),
            "--size" => a.size = value("--size")?.max(1) as u32,
            "--batch" => a.batch = value("--batch")?.max(1),
            "--normals" => a.normals = true,
            "--no-rgb" => a.rgb = false,
            "--bench" => {}
            "-h" | "--help" => {
                return Err("usage: fps [--objects N] [--frames F] [--size S] [--batch B] [--normals] [--no-rgb]".into())
            }
            other => return Err(format!("unknown argument {other}")),
        }
    }
    Ok(a)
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
    let r = match Renderer::new() {
        Ok(r) => r,
        Err(e) => {
            eprintln!("fps: {e}");
            std::process::exit(1);
        }
    };
    let startup = t_start.elapsed().as_secs_f64();
    println!("adapter: {}", r.adapter_info());
    let scene = demo::indoor_scene(args.objects);
    let tris: usize = scene.iter().map(|(m, _, _)| m.triangle_count()).sum();
    let mut handles = Vec::with_capacity(scene.len());
    for (m, p, id) in &scene {
        match r.upload(m) {
            Ok(h) => handles.push((h, *p, *id)),
            Err(e) => {
                eprintln!("fps: upload: {e}");
                std::process::exit(1);
            }
        }
    }
    let cams = demo::orbit_cameras(args.frames, args.size, args.size);
    let opts = RenderOptions {
        want_rgb: args.rgb,
        want_normals: args.normals,
        ..Default::default()
    };
    if let Err(e) = r.render_handles(&handles, &cams[..1], &opts) {
        eprintln!("fps: warm-up: {e}");
        std::process::exit(1);
    }
    let t = Instant::now();
    let mut pixels = 0usize;
    for chunk in cams.chunks(args.batch) {
        match r.render_handles(&handles, chunk, &opts) {
            Ok(out) => pixels += out.iter().map(|o| o.foreground().area()).sum::<usize>(),
            Err(e) => {
                eprintln!("fps: render: {e}");
                std::process::exit(1);
            }
        }
    }
    let secs = t.elapsed().as_secs_f64();
    println!(
        "scene: {} objects + room, {tris} triangles; {} frames {}x{} (batch {}, rgb {}, normals {})",
        args.objects, args.frames, args.size, args.size, args.batch, args.rgb, args.normals
    );
    println!(
        "startup {:.0} ms; {:.2} s total, {:.3} ms/frame, {:.1} fps (readback included); foreground {:.0}%",
        startup * 1e3,
        secs,
        secs * 1e3 / args.frames as f64,
        args.frames as f64 / secs,
        100.0 * pixels as f64 / (args.frames as f64 * (args.size * args.size) as f64)
    );
}
