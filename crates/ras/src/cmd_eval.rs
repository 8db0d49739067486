use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use ras_eval::{evaluate_with, EvalOptions, EvalReport};

use ras_engine::cache::{ActionEntry, Cache};
use ras_engine::hash::Digest;

use crate::{batch_manifest, cmd_batch, cmd_run, cmd_synth};

pub const EVAL_ABOUT: &str = "\
Score a reconstruction against a C3DR-Synth ground truth (the C3DR protocol).

Textual: category recall, instance precision/recall/F1 (Hungarian matching on label and
centre distance), SRR and DGR. Geometric (MonoSDF protocol, 200k samples): accuracy,
completeness, Chamfer, precision/recall/F at 5 cm, normal consistency, for the scene and per
object. Visual: PSNR and SSIM of prediction vs ground truth rendered from held-out cameras with
the same renderer and lighting; LPIPS and MUSIQ through ONNX exports given with --lpips-onnx /
--musiq-onnx (contracts in crates/ras-backends/src/perceptual_onnx.rs), else reported unavailable.
Physical (every object, not only those the pipeline labelled): floating gap under each object
not mounted on a wall (wall mounts taken from the matched ground truth), interpenetration depth,
tilt, and a rigid-body settle test (largest displacement, share moving more than 1 cm). The
prediction is aligned to the ground truth by one similarity first (monocular scale is
unobservable; the four 90-degree yaw hypotheses of the room frame are all tried, the report
names the winner); unaligned figures are reported too. The sampling floor (ground truth against
an independent sampling of itself) is reported beside the geometry. The renders PSNR/SSIM
compared are saved under eval/ beside the report (view*_pred.png, view*_gt.png, preview*.png).
What depends only on the ground truth (its renders, its sampling floor and its MuJoCo settle,
which needs a convex decomposition of every object: most of a cold evaluation's time) is kept
in the run cache under the ground truth's content, so later evaluations against the same
ground truth reuse it, with identical figures (--no-cache recomputes; the report's
ground_truth_cached / cached flags say what was reused). The report's schema (ras.eval/3) is documented in crates/ras-eval/src/report.rs.";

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
    /// Cache that keeps the ground truth's figures (its MuJoCo settle, most of an
    /// evaluation's time) between evaluations, keyed by the ground truth's content: the run
    /// cache by default (--cache-dir, else RAS_CACHE_DIR, else ~/.cache/ras), as `ras run`.
    #[arg(long, value_name = "DIR")]
    pub cache_dir: Option<PathBuf>,
    /// Recompute the ground truth's figures instead of reading or keeping them.
    #[arg(long)]
    pub no_cache: bool,
    #[command(flatten)]
    pub metrics: MetricArgs,
}

/// The ground truth's reference figures kept in the run cache: one action per key, whose
/// output `figures` is a value holding their bytes, so `ras cache gc`, `clear` and `stats`
/// cover them like node outputs.
pub struct CacheFigureStore(pub Cache);

const REFERENCE_OUTPUT: &str = "figures";

impl ras_eval::mujoco::FigureStore for CacheFigureStore {
    fn load(&self, key: &[u8; 32]) -> Option<Vec<u8>> {
        let entry = self.0.get_action(&Digest(*key))?;
        let hash = Digest::from_hex(entry.outputs.get(REFERENCE_OUTPUT)?)?;
        let value = self.0.get_value(&hash).ok()??;
        value.blobs.first().map(|b| b.to_vec())
    }

    fn save(&self, key: &[u8; 32], bytes: &[u8], seconds: f64) {
        // The figures' bytes (JSON or framed PNGs) as the one blob of a value.
        let mut value = ras_engine::Value::json(
            ras_engine::PortType::Json,
            serde_json::json!({ "bytes": bytes.len() }),
        );
        value.blobs.push(std::sync::Arc::new(bytes.to_vec()));
        let stored = self.0.put_value(&value).and_then(|hash| {
            let entry = ActionEntry {
                node_type: "eval.ground_truth_figures".into(),
                node_path: "ras eval".into(),
                outputs: [(REFERENCE_OUTPUT.to_string(), hash.to_hex())].into(),
                seconds,
                created_unix: Cache::now_unix(),
            };
            self.0.put_action(&Digest(*key), &entry)
        });
        if let Err(e) = stored {
            tracing::warn!("cannot keep the ground truth's figures: {e}");
        }
    }
}

/// Opens the cache of ground-truth figures at `dir` (the run cache's default when `None`); an
/// evaluation without one still runs, it only recomputes them.
pub fn figure_store(dir: Option<&Path>) -> Option<CacheFigureStore> {
    let dir = Cache::default_dir(dir);
    match Cache::open(&dir) {
        Ok(c) => Some(CacheFigureStore(c)),
        Err(e) => {
            tracing::warn!("no cache for the ground truth's figures: {e}");
            None
        }
    }
}

/// Evaluation settings shared by `ras eval` and `ras bench run`.
#[derive(Args, Clone, Default)]
pub struct MetricArgs {
    /// Fewer samples and views (quick look; figures are noisier).
    #[arg(long)]
    pub fast: bool,
    /// LPIPS ONNX export (inputs in0/in1: N×3×H×W, values -1..1; output distance).
    #[arg(long, value_name = "FILE")]
    pub lpips_onnx: Option<PathBuf>,
    /// MUSIQ ONNX export (input image: N×3×H×W, values 0..1; output score).
    #[arg(long, value_name = "FILE")]
    pub musiq_onnx: Option<PathBuf>,
    /// Also render the prediction before alignment and report psnr_unaligned/ssim_unaligned
    /// (what the alignment is worth; costs about a third more time).
    #[arg(long)]
    pub unaligned_visual: bool,
}

pub fn options(m: &MetricArgs) -> EvalOptions {
    let mut o = if m.fast {
        EvalOptions::fast()
    } else {
        EvalOptions::default()
    };
    o.lpips_onnx = m.lpips_onnx.clone();
    o.musiq_onnx = m.musiq_onnx.clone();
    o.unaligned_visual = m.unaligned_visual;
    o
}

/// Writes the report and, beside it under `eval/`, the renders its PSNR/SSIM compared
/// (`view<camera>_pred.png`, `view<camera>_gt.png`, and `preview<k>.png` with the prediction
/// left of the ground truth).
pub fn write_report(report: &EvalReport, out: &Path) -> Result<()> {
    if let Some(r) = &report.visual.renders {
        let dir = out.parent().unwrap_or(Path::new(".")).join("eval");
        ras_eval::visual::write_renders(r, &dir)
            .with_context(|| format!("writing the compared renders to {}", dir.display()))?;
    }
    cmd_run::write_atomic(out, &serde_json::to_vec_pretty(report)?)?;
    Ok(())
}

/// The report may sit inside the prediction folder (`--out PRED/report.json`), but it must not
/// replace the ground truth, the prediction folder itself, or a file the evaluation reads.
fn refuse_inputs_as_report(a: &EvalArgs) -> Result<()> {
    crate::output::refuse_overlap(&a.out, std::slice::from_ref(&a.gt), "--out")?;
    let out = crate::output::absolute(&a.out);
    let pred = crate::output::absolute(&a.pred);
    let read_by_eval = out == pred
        || pred.starts_with(&out)
        || out
            .strip_prefix(&pred)
            .map(|rel| {
                rel.starts_with("objects")
                    || rel == Path::new("scene.json")
                    || rel == Path::new("scene.glb")
                    || rel == Path::new("run.json")
            })
            .unwrap_or(false);
    if read_by_eval {
        anyhow::bail!(
            "--out {}: refusing to write the report over the prediction {} (it would replace what              is evaluated); use for example --out {}/report.json",
            a.out.display(),
            a.pred.display(),
            a.pred.display()
        );
    }
    Ok(())
}

pub fn run(a: EvalArgs) -> Result<ExitCode> {
    refuse_inputs_as_report(&a)?;
    let store = (!a.no_cache)
        .then(|| figure_store(a.cache_dir.as_deref()))
        .flatten();
    let store = store
        .as_ref()
        .map(|s| s as &dyn ras_eval::mujoco::FigureStore);
    let r = evaluate_with(&a.pred, &a.gt, &options(&a.metrics), store)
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
    #[command(long_about = BENCH_RUN_ABOUT)]
    Run(BenchArgs),
    /// Time the default main job (`ras demo`) from a cold cache, several times, plus a warm
    /// rerun; prints min / median / max per phase and writes bench-demo.json.
    Demo(BenchDemoArgs),
    /// Time the batch layer: a finished batch rerun, and a warm-cache batch's overhead per item
    /// apart from node work; prints the figures and writes bench-batch.json.
    Batch(cmd_batch::BenchBatchArgs),
    /// Time per pipeline stage of finished runs, from their run.json (any machine).
    ///
    /// Example: ras bench stages out/room
    Stages(crate::cmd_timing::StagesArgs),
    /// Load time and latency of each ONNX model a config names, on its execution provider
    /// (`on cpu` / `on cuda:0`), on generated frames.
    ///
    /// Example: ras bench models --config configs/real-models.yaml --runs 5
    Models(crate::cmd_timing::ModelsArgs),
    /// What `--record` costs: cold runs of the small scene without and with the recorder, side
    /// by side, and the cost of the recording hooks in a run without one; writes
    /// bench-record.json.
    Record(crate::cmd_bench_record::BenchRecordArgs),
}

const BENCH_RUN_ABOUT: &str = "\
Run graphs on synthetic scenes and tabulate the C3DR metrics like the paper's tables.

Scenes are seeds S..S+N of --preset (S = --first-seed). Every graph runs on every scene
through one shared cache, so nodes that graphs share upstream (frames, geometry, discovery,
...) are computed once. OUT receives table.md / table.csv (one row per graph, the mean over
the scenes, as the paper reports), table-ci.md (each mean ± its 95% confidence interval over
the scenes, Student t), table-paired.md (each graph minus the first graph on the same scene,
mean ± 95% CI, marked worse/better where the interval excludes 0: the test of whether an
ablation really loses; the same as data in paired.json, schema ras.paired/1: reference, preset,
seeds, differences[] of {graph, metric, mean, ci95, n, verdict}), table-per-scene.md / .csv
(one row per graph and scene), timings.csv (per node type) and runs/, a `ras batch` folder:
runs/batch.json lists every run, runs/<item-id>/ holds its outputs and report.json. Rerunning skips finished runs.

Example: ras bench run --scenes 3 --graphs graphs/replicate.yaml graphs/ablations/*.yaml -o out/bench";

#[derive(Args)]
pub struct BenchDemoArgs {
    /// Cold runs (each with a fresh scene folder and an empty cache).
    #[arg(long, default_value_t = 3)]
    pub runs: usize,
    #[arg(long, short = 'o', default_value = "out/bench-demo")]
    pub out: PathBuf,
    /// Repository root holding graphs/ and configs/ (default: found from the current folder).
    #[arg(long)]
    pub root: Option<PathBuf>,
}

/// min, median, max.
fn spread(mut v: Vec<f64>) -> [f64; 3] {
    v.sort_by(f64::total_cmp);
    [v[0], v[v.len() / 2], v[v.len() - 1]]
}

fn bench_demo(a: BenchDemoArgs) -> Result<ExitCode> {
    anyhow::ensure!(a.runs > 0, "--runs must be at least 1");
    std::fs::create_dir_all(&a.out)?;
    let demo = |i: usize, warm: bool| -> Result<crate::cmd_demo::DemoTimings> {
        let (out, cache) = (
            a.out.join(format!("run-{i}")),
            a.out.join(format!("cache-{i}")),
        );
        if !warm {
            for d in [&out, &cache] {
                if d.exists() {
                    std::fs::remove_dir_all(d)
                        .with_context(|| format!("clearing {}", d.display()))?;
                }
            }
        }
        let (code, t) = crate::cmd_demo::run_timed(crate::cmd_demo::DemoArgs {
            out,
            seed: 0,
            scene: None,
            cache_dir: Some(cache),
            root: a.root.clone(),
            quiet: true,
            record: None,
        })?;
        anyhow::ensure!(code == ExitCode::SUCCESS, "demo run {i} failed");
        Ok(t)
    };
    let mut cold = Vec::new();
    for i in 0..a.runs {
        let t = demo(i, false)?;
        eprintln!("cold run {}: {:.1} s", i + 1, t.total);
        cold.push(t);
    }
    let warm = demo(0, true)?;
    let phase = |f: fn(&crate::cmd_demo::DemoTimings) -> f64| spread(cold.iter().map(f).collect());
    let rows = [
        ("synth", phase(|t| t.synth)),
        ("pipeline", phase(|t| t.pipeline)),
        ("eval", phase(|t| t.eval)),
        ("total", phase(|t| t.total)),
    ];
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut text = format!(
        "ras demo (small scene, seed 0): {} cold runs (fresh scene, empty cache), {threads} CPU threads\n\
         | phase | min (s) | median (s) | max (s) |\n| --- | --- | --- | --- |\n",
        a.runs
    );
    for (name, [lo, med, hi]) in &rows {
        text.push_str(&format!("| {name} | {lo:.1} | {med:.1} | {hi:.1} |\n"));
    }
    text.push_str(&format!(
        "warm rerun (scene and cache kept): pipeline {:.1} s, eval {:.1} s, total {:.1} s\n\
         target: total under 120 s on 2 cores from a warm build\n",
        warm.pipeline, warm.eval, warm.total
    ));
    let json = serde_json::json!({
        "schema": "ras.bench-demo/1",
        "threads": threads,
        "cold": cold,
        "warm": warm,
        "median_total_seconds": rows[3].1[1],
    });
    cmd_run::write_atomic(
        &a.out.join("bench-demo.json"),
        &serde_json::to_vec_pretty(&json)?,
    )?;
    print!("{text}");
    Ok(ExitCode::SUCCESS)
}

#[derive(Args)]
pub struct BenchArgs {
    #[arg(long, default_value = "small")]
    pub preset: String,
    /// Number of scenes (seeds S..S+N, S = --first-seed).
    #[arg(long, default_value_t = 1)]
    pub scenes: u64,
    /// First scene seed. Keep development seeds and reported seeds apart: tune on some, then
    /// report on others the method was never run on (e.g. --first-seed 1000).
    #[arg(long, default_value_t = 0)]
    pub first_seed: u64,
    /// Frames per scene (default: the preset's).
    #[arg(long)]
    pub frames: Option<usize>,
    /// Frame size of the generated scenes.
    #[arg(long, default_value_t = 640)]
    pub width: u32,
    #[arg(long, default_value_t = 480)]
    pub height: u32,
    /// Graphs to compare (the first is the reference row).
    #[arg(long, num_args = 1.., required = true)]
    pub graphs: Vec<PathBuf>,
    /// Run config (default: the `realistic` simulation, the benchmark's default preset;
    /// configs/synthetic.yaml is the `easy` one).
    #[arg(long, default_value = "configs/synthetic-realistic.yaml")]
    pub config: PathBuf,
    #[arg(long, short = 'o')]
    pub out: PathBuf,
    #[arg(long)]
    pub cache_dir: Option<PathBuf>,
    /// Run again the runs that failed in an earlier `bench run` into the same --out (done
    /// runs are kept either way; a failed one stays failed without this).
    #[arg(long)]
    pub retry_failed: bool,
    #[command(flatten)]
    pub metrics: MetricArgs,
}

pub fn bench(cmd: BenchCmd) -> Result<ExitCode> {
    let a = match cmd {
        BenchCmd::Run(a) => a,
        BenchCmd::Demo(d) => return bench_demo(d),
        BenchCmd::Batch(b) => return cmd_batch::bench_batch(b),
        BenchCmd::Stages(s) => return crate::cmd_timing::stages(s),
        BenchCmd::Models(m) => return crate::cmd_timing::models(m),
        BenchCmd::Record(r) => return crate::cmd_bench_record::run(r),
    };
    std::fs::create_dir_all(&a.out)?;
    let mut scenes = Vec::new();
    let seeds = a.first_seed..a.first_seed + a.scenes;
    // Inclusive, as people write seed lists ("seeds 1000-1009"), not Rust's half-open range.
    let seed_range = match a.scenes {
        0 => "no seeds".to_string(),
        1 => format!("seed {}", seeds.start),
        _ => format!("seeds {}-{}", seeds.start, seeds.end - 1),
    };
    for seed in seeds.clone() {
        let scene = a.out.join(format!("scenes/{}-{seed}", a.preset));
        if !scene.join("gt/scene.json").exists() {
            cmd_synth::run(cmd_synth::SynthArgs {
                seed,
                preset: a.preset.parse()?,
                out: scene.clone(),
                frames: a.frames,
                width: a.width,
                height: a.height,
                hfov: None,
                no_video: true,
            })?;
        }
        scenes.push(scene);
    }
    // Scenes × graphs is a batch: one item per run under runs/, through one cache.
    let layout = cmd_batch::Layout::new(&a.out.join("runs"))?;
    let cache = Cache::open(&Cache::default_dir(a.cache_dir.as_deref()))?;
    let items = batch_manifest::from_inputs(
        &scenes,
        batch_manifest::Defaults {
            graphs: a.graphs.clone(),
            config: a.config.clone(),
            sets: vec![],
        },
        &cache,
    )?;
    let summary = cmd_batch::run_items(
        &layout,
        &items,
        a.cache_dir.as_deref(),
        a.retry_failed,
        1,
        false,
    )?;
    drop(cache);
    anyhow::ensure!(
        summary.failed == 0 && !summary.interrupted,
        "{} of {} runs failed; see {}",
        summary.failed,
        items.len(),
        layout.out.join("batch.json").display()
    );
    let store = figure_store(a.cache_dir.as_deref());
    let c = cmd_batch::collect_items(
        &layout,
        &items,
        Some(&a.metrics),
        store
            .as_ref()
            .map(|s| s as &dyn ras_eval::mujoco::FigureStore),
    )?;
    let (groups, rows, timings) = (c.groups, c.rows, c.timings);
    let md = format!(
        "Mean over {} {} scene(s) ({seed_range}):\n\n{}",
        a.scenes,
        a.preset,
        ras_eval::markdown_table_mean(&groups)
    );
    cmd_run::write_atomic(&a.out.join("table.md"), md.as_bytes())?;
    let ci = format!(
        "Mean ± 95% CI (Student t) over {} {} scene(s) ({seed_range}):\n\n{}",
        a.scenes,
        a.preset,
        ras_eval::markdown_table_ci(&groups)
    );
    cmd_run::write_atomic(&a.out.join("table-ci.md"), ci.as_bytes())?;
    let paired = format!(
        "Each graph minus {} on the same scene, mean ± 95% CI over {} {} scene(s) ({seed_range}); \
         `worse`/`better`: the interval excludes 0 in that direction:\n\n{}",
        groups.first().map_or("-", |g| g.0.as_str()),
        a.scenes,
        a.preset,
        ras_eval::markdown_table_paired(&groups)
    );
    cmd_run::write_atomic(&a.out.join("table-paired.md"), paired.as_bytes())?;
    let paired_json = serde_json::json!({
        "schema": "ras.paired/1",
        "reference": groups.first().map(|g| g.0.clone()),
        "preset": a.preset,
        "seeds": seeds.clone().collect::<Vec<_>>(),
        "differences": ras_eval::paired_differences(&groups),
    });
    cmd_run::write_atomic(
        &a.out.join("paired.json"),
        &serde_json::to_vec_pretty(&paired_json)?,
    )?;
    cmd_run::write_atomic(
        &a.out.join("table.csv"),
        ras_eval::csv_table_mean(&groups).as_bytes(),
    )?;
    cmd_run::write_atomic(
        &a.out.join("table-per-scene.md"),
        ras_eval::markdown_table(&rows).as_bytes(),
    )?;
    cmd_run::write_atomic(
        &a.out.join("table-per-scene.csv"),
        ras_eval::csv_table(&rows).as_bytes(),
    )?;
    cmd_run::write_atomic(&a.out.join("timings.csv"), timings.as_bytes())?;
    print!("{md}\n{ci}\n{paired}");
    Ok(ExitCode::SUCCESS)
}
