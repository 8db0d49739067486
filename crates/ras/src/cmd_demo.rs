use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Args;

use crate::{cmd_run, cmd_synth};

pub const LONG_ABOUT: &str = "\
The main job on the built-in default: generate the small C3DR-Synth scene (seed 0) unless it
exists, then run the full method (graphs/replicate.yaml) on it with the simulated backends of
configs/synthetic.yaml. No model weights are needed: the simulated backends read the scene's
ground truth and add the errors real models make (they are simulations, documented as such).

OUT receives scene.glb, objects/*.glb, scene.json, previews/*.png (renders of the prediction),
run.json and report.json (the C3DR metrics against the scene's ground truth, schema
ras.eval/1). The scene itself is written beside OUT, to OUT-scene (for example out/demo-scene),
because an output folder never holds its own input: OUT is replaced whole by each run.

With --record OUT/run.rrd it also writes a rerun recording of every stage (open it with
`rerun OUT/run.rrd`; docs/recording.md lists what is where).";

#[derive(Args)]
pub struct DemoArgs {
    #[arg(long, short = 'o', default_value = "out/demo")]
    pub out: PathBuf,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Use this scene folder instead of generating one.
    #[arg(long)]
    pub scene: Option<PathBuf>,
    #[arg(long)]
    pub cache_dir: Option<PathBuf>,
    /// Repository root holding graphs/ and configs/ (default: found from the current folder).
    #[arg(long)]
    pub root: Option<PathBuf>,
    #[arg(long, short = 'q')]
    pub quiet: bool,
    /// Write a rerun recording of every stage to FILE (as `ras run --record`).
    #[arg(long, value_name = "FILE.rrd")]
    pub record: Option<PathBuf>,
}

/// `out/demo` -> `out/demo-scene`: the generated input lives next to the output, not in it.
pub fn scene_beside(out: &Path) -> PathBuf {
    let name = out
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "demo".into());
    out.with_file_name(format!("{name}-scene"))
}

pub(crate) fn find_root(start: &Path) -> Option<PathBuf> {
    start
        .ancestors()
        .find(|p| p.join("graphs/replicate.yaml").exists())
        .map(Path::to_path_buf)
}

/// Wall time of each phase of one demo run (seconds), for `ras bench demo`.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct DemoTimings {
    /// Scene generation (0 when the scene already existed).
    pub synth: f64,
    /// The graph run (`ras run`).
    pub pipeline: f64,
    /// C3DR evaluation (report.json).
    pub eval: f64,
    pub total: f64,
}

pub fn run(a: DemoArgs) -> Result<ExitCode> {
    run_timed(a).map(|(code, _)| code)
}

pub fn run_timed(a: DemoArgs) -> Result<(ExitCode, DemoTimings)> {
    let t0 = std::time::Instant::now();
    let mut t = DemoTimings::default();
    let root = match a.root.clone() {
        Some(r) => r,
        None => find_root(&std::env::current_dir()?)
            .context("cannot find graphs/replicate.yaml above the current folder; pass --root")?,
    };
    let scene = match a.scene.clone() {
        Some(s) => s,
        None => {
            let s = scene_beside(&a.out);
            if !s.join("gt/scene.json").exists() {
                let args = cmd_synth::SynthArgs {
                    seed: a.seed,
                    preset: "small".parse()?,
                    out: s.clone(),
                    frames: None,
                    width: 640,
                    height: 480,
                    hfov: None,
                    no_video: false,
                };
                cmd_synth::run(args)?;
            }
            s
        }
    };
    t.synth = t0.elapsed().as_secs_f64();
    let mut args = cmd_run::RunArgs::on_input(
        root.join("graphs/replicate.yaml"),
        &scene,
        a.out.clone(),
        root.join("configs/synthetic.yaml"),
        a.cache_dir.clone(),
        a.quiet,
    );
    args.record = a.record.clone();
    let code = cmd_run::run(args)?;
    t.pipeline = t0.elapsed().as_secs_f64() - t.synth;
    if code != ExitCode::SUCCESS {
        return Ok((code, t));
    }
    // The C3DR metrics of this run against the scene's ground truth.
    let store = crate::cmd_eval::figure_store(a.cache_dir.as_deref());
    let report = ras_eval::evaluate_with(
        &a.out,
        &scene,
        &ras_eval::EvalOptions::default(),
        store
            .as_ref()
            .map(|s| s as &dyn ras_eval::mujoco::FigureStore),
    )
    .context("evaluating the demo reconstruction")?;
    crate::cmd_eval::write_report(&report, &a.out.join("report.json"))?;
    t.total = t0.elapsed().as_secs_f64();
    t.eval = t.total - t.synth - t.pipeline;
    if !a.quiet {
        eprint!(
            "{}",
            ras_eval::markdown_table(&[("replicate".to_string(), report)])
        );
        eprintln!(
            "wrote {}/{{scene.glb, scene.json, objects/, previews/, report.json, run.json}} \
             (input scene: {})",
            a.out.display(),
            scene.display()
        );
        eprintln!(
            "previews: {} (overview.png: bird's-eye + 3 video views; objects.png: per object \
             chosen view, mask, asset); prediction above ground truth: {}",
            a.out.join("previews").display(),
            a.out.join("eval/overview.png").display()
        );
        match &a.record {
            Some(r) => eprintln!(
                "recording: {} (open it with `rerun {}`)",
                r.display(),
                r.display()
            ),
            None if cfg!(feature = "record") => eprintln!(
                "recording: none (add --record {}/run.rrd for a rerun recording of every stage)",
                a.out.display()
            ),
            // Pointing at a flag that would be refused helps nobody.
            None => eprintln!(
                "recording: none (this build has no rerun writer: it was built without the default feature `record`)"
            ),
        }
    }
    Ok((code, t))
}
