//! CLI entry point used by the `ras` binary's `synth` subcommand.

use crate::error::SynthError;
use crate::options::{Preset, SynthOptions};
use crate::scene::generate;
use crate::writer::{write_scene_with_progress, SynthSummary};
use std::path::Path;

/// Creates a renderer, generates scene `(seed, preset)` and writes it to `out`, silently.
pub fn run_synth(
    seed: u64,
    preset: Preset,
    out: &Path,
    opts: &SynthOptions,
) -> Result<SynthSummary, SynthError> {
    run_synth_reporting(seed, preset, out, opts, &mut |_, _| {})
}

/// [`run_synth`], calling `progress(frames done, frames in all)` as frames are rendered.
pub fn run_synth_reporting(
    seed: u64,
    preset: Preset,
    out: &Path,
    opts: &SynthOptions,
    progress: &mut dyn FnMut(usize, usize),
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
    write_scene_with_progress(&scene, &renderer, out, progress)
}
