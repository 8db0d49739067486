use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::Args;
use ras_synth::options::{Preset, SynthOptions};

pub const LONG_ABOUT: &str = "\
Generate a C3DR-Synth scene: a procedural furnished room filmed by a handheld-looking camera,
with full ground truth. It is the project's benchmark and the default input of `ras demo`.

The folder holds frames/*.png (and video.mp4 when ffmpeg is installed), depth/ (16-bit PNG,
millimetres), instances/ (16-bit PNG ids), cameras.json, and gt/ (scene.glb, objects/*.glb in
their canonical frames, scene.json with labels, synonyms, poses and relations).
The same seed and preset always give byte-identical files.";

#[derive(Args)]
pub struct SynthArgs {
    /// Random seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// small (~8 objects, 120 frames), medium, or hard (30+ objects, heavy occlusion).
    #[arg(long, default_value = "small")]
    pub preset: Preset,
    /// Output folder (written atomically: it appears only when complete).
    #[arg(long, short = 'o')]
    pub out: PathBuf,
    /// Number of frames, at least 1 (default: the preset's).
    #[arg(long, value_parser = at_least_one)]
    pub frames: Option<usize>,
    /// Frame width in pixels (16 to 8192).
    #[arg(long, default_value_t = 640, value_parser = clap::value_parser!(u32).range(16..=8192))]
    pub width: u32,
    /// Frame height in pixels (16 to 8192).
    #[arg(long, default_value_t = 480, value_parser = clap::value_parser!(u32).range(16..=8192))]
    pub height: u32,
    /// Horizontal field of view in degrees, strictly between 0 and 180.
    #[arg(long, value_parser = field_of_view)]
    pub hfov: Option<f64>,
    /// Skip video.mp4 even when ffmpeg is installed.
    #[arg(long)]
    pub no_video: bool,
}

fn at_least_one(s: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(0) => Err("a scene needs at least one frame".into()),
        Ok(n) => Ok(n),
        Err(e) => Err(e.to_string()),
    }
}

/// A pinhole camera's field of view is strictly between 0° and 180°.
fn field_of_view(s: &str) -> Result<f64, String> {
    let v: f64 = s
        .parse()
        .map_err(|e: std::num::ParseFloatError| e.to_string())?;
    if v > 0.0 && v < 180.0 {
        Ok(v)
    } else {
        Err(format!(
            "{v} is not a pinhole field of view: use a value strictly between 0 and 180 degrees"
        ))
    }
}

pub fn options(a: &SynthArgs) -> SynthOptions {
    let mut o = SynthOptions {
        frames: a.frames,
        width: a.width,
        height: a.height,
        video: !a.no_video,
        ..SynthOptions::default()
    };
    if let Some(h) = a.hfov {
        o.hfov_deg = h;
    }
    o
}

pub fn run(a: SynthArgs) -> Result<ExitCode> {
    let bar = indicatif::ProgressBar::new(0);
    if let Ok(style) =
        indicatif::ProgressStyle::with_template("rendering {bar:40} {pos}/{len} frames ({eta})")
    {
        bar.set_style(style);
    }
    let s = ras_synth::run::run_synth_reporting(
        a.seed,
        a.preset,
        &a.out,
        &options(&a),
        &mut |done, total| {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
        },
    );
    bar.finish_and_clear();
    let s = s?;
    println!(
        "wrote {} ({} frames, {} objects{}) in {:.1} s",
        s.out.display(),
        s.frames,
        s.objects,
        if s.video { ", video.mp4" } else { "" },
        s.seconds
    );
    Ok(ExitCode::SUCCESS)
}
