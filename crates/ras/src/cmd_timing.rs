//! `ras bench stages` (a finished run's time per pipeline stage, from its run.json) and
//! `ras bench models` (load time and latency of each configured ONNX model on its execution
//! provider). Both print tables on whatever machine they run, so CPU and GPU figures come from
//! one tool.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::Args;
use ras_backends::{GeometryBackend, Matcher, Segmenter};
use ras_engine::report::RunReport;
use ras_scene::Image;

use crate::common;

#[derive(Args)]
pub struct StagesArgs {
    /// Output folders of `ras run` (each holds run.json).
    #[arg(required = true)]
    pub runs: Vec<PathBuf>,
}

/// The stage of scope records, whose time is their inner nodes' (not summed per stage).
const SCOPE: &str = "(scope)";

/// The paper's stage (Section 3) of a node type.
fn stage(node_type: &str) -> &'static str {
    match node_type {
        "geometry.lift" => return "4 alignment",
        // An `iterate` scope's record spans its inner nodes' runs (listed under their stages).
        "iterate" => return SCOPE,
        _ => {}
    }
    // A plugin's stand-in for a built-in (`plugin.solve.umeyama`) counts under the built-in's stage.
    let node_type = node_type.strip_prefix("plugin.").unwrap_or(node_type);
    match node_type.split('.').next().unwrap_or("") {
        "io" => "input",
        "geometry" | "frames" | "discovery" => "1 discovery",
        "segment" | "dedup" => "2 deduplication",
        "view" | "asset" => "3 view + asset",
        "align" | "render" | "match" | "solve" | "score" => "4 alignment",
        "refine" => "5 refinement",
        "export" => "export",
        _ => "other",
    }
}

/// One table per run: a row per node type (fanned-out nodes summed over objects), its stage,
/// and its share of the run's wall time. Per-object stages run concurrently, so their summed
/// seconds can exceed their share of the wall time; the table says so.
pub fn stages(a: StagesArgs) -> Result<ExitCode> {
    for dir in &a.runs {
        let path = if dir.is_dir() {
            dir.join("run.json")
        } else {
            dir.clone()
        };
        let bytes = std::fs::read(&path).with_context(|| format!("reading {}", path.display()))?;
        let r: RunReport = serde_json::from_slice(&bytes)
            .with_context(|| format!("{}: not a ras run report", path.display()))?;
        print!("{}", stages_table(&r, &path.display().to_string()));
    }
    Ok(ExitCode::SUCCESS)
}

fn stages_table(r: &RunReport, name: &str) -> String {
    use std::collections::BTreeMap;
    let mut rows: BTreeMap<(&'static str, String), (usize, f64, f64)> = BTreeMap::new();
    for n in &r.nodes {
        let e = rows
            .entry((stage(&n.type_name), n.type_name.clone()))
            .or_default();
        e.0 += 1;
        e.1 += n.seconds;
        e.2 = e.2.max(n.seconds);
    }
    let mut out = format!(
        "{name}: status {}, wall {:.1} s, {} node runs\n",
        crate::cmd_plugins::wire_name(&r.status),
        r.seconds,
        r.nodes.len()
    );
    out.push_str(&format!(
        "{:<16} {:<28} {:>5} {:>10} {:>9} {:>7}\n",
        "stage", "node type", "runs", "total (s)", "max (s)", "% wall"
    ));
    let mut by_stage: BTreeMap<&str, f64> = BTreeMap::new();
    for ((st, ty), (runs, total, max)) in &rows {
        if *st != SCOPE {
            *by_stage.entry(st).or_default() += total;
        }
        out.push_str(&format!(
            "{st:<16} {ty:<28} {runs:>5} {total:>10.2} {max:>9.2} {:>7.1}\n",
            100.0 * total / r.seconds.max(1e-9)
        ));
    }
    out.push_str("per stage (s):");
    for (st, t) in &by_stage {
        out.push_str(&format!(" {st} {t:.1};"));
    }
    out.push_str(
        "\n(per-object nodes run concurrently: their totals are summed over objects and can \
         exceed their share of the wall time)\n\n",
    );
    out
}

#[derive(Args)]
pub struct ModelsArgs {
    /// Backends config (e.g. configs/real-models.yaml); its ONNX backends are timed.
    #[arg(long)]
    pub config: PathBuf,
    /// Timed calls per model after one untimed warm-up call.
    #[arg(long, default_value_t = 5)]
    pub runs: usize,
    /// Frame size of the generated test frames.
    #[arg(long, default_value_t = 640)]
    pub width: u32,
    #[arg(long, default_value_t = 480)]
    pub height: u32,
    /// Frames per geometry call (default: the export's static frame count, else max_frames).
    #[arg(long)]
    pub frames: Option<usize>,
    /// Text prompts per segmentation call.
    #[arg(long, default_value = "chair,table,lamp")]
    pub prompts: String,
    /// Only these sections (geometry, segment, match); default: every ONNX one configured.
    #[arg(long, value_delimiter = ',')]
    pub only: Vec<String>,
}

/// A deterministic textured frame (smooth gradients plus a per-frame shifted checker), so the
/// models see structure rather than a constant image; inference time does not depend on content
/// except through MASt3R's iterative matcher and SAM3's number of detections.
fn test_frame(w: u32, h: u32, k: u32) -> Image {
    let mut img = Image::new(w, h, 3);
    for y in 0..h {
        for x in 0..w {
            let (xs, ys) = (x + 7 * k, y + 3 * k);
            let check = (((xs / 24) + (ys / 24)) % 2) as u8 * 60;
            let p = ((y * w + x) * 3) as usize;
            img.data[p] = ((xs * 255 / (w + 7 * k + 1)) as u8).wrapping_add(check);
            img.data[p + 1] = ((ys * 255 / (h + 3 * k + 1)) as u8).wrapping_add(check / 2);
            img.data[p + 2] = (((xs ^ ys) & 0xff) as u8) / 2 + check;
        }
    }
    img
}

struct Timing {
    what: String,
    provider: String,
    load: f64,
    first: f64,
    calls: Vec<f64>,
    unit: String,
    per_call: f64,
}

fn time_calls(runs: usize, mut f: impl FnMut() -> Result<()>) -> Result<(f64, Vec<f64>)> {
    let t = Instant::now();
    f()?;
    let first = t.elapsed().as_secs_f64();
    let mut calls = Vec::with_capacity(runs);
    for _ in 0..runs {
        let t = Instant::now();
        f()?;
        calls.push(t.elapsed().as_secs_f64());
    }
    Ok((first, calls))
}

fn backend_name(section: &serde_json::Value) -> String {
    section
        .get("backend")
        .and_then(|b| b.as_str())
        .unwrap_or_default()
        .to_string()
}

/// A real backend's typed config: the section without `backend`, with relative `model` / `dir`
/// paths resolved against the config file's folder (as the backend registry does for a run).
fn real_config<T: serde::de::DeserializeOwned>(
    section: &str,
    cfg: Option<&serde_json::Value>,
    base: &std::path::Path,
) -> Result<T> {
    let mut c = cfg.cloned().unwrap_or_else(|| serde_json::json!({}));
    if let Some(m) = c.as_object_mut() {
        m.remove("backend");
        for key in ["model", "dir"] {
            if let Some(serde_json::Value::String(p)) = m.get(key) {
                if std::path::Path::new(p).is_relative() {
                    let abs = base.join(p).display().to_string();
                    m.insert(key.to_string(), serde_json::Value::String(abs));
                }
            }
        }
    }
    serde_json::from_value(c).with_context(|| format!("backends.{section}: bad config"))
}

/// Loads each configured ONNX backend (timed) and times its calls on generated frames.
pub fn models(a: ModelsArgs) -> Result<ExitCode> {
    use ras_backends::mast3r_onnx::{Mast3rOnnx, Mast3rOnnxConfig};
    use ras_backends::sam3_onnx::{Sam3Onnx, Sam3OnnxConfig};
    use ras_backends::vggt_onnx::{VggtOnnx, VggtOnnxConfig};
    anyhow::ensure!(a.runs > 0, "--runs must be at least 1");
    let cfg = common::config(Some(&a.config))?;
    let base = cfg.base_dir.clone();
    let want = |s: &str| {
        (a.only.is_empty() || a.only.iter().any(|o| o == s))
            && cfg
                .backend(s)
                .is_some_and(|c| backend_name(c).ends_with("-onnx"))
    };
    let (w, h) = (a.width, a.height);
    let mut rows: Vec<Timing> = Vec::new();
    if want("geometry") {
        let c: VggtOnnxConfig = real_config("geometry", cfg.backend("geometry"), &base)?;
        let t = Instant::now();
        let m = VggtOnnx::new(c)?;
        let load = t.elapsed().as_secs_f64();
        let s = a.frames.unwrap_or_else(|| m.frames_per_run());
        let frames: Vec<Image> = (0..s as u32).map(|k| test_frame(w, h, k)).collect();
        let (first, calls) = time_calls(a.runs, || {
            m.estimate(&frames)?;
            Ok(())
        })?;
        let med = median(&calls);
        rows.push(Timing {
            what: format!("geometry {}", m.summary()),
            provider: m.summary().rsplit("on ").next().unwrap_or("?").into(),
            load,
            first,
            per_call: med / s as f64,
            unit: format!("frame ({s} per call)"),
            calls,
        });
    }
    if want("segment") {
        let c: Sam3OnnxConfig = real_config("segment", cfg.backend("segment"), &base)?;
        let t = Instant::now();
        let m = Sam3Onnx::new(c)?;
        let load = t.elapsed().as_secs_f64();
        let prompts: Vec<String> = a.prompts.split(',').map(|p| p.trim().to_string()).collect();
        let mut k = 0;
        let (first, calls) = time_calls(a.runs, || {
            k += 1;
            m.segment(&test_frame(w, h, k), &prompts)?;
            Ok(())
        })?;
        let med = median(&calls);
        rows.push(Timing {
            what: format!("segment {}", m.summary()),
            provider: m.summary().rsplit("on ").next().unwrap_or("?").into(),
            load,
            first,
            per_call: med,
            unit: format!("frame ({} prompts)", prompts.len()),
            calls,
        });
    }
    if want("match") {
        let c: Mast3rOnnxConfig = real_config("match", cfg.backend("match"), &base)?;
        let t = Instant::now();
        let m = Mast3rOnnx::new(c)?;
        let load = t.elapsed().as_secs_f64();
        let mut k = 0;
        let mut n_matches = 0;
        let (first, calls) = time_calls(a.runs, || {
            k += 1;
            n_matches = m
                .match_pair(&test_frame(w, h, k), &test_frame(w, h, k + 1), None)?
                .len();
            Ok(())
        })?;
        let med = median(&calls);
        rows.push(Timing {
            what: format!("match {} ({n_matches} matches)", m.summary()),
            provider: m.summary().rsplit("on ").next().unwrap_or("?").into(),
            load,
            first,
            per_call: med,
            unit: "pair".into(),
            calls,
        });
    }
    anyhow::ensure!(
        !rows.is_empty(),
        "{}: no ONNX backend (vggt-onnx, sam3-onnx, mast3r-onnx) selected",
        a.config.display()
    );
    println!(
        "{:<10} {:>8} {:>9} {:>9} {:>9} {:>9}  {:<22} model",
        "provider", "load (s)", "first (s)", "min (s)", "med (s)", "max (s)", "median per"
    );
    for r in &rows {
        let mut s = r.calls.clone();
        s.sort_by(f64::total_cmp);
        println!(
            "{:<10} {:>8.2} {:>9.3} {:>9.3} {:>9.3} {:>9.3}  {:<22} {}",
            r.provider,
            r.load,
            r.first,
            s[0],
            median(&r.calls),
            s[s.len() - 1],
            format!("{:.3} s / {}", r.per_call, r.unit),
            r.what
        );
    }
    Ok(ExitCode::SUCCESS)
}

fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    s[s.len() / 2]
}

#[cfg(test)]
mod tests {
    use super::*;
    use ras_engine::report::{NodeRecord, NodeStatus, RunStatus};

    fn node(id: &str, ty: &str, s: f64) -> NodeRecord {
        NodeRecord {
            id: id.into(),
            object: None,
            type_name: ty.into(),
            status: NodeStatus::Computed,
            seconds: s,
            saved_seconds: None,
            error: None,
        }
    }

    #[test]
    fn stages_sum_fanned_out_nodes_and_give_their_share_of_the_wall_time() {
        let r = RunReport {
            schema: "ras.run/1".into(),
            graph: "g.yaml".into(),
            graph_hash: "h".into(),
            status: RunStatus::Ok,
            seconds: 10.0,
            nodes: vec![
                node("geometry", "geometry.estimate", 4.0),
                node("objects/pose", "align.render_match_optimize", 1.5),
                node("objects/pose", "align.render_match_optimize", 2.5),
            ],
        };
        let t = stages_table(&r, "run");
        let geo = t.lines().find(|l| l.contains("geometry.estimate")).unwrap();
        assert!(
            geo.starts_with("1 discovery") && geo.ends_with("40.0"),
            "{t}"
        );
        let pose = t.lines().find(|l| l.contains("align.")).unwrap();
        let cols: Vec<&str> = pose.split_whitespace().collect();
        assert_eq!(
            cols[2..],
            ["align.render_match_optimize", "2", "4.00", "2.50", "40.0"]
        );
        assert!(t.contains("4 alignment 4.0;"), "{t}");
    }

    #[test]
    fn test_frames_differ_between_frames_and_are_not_flat() {
        let (a, b) = (test_frame(64, 48, 0), test_frame(64, 48, 1));
        assert_ne!(a.data, b.data);
        let min = *a.data.iter().min().unwrap();
        let max = *a.data.iter().max().unwrap();
        assert!(max - min > 100);
    }
}
