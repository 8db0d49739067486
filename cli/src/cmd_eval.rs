use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use ras_eval::{evaluate, EvalOptions, EvalReport};

use crate::{cmd_run, cmd_synth};

pub const EVAL_ABOUT: &str = "\
Score a reconstruction against a C3DR-Synth ground truth (the C3DR protocol).

Textual: category recall, instance precision/recall/F1 (Hungarian matching on label and
centre distance), SRR and DGR. Geometric (MonoSDF protocol, 200k samples): accuracy,
completeness, Chamfer, precision/recall/F at 5 cm, normal consistency, for the scene and per
object. Visual: PSNR and SSIM of prediction vs ground truth rendered from held-out cameras with
the same renderer and lighting (LPIPS/MUSIQ are reported unavailable without their ONNX models).
Physical: floating gaps, interpenetration, tilt. The prediction is aligned to the ground truth
by one similarity first (monocular scale is unobservable); unaligned figures are reported too.
The report's schema (ras.eval/1) is documented in nodes/eval/src/report.rs.";

#[derive(Args)]
pub struct EvalArgs {
    /// Prediction folder (the --out of `ras run`: scene.json, objects/).
    #[arg(long)]
    pub pred: PathBuf,
    /// C3DR-Synth scene folder.
    #[arg(long)]
    pub gt: PathBuf,
    /// Report file (JSON).
    #[arg(long)]
    pub out: PathBuf,
    /// Fewer samples and views (quick look; figures are noisier).
    #[arg(long)]
    pub fast: bool,
}

fn options(fast: bool) -> EvalOptions {
    if fast {
        EvalOptions::fast()
    } else {
        EvalOptions::default()
    }
}

pub fn write_report(report: &EvalReport, out: &Path) -> Result<()> {
    cmd_run::write_atomic(out, &serde_json::to_vec_pretty(report)?)?;
    Ok(())
}

pub fn run(a: EvalArgs) -> Result<ExitCode> {
    let r = evaluate(&a.pred, &a.gt, &options(a.fast))
        .with_context(|| format!("evaluating {} against {}", a.pred.display(), a.gt.display()))?;
    write_report(&r, &a.out)?;
    print!(
        "{}",
        ras_eval::markdown_table(&[(a.pred.display().to_string(), r)])
    );
    Ok(ExitCode::SUCCESS)
}

#[derive(Subcommand)]
pub enum BenchCmd {
    /// Run graphs on synthetic scenes and tabulate the C3DR metrics like the paper's tables.
    Run(BenchArgs),
}

#[derive(Args)]
pub struct BenchArgs {
    #[arg(long, default_value = "small")]
    pub preset: String,
    /// Number of scenes (seeds 0..N).
    #[arg(long, default_value_t = 1)]
    pub scenes: u64,
    /// Graphs to compare (the first is the reference row).
    #[arg(long, num_args = 1.., required = true)]
    pub graphs: Vec<PathBuf>,
    #[arg(long, default_value = "configs/synthetic.yaml")]
    pub config: PathBuf,
    #[arg(long, short = 'o')]
    pub out: PathBuf,
    #[arg(long)]
    pub cache_dir: Option<PathBuf>,
    #[arg(long)]
    pub fast: bool,
}

pub fn bench(cmd: BenchCmd) -> Result<ExitCode> {
    let BenchCmd::Run(a) = cmd;
    std::fs::create_dir_all(&a.out)?;
    let mut rows = Vec::new();
    let mut timings = String::from("graph,scene,node_type,runs,seconds\n");
    for seed in 0..a.scenes {
        let scene = a.out.join(format!("scenes/{}-{seed}", a.preset));
        if !scene.join("gt/scene.json").exists() {
            cmd_synth::run(cmd_synth::SynthArgs {
                seed,
                preset: a.preset.parse()?,
                out: scene.clone(),
                frames: None,
                width: 640,
                height: 480,
                hfov: None,
                no_video: true,
            })?;
        }
        for g in &a.graphs {
            let name = g
                .file_stem()
                .and_then(|s| s.to_str())
                .unwrap_or("graph")
                .to_string();
            let out = a.out.join(format!("runs/{name}-{seed}"));
            cmd_run::run(cmd_run::RunArgs::on_input(
                g.clone(),
                &scene,
                out.clone(),
                a.config.clone(),
                a.cache_dir.clone(),
                true,
            ))?;
            let r = evaluate(&out, &scene, &options(a.fast))?;
            write_report(&r, &out.join("report.json"))?;
            if let Some(t) = &r.timings {
                for (ty, v) in &t.per_node_type {
                    timings.push_str(&format!("{name},{seed},{ty},{},{:.3}\n", v.runs, v.seconds));
                }
            }
            rows.push((
                if a.scenes > 1 {
                    format!("{name} (scene {seed})")
                } else {
                    name
                },
                r,
            ));
        }
    }
    let md = ras_eval::markdown_table(&rows);
    cmd_run::write_atomic(&a.out.join("table.md"), md.as_bytes())?;
    cmd_run::write_atomic(
        &a.out.join("table.csv"),
        ras_eval::csv_table(&rows).as_bytes(),
    )?;
    cmd_run::write_atomic(&a.out.join("timings.csv"), timings.as_bytes())?;
    print!("{md}");
    Ok(ExitCode::SUCCESS)
}
