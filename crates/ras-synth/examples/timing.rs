//! Breaks down where writing a scene spends its time:
//! `cargo run -p ras-synth --example timing -- <seed> <preset>`.

use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let seed: u64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(0);
    let preset: ras_synth::Preset = args
        .get(2)
        .map_or(ras_synth::Preset::Small, |s| s.parse().expect("preset"));
    let opts = ras_synth::SynthOptions {
        video: false,
        ..Default::default()
    };
    let t = Instant::now();
    let scene = ras_synth::generate(seed, preset, &opts);
    let tris: usize = scene
        .objects
        .iter()
        .map(|o| o.mesh.triangle_count())
        .sum::<usize>()
        + scene
            .structure
            .iter()
            .map(|s| s.mesh.triangle_count())
            .sum::<usize>();
    println!(
        "generate: {:.2} s, {} objects, {} triangles",
        t.elapsed().as_secs_f64(),
        scene.objects.len(),
        tris
    );
    let r = ras_render::Renderer::new().expect("renderer");
    println!("adapter: {}", r.adapter_info());
    let objs = scene.render_objects();
    let t = Instant::now();
    for c in scene.cameras.chunks(16) {
        r.render(&objs, c, &ras_render::RenderOptions::default())
            .expect("render");
    }
    println!("render only: {:.2} s", t.elapsed().as_secs_f64());
    let out = std::env::temp_dir().join(format!("ras-synth-timing-{seed}"));
    let t = Instant::now();
    let s = ras_synth::write_scene(&scene, &r, &out).expect("write");
    println!(
        "write_scene (no video): {:.2} s ({} frames)",
        t.elapsed().as_secs_f64(),
        s.frames
    );
    let _ = std::fs::remove_dir_all(&out);
}
