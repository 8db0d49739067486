//! Writes one scene: `cargo run -p ras-synth --example synth -- <seed> <small|medium|hard> <out>`.

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let seed: u64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(0);
    let preset: ras_synth::Preset = args
        .get(2)
        .map(|s| s.parse().expect("preset"))
        .unwrap_or(ras_synth::Preset::Small);
    let out =
        std::path::PathBuf::from(args.get(3).cloned().unwrap_or_else(|| "synth-scene".into()));
    match ras_synth::run_synth(seed, preset, &out, &ras_synth::SynthOptions::default()) {
        Ok(s) => println!(
            "wrote {} ({} frames, {} objects, video: {}) in {:.2} s",
            s.out.display(),
            s.frames,
            s.objects,
            s.video,
            s.seconds
        ),
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    }
}
