//! `ras bench record`: what `--record` costs, and that a run without it costs nothing extra.
//!
//! The same cold pipeline run (small synthetic scene, empty cache each time, so both compute
//! every node and store every result) without a recorder and with `--record`, alternating
//! which goes first, side by side in one invocation. The cost of recording's hooks in a run
//! without a recorder is the number of artefacts the nodes would emit (counted by the recorded
//! run) times the measured cost of one `emit` with no recorder (a branch on an `Option`; the
//! closure that would build the artefact is never called).

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::Args;

use crate::{cmd_demo, cmd_run, cmd_synth};

#[derive(Args)]
pub struct BenchRecordArgs {
    /// Pairs of runs (one without, one with the recorder).
    #[arg(long, default_value_t = 3)]
    pub runs: usize,
    #[arg(long, short = 'o', default_value = "out/bench-record")]
    pub out: PathBuf,
    /// Seed of the small synthetic scene.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Repository root holding graphs/ and configs/ (default: found from the current folder).
    #[arg(long)]
    pub root: Option<PathBuf>,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Seconds per `emit` call in a context without a recorder.
fn emit_cost_without_recorder() -> f64 {
    use ras_nodes::record::{emit, Artefact};
    let params = ras_engine::params::Params::default();
    let keys = [1usize, 2, 3];
    let n = 20_000_000u64;
    ras_engine::NodeContext::standalone("bench", &params, |ctx| {
        let t = Instant::now();
        for _ in 0..n {
            emit(std::hint::black_box(ctx), || {
                Artefact::Keyframes(std::hint::black_box(&keys))
            });
        }
        t.elapsed().as_secs_f64() / n as f64
    })
}

pub fn run(a: BenchRecordArgs) -> Result<ExitCode> {
    anyhow::ensure!(a.runs > 0, "--runs must be at least 1");
    anyhow::ensure!(
        cfg!(feature = "record"),
        "this ras was built without recording (cargo feature `record`)"
    );
    let root = match a.root.clone() {
        Some(r) => r,
        None => cmd_demo::find_root(&std::env::current_dir()?)
            .context("cannot find graphs/replicate.yaml above the current folder; pass --root")?,
    };
    std::fs::create_dir_all(&a.out)?;
    let scene = a.out.join(format!("scene-{}", a.seed));
    if !scene.join("gt/scene.json").exists() {
        cmd_synth::run(cmd_synth::SynthArgs {
            seed: a.seed,
            preset: "small".parse()?,
            out: scene.clone(),
            frames: None,
            width: 640,
            height: 480,
            hfov: None,
            no_video: false,
        })?;
    }
    let one = |record: bool, i: usize| -> Result<(f64, u64)> {
        let name = if record { "on" } else { "off" };
        let out = a.out.join(format!("{name}-{i}"));
        let cache = a.out.join(format!("cache-{name}-{i}"));
        for d in [&out, &cache] {
            if d.exists() {
                std::fs::remove_dir_all(d).with_context(|| format!("clearing {}", d.display()))?;
            }
        }
        let mut args = cmd_run::RunArgs::on_input(
            root.join("graphs/replicate.yaml"),
            &scene,
            out.clone(),
            root.join("configs/synthetic.yaml"),
            Some(cache.clone()),
            true,
        );
        if record {
            args.record = Some(out.join("run.rrd"));
        }
        let t = Instant::now();
        let code = cmd_run::run(args)?;
        let secs = t.elapsed().as_secs_f64();
        anyhow::ensure!(code == ExitCode::SUCCESS, "run {name}-{i} failed");
        let bytes = std::fs::metadata(out.join("run.rrd")).map_or(0, |m| m.len());
        // The cache of a bench run is large and of no further use.
        std::fs::remove_dir_all(&cache).ok();
        Ok((secs, bytes))
    };
    let (mut off, mut on, mut sizes) = (Vec::new(), Vec::new(), Vec::new());
    for i in 0..a.runs {
        // Alternate the order so that a drift in machine load hits both sides alike.
        for record in if i % 2 == 0 {
            [false, true]
        } else {
            [true, false]
        } {
            let (s, bytes) = one(record, i)?;
            eprintln!(
                "pair {}: {} {s:.1} s",
                i + 1,
                if record {
                    "with --record   "
                } else {
                    "without --record"
                }
            );
            if record {
                on.push(s);
                sizes.push(bytes);
            } else {
                off.push(s);
            }
        }
    }
    let artefacts = crate::record::last_artefacts();
    let per_emit = emit_cost_without_recorder();
    let hooks = artefacts as f64 * per_emit;
    let (m_off, m_on) = (median(off.clone()), median(on.clone()));
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut text = format!(
        "ras bench record: small scene seed {}, {} pairs of cold runs (empty cache each), {threads} CPU threads\n\
         | run | median (s) | runs (s) |\n| --- | --- | --- |\n",
        a.seed, a.runs
    );
    let list = |v: &[f64]| {
        v.iter()
            .map(|s| format!("{s:.1}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    text.push_str(&format!(
        "| without --record | {m_off:.1} | {} |\n",
        list(&off)
    ));
    text.push_str(&format!("| with --record | {m_on:.1} | {} |\n", list(&on)));
    text.push_str(&format!(
        "recording: {artefacts} artefacts, {:.1} MB; costs {:+.1} s ({:+.0}%) on the median\n\
         without --record: {artefacts} emit calls × {:.2} ns (no recorder: one branch, nothing built) = {:.3} µs per run\n",
        sizes.iter().copied().max().unwrap_or(0) as f64 / 1e6,
        m_on - m_off,
        (m_on / m_off - 1.0) * 100.0,
        per_emit * 1e9,
        hooks * 1e6,
    ));
    let json = serde_json::json!({
        "schema": "ras.bench-record/1",
        "seed": a.seed,
        "threads": threads,
        "without_record_seconds": off,
        "with_record_seconds": on,
        "recording_bytes": sizes,
        "artefacts": artefacts,
        "emit_without_recorder_seconds": per_emit,
        "hooks_without_recorder_seconds_per_run": hooks,
    });
    cmd_run::write_atomic(
        &a.out.join("bench-record.json"),
        &serde_json::to_vec_pretty(&json)?,
    )?;
    print!("{text}");
    Ok(ExitCode::SUCCESS)
}
