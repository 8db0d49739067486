//! CLI entry point used by the `ras` binary's `synth` subcommand.

use crate::error::SynthError;
use crate::options::{Preset, SynthOptions};
use crate::scene::generate;
use crate::writer::{write_scene_with_progress, SynthSummary};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::Path;

/// Creates a renderer, generates scene `(seed, preset)` and writes it to `out`.
pub fn run_synth(
    seed: u64,
    preset: Preset,
    out: &Path,
    opts: &SynthOptions,
) -> Result<SynthSummary, SynthError> {
    let renderer = ras_render::Renderer::new()?;
    tracing::info!(adapter = %renderer.adapter_info(), "renderer ready");
    let scene = generate(seed, preset, opts);
    tracing::info!(
        seed,
        %preset,
        objects = scene.objects.len(),
        frames = scene.cameras.len(),
        "scene generated"
    );
    let bar = if opts.progress {
        let b = ProgressBar::new(scene.cameras.len() as u64);
        if let Ok(style) =
            ProgressStyle::with_template("rendering {bar:40} {pos}/{len} frames ({eta})")
        {
            b.set_style(style);
        }
        b
    } else {
        ProgressBar::hidden()
    };
    write_scene_with_progress(&scene, &renderer, out, &bar)
}
