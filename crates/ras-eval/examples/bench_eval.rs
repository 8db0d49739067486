//! Evaluation speed per preset, and how it grows with the number of objects.
//!
//! `cargo run -p ras-eval --release --example bench_eval -- [--presets small,medium,hard]
//! [--scenes DIR] [--seed 7] [--tiles 1,4,16] [--fast]`
//!
//! For each preset, evaluates a C3DR-Synth scene (seed 7, the preset's frames at 640x480,
//! generated into `--scenes DIR/<preset>-<seed>` unless already there, else into a temporary
//! folder) against its own ground truth turned by 180° of yaw with a few objects displaced
//! (ground truth as prediction, perturbed: no pipeline run is needed to time the evaluation),
//! with the default (full) options, and prints wall and CPU seconds and the time of every
//! stage. Then tiles the last preset's scene side by side (`--tiles`: copies on a grid,
//! ground truth and prediction alike) and prints seconds per object, which stays flat when
//! the evaluation is linear in objects. CPU seconds (user + system, from /proc) are printed
//! beside wall time because on a shared machine the wall time mostly measures the load.
//!
//! Every scene is evaluated twice, `cold` (an empty reference store: the ground truth's
//! renders and sampling floor are computed) and `warm` (the store the cold run filled, as for
//! a second graph on the same scene or a re-evaluation). With `--pred DIR --gt DIR` it also
//! times the whole `ras eval` path on a real prediction folder (with the MuJoCo settle test of
//! its `sim/` export and of the ground truth's), cold and then warm twice.

use std::path::PathBuf;
use std::time::Instant;

use nalgebra::{UnitQuaternion, Vector3};
use ras_eval::gt_figures::{ground_truth_digest, FigureStore, MemoryFigureStore};
use ras_eval::prediction::{PredObject, Prediction};
use ras_eval::{evaluate_loaded_with, evaluate_with, EvalOptions};
use ras_scene::Sim3;
use ras_synth::loader::LoadedScene;
use ras_synth::{Preset, Relation, SupportTarget, SynthOptions};

/// `tiles` copies of the scene on a grid, `stride` metres apart (ids offset by 1000 per copy).
fn tiled(s: &LoadedScene, tiles: usize, stride: f64) -> LoadedScene {
    let mut out = s.clone();
    out.gt.objects.clear();
    out.meshes.clear();
    let cols = (tiles as f64).sqrt().ceil() as usize;
    for t in 0..tiles {
        let shift = Vector3::new((t % cols) as f64 * stride, (t / cols) as f64 * stride, 0.0);
        for (o, m) in s.gt.objects.iter().zip(&s.meshes) {
            let mut o = o.clone();
            o.id += 1000 * t as u32;
            for k in 0..3 {
                o.pose.translation[k] += shift[k];
            }
            for r in &mut o.relations {
                if let Relation::SupportedBy {
                    target: SupportTarget::Object(id),
                } = r
                {
                    *id += 1000 * t as u32;
                }
            }
            out.gt.objects.push(o);
            out.meshes.push(m.clone());
        }
    }
    out
}

/// The ground truth as a prediction: room frame turned by 180° and scaled, three objects off.
fn prediction(s: &LoadedScene) -> Prediction {
    let w2r = Sim3::new(
        1.1,
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 180f64.to_radians()),
        Vector3::new(0.3, -0.2, 0.0),
    );
    let mut objects = Vec::new();
    let mut relations = Vec::new();
    for (i, (o, m)) in s.gt.objects.iter().zip(&s.meshes).enumerate() {
        let mut pose = o.pose.to_sim3();
        if i % 10 == 3 {
            pose.translation += Vector3::new(0.04, -0.03, 0.0);
        }
        objects.push(PredObject {
            id: u64::from(o.id),
            label: o.label.clone(),
            mesh: m.clone(),
            pose: w2r.compose(&pose),
        });
        relations.extend(o.relations.iter().map(|r| r.to_edge(o.id)));
    }
    Prediction {
        dir: PathBuf::from("(in memory)"),
        objects,
        relations,
        walls: Vec::new(),
        run: None,
        categories: None,
    }
}

/// User + system CPU seconds of this process so far (Linux /proc; `None` elsewhere).
fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the command name (which is parenthesised and may contain spaces).
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    // USER_HZ is 100 on every Linux configuration that matters here.
    Some(ticks / 100.0)
}

/// Evaluates `s` against its perturbed self through `store`; returns (report, wall seconds,
/// CPU seconds). The digest is inside the timing, as `ras eval` computes it per evaluation.
fn timed(
    s: &LoadedScene,
    opts: &EvalOptions,
    store: &MemoryFigureStore,
) -> (ras_eval::EvalReport, f64, Option<f64>) {
    let p = prediction(s);
    let c0 = cpu_seconds();
    let t = Instant::now();
    let digest = ground_truth_digest(s);
    let store: &dyn FigureStore = store;
    let r = evaluate_loaded_with(&p, s, opts, t, Some((store, &digest))).expect("evaluate");
    let wall = t.elapsed().as_secs_f64();
    let cpu = c0.zip(cpu_seconds()).map(|(a, b)| b - a);
    (r, wall, cpu)
}

/// CPU seconds of finished child processes (the MuJoCo check script), from /proc.
fn children_cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    Some((f.get(13)?.parse::<f64>().ok()? + f.get(14)?.parse::<f64>().ok()?) / 100.0)
}

/// The whole `ras eval` path on a prediction folder: cold, then warm twice.
fn folder(pred: &std::path::Path, gt: &std::path::Path, opts: &EvalOptions) {
    let store = MemoryFigureStore::default();
    println!(
        "\n`ras eval` path on {} against {}:\n",
        pred.display(),
        gt.display()
    );
    println!("| run | eval wall (s) | CPU, this process (s) | CPU, MuJoCo script (s) | GT settle cached | GT renders cached | floor cached |");
    println!("| --- | --- | --- | --- | --- | --- | --- |");
    for run in ["cold", "warm", "warm"] {
        let (c0, k0) = (cpu_seconds(), children_cpu_seconds());
        let t = Instant::now();
        let r = evaluate_with(pred, gt, opts, Some(&store)).expect("evaluate");
        let wall = t.elapsed().as_secs_f64();
        let cpu = c0.zip(cpu_seconds()).map(|(a, b)| b - a);
        let kids = k0.zip(children_cpu_seconds()).map(|(a, b)| b - a);
        println!(
            "| {run} | {wall:.2} | {} | {} | {} | {} | {} |",
            fmt_cpu(cpu),
            fmt_cpu(kids),
            r.mujoco.ground_truth_cached,
            r.visual.ground_truth_cached,
            r.geometric.scene.sampling_floor.cached
        );
        eprintln!("  {run}: {}", stage_list(&r.eval_stage_seconds, 2));
    }
}

/// `stage seconds, stage seconds, ...` with `decimals` digits.
fn stage_list(stages: &[ras_eval::report::StageTime], decimals: usize) -> String {
    let cols: Vec<String> = stages
        .iter()
        .map(|s| format!("{} {:.*}", s.stage, decimals, s.seconds))
        .collect();
    cols.join(", ")
}

fn fmt_cpu(c: Option<f64>) -> String {
    c.map_or("-".into(), |c| format!("{c:.2}"))
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let arg = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .cloned()
    };
    let list = |name: &str, default: &str| -> Vec<String> {
        arg(name)
            .unwrap_or_else(|| default.into())
            .split(',')
            .filter(|t| !t.is_empty())
            .map(String::from)
            .collect()
    };
    let tiles: Vec<usize> = list("--tiles", "1,4,16")
        .iter()
        .map(|t| t.parse().expect("--tiles: comma-separated counts"))
        .collect();
    let presets = list("--presets", "small,medium,hard");
    let seed: u64 = arg("--seed").map_or(7, |s| s.parse().expect("--seed: an integer"));
    let opts = if args.iter().any(|a| a == "--fast") {
        EvalOptions::fast()
    } else {
        EvalOptions::default()
    };
    if let (Some(p), Some(g)) = (arg("--pred"), arg("--gt")) {
        folder(p.as_ref(), g.as_ref(), &opts);
    }
    let tmp = tempfile::tempdir().expect("temporary folder");
    let root = arg("--scenes").map_or_else(|| tmp.path().to_path_buf(), PathBuf::from);
    let threads = rayon::current_num_threads();
    println!(
        "eval bench: {threads} threads, scene_samples {}, object_samples {}, view_stride {}, render {}",
        opts.scene_samples,
        opts.object_samples,
        opts.view_stride,
        if opts.render_width == 0 {
            "at the cameras' size".to_string()
        } else {
            format!("{}x{}", opts.render_width, opts.render_height)
        }
    );
    println!("\n| preset | objects | views | run | eval wall (s) | eval CPU (s) | yaw | F1 | CD (m) | PSNR | SSIM |");
    println!("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |");
    let mut last = None;
    let mut stages = Vec::new();
    for name in &presets {
        let preset: Preset = name.parse().expect("--presets: small, medium or hard");
        let dir = root.join(format!("{name}-{seed}"));
        if !dir.join("gt/scene.json").exists() {
            let t = Instant::now();
            let so = SynthOptions {
                video: false,
                ..SynthOptions::default()
            };
            ras_synth::run_synth(seed, preset, &dir, &so).expect("synthesise the scene");
            eprintln!(
                "synthesised {name}-{seed} in {:.1} s",
                t.elapsed().as_secs_f64()
            );
        }
        let scene = ras_synth::load_scene(&dir).expect("load the scene");
        let store = MemoryFigureStore::default();
        for run in ["cold", "warm"] {
            let (r, wall, cpu) = timed(&scene, &opts, &store);
            println!(
                "| {name} | {} | {} | {run} | {wall:.2} | {} | {} | {:.3} | {:.4} | {} | {} |",
                scene.gt.objects.len(),
                r.visual.views.len(),
                fmt_cpu(cpu),
                r.alignment.yaw_degrees,
                r.textual.instances.f1,
                r.geometric.scene.aligned.chamfer,
                r.visual.psnr.map_or("-".into(), |v| format!("{v:.3}")),
                r.visual.ssim.map_or("-".into(), |v| format!("{v:.4}")),
            );
            stages.push((format!("{name} {run}"), r.eval_stage_seconds.clone()));
        }
        last = Some(scene);
    }
    println!("\nstages (wall s):");
    for (name, st) in &stages {
        println!("  {name}: {}", stage_list(st, 3));
    }
    let Some(scene) = last else { return };
    let width = scene.gt.room.width.max(scene.gt.room.depth) + 2.0;
    println!(
        "\ntiled {} (copies on a grid):\n\n| copies | objects | eval wall (s) | eval CPU (s) | ms per object (wall) | ms per object (CPU) | yaw | F1 | CD (m) |",
        presets.last().map_or("", String::as_str)
    );
    println!("| --- | --- | --- | --- | --- | --- | --- | --- | --- |");
    for &k in &tiles {
        let s = tiled(&scene, k, width);
        // Cold: a tiled scene is new content.
        let (r, wall, cpu) = timed(&s, &opts, &MemoryFigureStore::default());
        let n = s.gt.objects.len() as f64;
        println!(
            "| {k} | {} | {wall:.2} | {} | {:.1} | {} | {} | {:.3} | {:.4} |",
            s.gt.objects.len(),
            fmt_cpu(cpu),
            1000.0 * wall / n,
            cpu.map_or("-".into(), |c| format!("{:.1}", 1000.0 * c / n)),
            r.alignment.yaw_degrees,
            r.textual.instances.f1,
            r.geometric.scene.aligned.chamfer
        );
        eprintln!(
            "  {k} copies, stages: {}",
            stage_list(&r.eval_stage_seconds, 2)
        );
    }
}
