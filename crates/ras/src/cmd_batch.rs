//! `ras batch`: many inputs × graphs, each one `ras run` into `OUT/<item-id>/`, locally or as a
//! Slurm array job, through one shared cache.
//!
//! State of a batch folder:
//!
//! ```text
//! OUT/batch.json              every item's status, time and output (ras.batch/1), rewritten
//!                             atomically after every change; an aggregate of the records below
//! OUT/<item-id>/              the item's `ras run` output (run.json, scene.glb, ...)
//! OUT/.batch/items.json       the resolved items (absolute paths), what array tasks read
//! OUT/.batch/status/<id>.json one record per item, written only by the process running it
//! OUT/.batch/slurm/           job scripts, submissions, task logs
//! ```
//!
//! Per-item records are the truth and each has a single writer, so array tasks on many hosts
//! never write the same file; `batch.json` is rebuilt from them (by whoever changed one, and by
//! `status`/`collect`), always as a complete file.

use std::collections::{BTreeMap, VecDeque};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use ras_engine::cache::Cache;
use serde::{Deserialize, Serialize};

use crate::batch_manifest::{self, Defaults, Item};
use crate::cmd_eval::MetricArgs;
use crate::{batch_slurm, cmd_run};

pub const LONG_ABOUT: &str = "\
Run many inputs (videos, frame folders, C3DR-Synth scenes) through one or more graphs.

MANIFEST is a text file with one input path per line, a CSV (header: input[,graph,config,set]),
a YAML file (items, or a glob crossed with graphs; see README \"Many videos / a cluster\"), or a
glob pattern such as 'videos/*.mp4'. Items without their own graph run once per --graph.

Each item is one `ras run` into OUT/<item-id>/; the id is derived from the input's content, the
graph, the config and the --set overrides, so it does not change when the data moves.
OUT/batch.json records every item's status (pending, queued, running, done, degraded, failed),
time and output. Re-running the same command skips finished items and resumes the others from
the cache; failed items are retried with --retry-failed.

Exit codes: 0 every item done (or degraded), 1 error before running, 2 usage, 3 some item failed,
130 interrupted.";

#[derive(Subcommand)]
pub enum BatchCmd {
    /// Run the items of a manifest here, --jobs at a time.
    #[command(long_about = LONG_ABOUT)]
    Run(RunArgs),
    /// Submit the unfinished items as one Slurm array job (sbatch --array).
    #[command(long_about = batch_slurm::SUBMIT_ABOUT)]
    Submit(batch_slurm::SubmitArgs),
    /// Per-item status of a batch folder, with the Slurm jobs' state (squeue, sacct).
    Status(StatusArgs),
    /// Tables over all items: OUT/table.md/.csv; C3DR tables where items have ground truth.
    Collect(CollectArgs),
    /// Run the items of one Slurm array task (what the job script calls).
    #[command(hide = true)]
    Task(batch_slurm::TaskArgs),
}

/// What selects and configures the items (shared by run and submit).
#[derive(Args, Clone)]
pub struct ItemArgs {
    /// Manifest file (text, CSV or YAML) or a glob pattern.
    pub manifest: String,
    /// Batch folder.
    #[arg(long, short = 'o')]
    pub out: PathBuf,
    /// Graph(s) for items that name none; repeatable.
    #[arg(long = "graph", value_name = "GRAPH")]
    pub graphs: Vec<PathBuf>,
    /// Config for items that name none.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Param override for every item (before the item's own); repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Shared cache folder (default: RAS_CACHE_DIR, else the user's cache folder).
    #[arg(long)]
    pub cache_dir: Option<PathBuf>,
    /// Also rerun items that failed before.
    #[arg(long)]
    pub retry_failed: bool,
}

#[derive(Args)]
pub struct RunArgs {
    #[command(flatten)]
    pub items: ItemArgs,
    /// Items run at once. Each item has its own scheduler: the CPU threads are split between
    /// them, and the config's gpu/net limits apply per item.
    #[arg(long, short = 'j', default_value_t = 1)]
    pub jobs: usize,
    /// No progress bar and no per-item lines.
    #[arg(long, short = 'q')]
    pub quiet: bool,
}

#[derive(Args)]
pub struct StatusArgs {
    /// Batch folder.
    pub out: PathBuf,
}

#[derive(Args)]
pub struct CollectArgs {
    /// Batch folder.
    pub out: PathBuf,
    /// Do not evaluate items against ground truth (only the status table).
    #[arg(long)]
    pub no_eval: bool,
    /// Cache that keeps the ground truths' reference figures between evaluations (default:
    /// the run cache, as `ras batch run`).
    #[arg(long, value_name = "DIR")]
    pub cache_dir: Option<PathBuf>,
    #[command(flatten)]
    pub metrics: MetricArgs,
}

/// An item's state.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ItemStatus {
    Pending,
    Queued,
    Running,
    Done,
    Degraded,
    Failed,
}

impl ItemStatus {
    pub fn finished(self) -> bool {
        matches!(self, ItemStatus::Done | ItemStatus::Degraded)
    }
    pub fn name(self) -> &'static str {
        match self {
            ItemStatus::Pending => "pending",
            ItemStatus::Queued => "queued",
            ItemStatus::Running => "running",
            ItemStatus::Done => "done",
            ItemStatus::Degraded => "degraded",
            ItemStatus::Failed => "failed",
        }
    }
}

/// One item's record (`OUT/.batch/status/<id>.json`).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Record {
    pub id: String,
    pub status: ItemStatus,
    /// Wall time of the last attempt.
    pub seconds: f64,
    pub attempts: u32,
    pub host: String,
    pub pid: u32,
    /// `JOBID_TASK` when run by a Slurm array task.
    pub slurm_job: Option<String>,
    pub updated_unix: u64,
    /// Node runs of the last attempt by status (computed, cached, failed, skipped, degraded).
    #[serde(default)]
    pub nodes: BTreeMap<String, usize>,
    pub error: Option<String>,
}

impl Record {
    pub fn new(id: &str) -> Record {
        Record {
            id: id.to_string(),
            status: ItemStatus::Pending,
            seconds: 0.0,
            attempts: 0,
            host: String::new(),
            pid: 0,
            slurm_job: None,
            updated_unix: 0,
            nodes: BTreeMap::new(),
            error: None,
        }
    }
}

/// Paths of a batch folder.
pub struct Layout {
    pub out: PathBuf,
}

impl Layout {
    pub fn new(out: &Path) -> Result<Layout> {
        std::fs::create_dir_all(out.join(".batch/status"))
            .with_context(|| format!("cannot create batch folder {}", out.display()))?;
        Ok(Layout {
            out: std::fs::canonicalize(out)?,
        })
    }
    pub fn items_file(&self) -> PathBuf {
        self.out.join(".batch/items.json")
    }
    pub fn record_file(&self, id: &str) -> PathBuf {
        self.out.join(".batch/status").join(format!("{id}.json"))
    }
    pub fn item_out(&self, id: &str) -> PathBuf {
        self.out.join(id)
    }

    pub fn read_items(&self) -> Result<Vec<Item>> {
        let p = self.items_file();
        let bytes = std::fs::read(&p).with_context(|| {
            format!(
                "{} is not a batch folder (no {}); run `ras batch run` or `submit` first",
                self.out.display(),
                p.display()
            )
        })?;
        serde_json::from_slice(&bytes).with_context(|| format!("{} is unreadable", p.display()))
    }

    pub fn write_items(&self, items: &[Item]) -> Result<()> {
        write_unique(&self.items_file(), &serde_json::to_vec_pretty(items)?)
    }

    pub fn record(&self, id: &str) -> Record {
        std::fs::read(self.record_file(id))
            .ok()
            .and_then(|b| serde_json::from_slice(&b).ok())
            .unwrap_or_else(|| Record::new(id))
    }

    pub fn write_record(&self, r: &Record) -> Result<()> {
        write_unique(&self.record_file(&r.id), &serde_json::to_vec_pretty(r)?)
    }

    /// Rebuilds `batch.json` from the item records.
    pub fn write_summary(&self, items: &[Item]) -> Result<()> {
        let mut counts: BTreeMap<&str, usize> = BTreeMap::new();
        let rows: Vec<serde_json::Value> = items
            .iter()
            .map(|it| {
                let r = self.record(&it.id);
                *counts.entry(r.status.name()).or_default() += 1;
                serde_json::json!({
                    "id": it.id,
                    "input": it.input,
                    "graph": it.graph,
                    "config": it.config,
                    "set": it.sets,
                    "status": r.status,
                    "seconds": r.seconds,
                    "attempts": r.attempts,
                    "output": self.item_out(&it.id),
                    "slurm_job": r.slurm_job,
                    "nodes": r.nodes,
                    "error": r.error,
                })
            })
            .collect();
        let json = serde_json::json!({
            "schema": "ras.batch/1",
            "items": rows,
            "counts": counts,
            "updated_unix": Cache::now_unix(),
        });
        write_unique(
            &self.out.join("batch.json"),
            &serde_json::to_vec_pretty(&json)?,
        )
    }
}

/// Atomic replace with a temporary name no other writer (process or host) uses.
pub fn write_unique(dest: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = dest.with_file_name(format!(
        ".{}.{}.tmp",
        dest.file_name().and_then(|n| n.to_str()).unwrap_or("f"),
        ras_engine::cache_lock::unique_name("b")
    ));
    let r = std::fs::write(&tmp, bytes).and_then(|_| std::fs::rename(&tmp, dest));
    if r.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    r.with_context(|| format!("cannot write {}", dest.display()))
}

/// Reads the items of a manifest with the command-line defaults.
pub fn load_items(a: &ItemArgs, cache: &Cache) -> Result<Vec<Item>> {
    let defaults = Defaults {
        graphs: if a.graphs.is_empty() {
            vec![PathBuf::from("graphs/replicate.yaml")]
        } else {
            a.graphs.clone()
        },
        config: a
            .config
            .clone()
            .unwrap_or_else(|| PathBuf::from("configs/synthetic.yaml")),
        sets: a.sets.clone(),
    };
    batch_manifest::load(&a.manifest, defaults, cache)
}

/// Which items still need running, given their records.
pub fn todo<'a>(layout: &Layout, items: &'a [Item], retry_failed: bool) -> Vec<&'a Item> {
    items
        .iter()
        .filter(|it| {
            let r = layout.record(&it.id);
            let output_ok = layout.item_out(&it.id).join("run.json").is_file();
            match r.status {
                s if s.finished() => !output_ok,
                ItemStatus::Failed => retry_failed,
                _ => true,
            }
        })
        .collect()
}

/// How one item went.
pub struct Outcome {
    pub status: ItemStatus,
    pub interrupted: bool,
}

/// Runs one item with `ras run`'s own code and records the result.
pub fn run_item(
    layout: &Layout,
    item: &Item,
    cache_dir: Option<&Path>,
    cpu_threads: Option<usize>,
    slurm_job: Option<String>,
) -> Result<Outcome> {
    let mut rec = layout.record(&item.id);
    rec.status = ItemStatus::Running;
    rec.attempts += 1;
    rec.host = ras_engine::cache_lock::hostname();
    rec.pid = std::process::id();
    rec.slurm_job = slurm_job;
    rec.updated_unix = Cache::now_unix();
    rec.error = None;
    rec.nodes.clear();
    layout.write_record(&rec)?;
    let out = layout.item_out(&item.id);
    let t0 = Instant::now();
    let started_at = std::time::SystemTime::now() - std::time::Duration::from_secs(1);
    let result = cmd_run::run(cmd_run::RunArgs {
        graph: item.graph.clone(),
        inputs: vec![item.input.display().to_string()],
        out: out.clone(),
        config: Some(item.config.clone()),
        sets: item.sets.clone(),
        cache_dir: cache_dir.map(Path::to_path_buf),
        no_cache: false,
        jobs: cpu_threads,
        quiet: true,
        strict: false,
        record: None,
        plugins: Default::default(),
    });
    rec.seconds = t0.elapsed().as_secs_f64();
    rec.updated_unix = Cache::now_unix();
    let mut interrupted = false;
    match result {
        Err(e) => {
            rec.status = ItemStatus::Failed;
            rec.error = Some(format!("{e:#}"));
        }
        Ok(code) if code == ExitCode::from(crate::exit::INTERRUPTED) => {
            // An interrupted run replaces nothing: the item is simply not done yet.
            rec.status = ItemStatus::Pending;
            interrupted = true;
        }
        Ok(_) => {
            // A run with failed nodes leaves OUT as it was and reports in OUT.partial.
            let partial = out.with_file_name(format!("{}.partial", item.id));
            let fresh = |p: &Path| {
                std::fs::metadata(p)
                    .and_then(|m| m.modified())
                    .is_ok_and(|m| m >= started_at)
            };
            let report_file = [partial.join("run.json"), out.join("run.json")]
                .into_iter()
                .find(|p| fresh(p));
            let report: Option<serde_json::Value> = report_file
                .and_then(|p| std::fs::read(p).ok())
                .and_then(|b| serde_json::from_slice(&b).ok());
            let Some(report) = report else {
                rec.status = ItemStatus::Failed;
                rec.error = Some(format!("no readable run.json in {}", out.display()));
                layout.write_record(&rec)?;
                return Ok(Outcome {
                    status: rec.status,
                    interrupted,
                });
            };
            for n in report["nodes"].as_array().into_iter().flatten() {
                if let Some(s) = n["status"].as_str() {
                    *rec.nodes.entry(s.to_string()).or_default() += 1;
                }
            }
            let degraded = rec.nodes.contains_key("degraded");
            rec.status = match report["status"].as_str() {
                Some("ok") if degraded => ItemStatus::Degraded,
                Some("ok") => ItemStatus::Done,
                Some("degraded") => ItemStatus::Degraded,
                Some("interrupted") => {
                    interrupted = true;
                    ItemStatus::Pending
                }
                _ => ItemStatus::Failed,
            };
            if rec.status == ItemStatus::Failed {
                let first = report["nodes"]
                    .as_array()
                    .into_iter()
                    .flatten()
                    .find(|n| n["status"] == "failed");
                rec.error = Some(match first {
                    Some(n) => format!(
                        "node `{}` failed: {}",
                        n["id"].as_str().unwrap_or("?"),
                        n["error"].as_str().unwrap_or("")
                    ),
                    None => "the run failed".into(),
                });
            }
        }
    }
    layout.write_record(&rec)?;
    Ok(Outcome {
        status: rec.status,
        interrupted,
    })
}

/// What a local batch did (for `bench run` and the benchmark).
#[derive(Default, Debug)]
pub struct BatchSummary {
    pub items: usize,
    pub skipped: usize,
    pub ran: Vec<String>,
    pub failed: usize,
    pub degraded: usize,
    pub interrupted: bool,
    pub seconds: f64,
}

/// Runs `items` into `layout` here, `jobs` at a time.
pub fn run_items(
    layout: &Layout,
    items: &[Item],
    cache_dir: Option<&Path>,
    retry_failed: bool,
    jobs: usize,
    quiet: bool,
) -> Result<BatchSummary> {
    let t0 = Instant::now();
    layout.write_items(items)?;
    let todo: Vec<Item> = todo(layout, items, retry_failed)
        .into_iter()
        .cloned()
        .collect();
    let failed_kept = items
        .iter()
        .filter(|it| !todo.iter().any(|t| t.id == it.id))
        .filter(|it| layout.record(&it.id).status == ItemStatus::Failed)
        .count();
    let mut summary = BatchSummary {
        items: items.len(),
        skipped: items.len() - todo.len(),
        ..Default::default()
    };
    if !quiet {
        eprintln!(
            "batch {}: {} items, {} finished before, {} to run{}",
            layout.out.display(),
            items.len(),
            summary.skipped - failed_kept,
            todo.len(),
            if failed_kept > 0 {
                format!(", {failed_kept} failed before and not retried (--retry-failed)")
            } else {
                String::new()
            }
        );
    }
    let jobs = jobs.clamp(1, todo.len().max(1));
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let cpu = (jobs > 1).then(|| (threads / jobs).max(1));
    let bar = (!quiet && std::io::stderr().is_terminal()).then(|| {
        let b = indicatif::ProgressBar::new(todo.len() as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{elapsed_precise} [{bar:30}] {pos}/{len} items, ETA {eta} {msg}",
            )
            .expect("valid template")
            .progress_chars("=> "),
        );
        b
    });
    let queue = Mutex::new(todo.into_iter().collect::<VecDeque<_>>());
    let stop = AtomicBool::new(false);
    let shared = Mutex::new((&mut summary, bar));
    let summary_lock = Mutex::new(());
    let first_error: Mutex<Option<anyhow::Error>> = Mutex::new(None);
    std::thread::scope(|s| {
        for _ in 0..jobs {
            s.spawn(|| loop {
                if stop.load(Ordering::Relaxed) {
                    return;
                }
                let Some(item) = queue.lock().unwrap().pop_front() else {
                    return;
                };
                let outcome = run_item(layout, &item, cache_dir, cpu, None);
                let mut g = shared.lock().unwrap();
                let (summary, bar) = &mut *g;
                match outcome {
                    Ok(o) => {
                        summary.ran.push(item.id.clone());
                        match o.status {
                            ItemStatus::Failed => summary.failed += 1,
                            ItemStatus::Degraded => summary.degraded += 1,
                            _ => {}
                        }
                        if o.interrupted {
                            summary.interrupted = true;
                            stop.store(true, Ordering::Relaxed);
                        }
                        let line = format!("{} {}", o.status.name(), item.id);
                        match bar {
                            Some(b) => {
                                b.inc(1);
                                b.println(line);
                            }
                            None if !quiet => eprintln!("{line}"),
                            None => {}
                        }
                    }
                    Err(e) => {
                        stop.store(true, Ordering::Relaxed);
                        first_error.lock().unwrap().get_or_insert(e);
                    }
                }
                drop(g);
                let _s = summary_lock.lock().unwrap();
                if let Err(e) = layout.write_summary(items) {
                    first_error.lock().unwrap().get_or_insert(e);
                }
            });
        }
    });
    let (_, bar) = shared.into_inner().unwrap();
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    layout.write_summary(items)?;
    if let Some(e) = first_error.into_inner().unwrap() {
        return Err(e);
    }
    summary.seconds = t0.elapsed().as_secs_f64();
    Ok(summary)
}

fn run(a: RunArgs) -> Result<ExitCode> {
    let layout = Layout::new(&a.items.out)?;
    // The batch holds the cache open (a shared lease) for its whole length: gc waits for it.
    let cache = Cache::open(&Cache::default_dir(a.items.cache_dir.as_deref()))?;
    let items = load_items(&a.items, &cache)?;
    check_out(&layout, &items)?;
    let s = run_items(
        &layout,
        &items,
        a.items.cache_dir.as_deref(),
        a.items.retry_failed,
        a.jobs,
        a.quiet,
    )?;
    drop(cache);
    if !a.quiet {
        eprintln!(
            "{} items: {} skipped (finished before), {} run ({} failed, {} degraded) in {:.1} s; {}",
            s.items,
            s.skipped,
            s.ran.len(),
            s.failed,
            s.degraded,
            s.seconds,
            layout.out.join("batch.json").display()
        );
    }
    Ok(if s.interrupted {
        ExitCode::from(crate::exit::INTERRUPTED)
    } else if s.failed > 0 {
        ExitCode::from(crate::exit::NODE_FAILED)
    } else {
        ExitCode::SUCCESS
    })
}

fn status(a: StatusArgs) -> Result<ExitCode> {
    let layout = Layout::new(&a.out)?;
    let items = layout.read_items()?;
    let jobs = batch_slurm::job_states(&layout);
    let mut counts: BTreeMap<&str, usize> = BTreeMap::new();
    let mut lines = Vec::new();
    for it in &items {
        let r = layout.record(&it.id);
        let mut state = r.status.name().to_string();
        // A task killed by Slurm (time limit, memory, node failure) never records its end.
        if matches!(r.status, ItemStatus::Queued | ItemStatus::Running) {
            if let Some(j) = &r.slurm_job {
                match jobs.as_ref().map(|m| m.get(j)) {
                    Some(Some(s)) => state = format!("{state} (slurm: {s})"),
                    Some(None) => state = "lost (its Slurm task ended without a result)".into(),
                    None => {}
                }
            }
        }
        *counts.entry(r.status.name()).or_default() += 1;
        if r.status != ItemStatus::Done {
            lines.push(format!(
                "  {:<9} {}{}",
                state,
                it.id,
                r.error
                    .as_deref()
                    .map(|e| format!(": {}", e.lines().next().unwrap_or("")))
                    .unwrap_or_default()
            ));
        }
    }
    println!(
        "{} items: {}",
        items.len(),
        counts
            .iter()
            .map(|(k, v)| format!("{v} {k}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    for l in &lines {
        println!("{l}");
    }
    batch_slurm::print_jobs(&layout);
    layout.write_summary(&items)?;
    Ok(ExitCode::SUCCESS)
}

/// Per-item rows: status table and, for finished items with ground truth, C3DR evaluation.
pub struct Collected {
    pub status_md: String,
    pub status_csv: String,
    /// (graph, reports of its items) in first-seen order.
    pub groups: Vec<(String, Vec<ras_eval::EvalReport>)>,
    pub rows: Vec<(String, ras_eval::EvalReport)>,
    pub timings: String,
}

pub fn collect_items(
    layout: &Layout,
    items: &[Item],
    eval: Option<&MetricArgs>,
    store: Option<&dyn ras_eval::mujoco::FigureStore>,
) -> Result<Collected> {
    let mut status_md = String::from(
        "| Item | Input | Graph | Status | Time (s) | Computed | Cached | Failed |\n| --- | --- | --- | --- | --- | --- | --- | --- |\n",
    );
    let mut status_csv = String::from("id,input,graph,status,seconds,computed,cached,failed\n");
    let mut groups: Vec<(String, Vec<ras_eval::EvalReport>)> = Vec::new();
    let mut rows = Vec::new();
    let mut timings = String::from("graph,input,node_type,runs,seconds\n");
    for it in items {
        let r = layout.record(&it.id);
        let n = |k: &str| r.nodes.get(k).copied().unwrap_or(0);
        let (graph, input) = (it.graph_name(), it.input_name());
        status_md.push_str(&format!(
            "| {} | {} | {} | {} | {:.1} | {} | {} | {} |\n",
            it.id,
            input,
            graph,
            r.status.name(),
            r.seconds,
            n("computed"),
            n("cached"),
            n("failed")
        ));
        status_csv.push_str(&format!(
            "{},{},{},{},{:.3},{},{},{}\n",
            it.id,
            it.input.display(),
            graph,
            r.status.name(),
            r.seconds,
            n("computed"),
            n("cached"),
            n("failed")
        ));
        let Some(m) = eval else { continue };
        if !r.status.finished() || !it.input.join("gt/scene.json").is_file() {
            continue;
        }
        let out = layout.item_out(&it.id);
        let report = evaluate(&out, &it.input, m, store)?;
        if let Some(t) = &report.timings {
            for (ty, v) in &t.per_node_type {
                timings.push_str(&format!(
                    "{graph},{input},{ty},{},{:.3}\n",
                    v.runs, v.seconds
                ));
            }
        }
        match groups.iter_mut().find(|(g, _)| *g == graph) {
            Some((_, g)) => g.push(report.clone()),
            None => groups.push((graph.clone(), vec![report.clone()])),
        }
        rows.push((format!("{graph} (scene {input})"), report));
    }
    Ok(Collected {
        status_md,
        status_csv,
        groups,
        rows,
        timings,
    })
}

fn evaluate(
    out: &Path,
    gt: &Path,
    m: &MetricArgs,
    store: Option<&dyn ras_eval::mujoco::FigureStore>,
) -> Result<ras_eval::EvalReport> {
    let r = ras_eval::evaluate_with(out, gt, &crate::cmd_eval::options(m), store)
        .with_context(|| format!("evaluating {} against {}", out.display(), gt.display()))?;
    crate::cmd_eval::write_report(&r, &out.join("report.json"))?;
    Ok(r)
}

fn collect(a: CollectArgs) -> Result<ExitCode> {
    let layout = Layout::new(&a.out)?;
    let items = layout.read_items()?;
    let store = (!a.no_eval)
        .then(|| crate::cmd_eval::figure_store(a.cache_dir.as_deref()))
        .flatten();
    let c = collect_items(
        &layout,
        &items,
        (!a.no_eval).then_some(&a.metrics),
        store
            .as_ref()
            .map(|s| s as &dyn ras_eval::mujoco::FigureStore),
    )?;
    write_unique(&layout.out.join("table.md"), c.status_md.as_bytes())?;
    write_unique(&layout.out.join("table.csv"), c.status_csv.as_bytes())?;
    print!("{}", c.status_md);
    if !c.rows.is_empty() {
        let mean = format!(
            "C3DR metrics, mean over the items of each graph:\n\n{}",
            ras_eval::markdown_table_mean(&c.groups)
        );
        write_unique(&layout.out.join("c3dr.md"), mean.as_bytes())?;
        write_unique(
            &layout.out.join("c3dr.csv"),
            ras_eval::csv_table_mean(&c.groups).as_bytes(),
        )?;
        write_unique(
            &layout.out.join("c3dr-per-item.md"),
            ras_eval::markdown_table(&c.rows).as_bytes(),
        )?;
        write_unique(
            &layout.out.join("c3dr-per-item.csv"),
            ras_eval::csv_table(&c.rows).as_bytes(),
        )?;
        write_unique(&layout.out.join("timings.csv"), c.timings.as_bytes())?;
        print!("\n{mean}");
    }
    layout.write_summary(&items)?;
    Ok(ExitCode::SUCCESS)
}

pub fn run_cmd(cmd: BatchCmd) -> Result<ExitCode> {
    match cmd {
        BatchCmd::Run(a) => run(a),
        BatchCmd::Submit(a) => batch_slurm::submit(a),
        BatchCmd::Status(a) => status(a),
        BatchCmd::Collect(a) => collect(a),
        BatchCmd::Task(a) => batch_slurm::task(a),
    }
}

/// Refuses a batch folder that is an input or inside one (outputs never go into inputs).
pub fn check_out(layout: &Layout, items: &[Item]) -> Result<()> {
    for it in items {
        if layout.out.starts_with(&it.input) {
            bail!(
                "batch folder {} is inside input {}: outputs would be written into an input",
                layout.out.display(),
                it.input.display()
            );
        }
    }
    Ok(())
}

#[derive(Args)]
pub struct BenchBatchArgs {
    /// Synthetic scenes (each runs under every graph below).
    #[arg(long, default_value_t = 5)]
    pub scenes: u64,
    /// Graphs per scene (default: replicate and three ablations: 4 × 5 = 20 items).
    #[arg(long = "graph", value_name = "GRAPH")]
    pub graphs: Vec<PathBuf>,
    #[arg(long, default_value = "configs/synthetic.yaml")]
    pub config: PathBuf,
    #[arg(long, short = 'o', default_value = "out/bench-batch")]
    pub out: PathBuf,
}

/// `ras bench batch`: what the batch layer costs per item, apart from node work.
///
/// A cold batch fills the cache; then (1) the finished batch is rerun (every item skipped), and
/// (2) the same items run into a fresh batch folder, where every node is a cache hit. For (2),
/// per item: the batch's bookkeeping (records, batch.json) is the batch wall time minus the
/// items' `ras run` times, and `ras run`'s own cost outside the scheduler (graph load and
/// validation, registry, writing outputs) is each item's time minus its run.json `seconds`.
pub fn bench_batch(a: BenchBatchArgs) -> Result<ExitCode> {
    let graphs = if a.graphs.is_empty() {
        [
            "replicate",
            "ablations/no-refine",
            "ablations/no-align",
            "ablations/icp-align",
        ]
        .iter()
        .map(|g| PathBuf::from(format!("graphs/{g}.yaml")))
        .collect()
    } else {
        a.graphs.clone()
    };
    std::fs::create_dir_all(&a.out)?;
    let mut scenes = Vec::new();
    for seed in 0..a.scenes {
        let scene = a.out.join(format!("scenes/small-{seed}"));
        if !scene.join("gt/scene.json").exists() {
            crate::cmd_synth::run(crate::cmd_synth::SynthArgs {
                seed,
                preset: "small".parse()?,
                out: scene.clone(),
                frames: Some(24),
                width: 128,
                height: 96,
                hfov: None,
                no_video: true,
            })?;
        }
        scenes.push(scene);
    }
    let cache_dir = a.out.join("cache");
    let cache = Cache::open(&cache_dir)?;
    let items = batch_manifest::from_inputs(
        &scenes,
        Defaults {
            graphs,
            config: a.config.clone(),
            sets: vec![],
        },
        &cache,
    )?;
    let n = items.len();
    let cold_layout = Layout::new(&a.out.join("cold"))?;
    let cold = run_items(
        &cold_layout,
        &items,
        Some(cache_dir.as_path()),
        false,
        1,
        true,
    )?;
    anyhow::ensure!(cold.failed == 0, "the cold batch had failures");
    // (1) The finished batch again.
    let t = Instant::now();
    let items_again = batch_manifest::from_inputs(
        &scenes,
        Defaults {
            graphs: items
                .iter()
                .map(|i| i.graph.clone())
                .collect::<std::collections::BTreeSet<_>>()
                .into_iter()
                .collect(),
            config: a.config.clone(),
            sets: vec![],
        },
        &cache,
    )?;
    let rerun = run_items(
        &cold_layout,
        &items_again,
        Some(cache_dir.as_path()),
        false,
        1,
        true,
    )?;
    let rerun_s = t.elapsed().as_secs_f64();
    anyhow::ensure!(rerun.skipped == n, "a finished batch reran items");
    // (2) Every item runs, every node hits.
    let warm_dir = a.out.join("warm");
    if warm_dir.exists() {
        std::fs::remove_dir_all(&warm_dir)?;
    }
    let warm_layout = Layout::new(&warm_dir)?;
    let warm = run_items(
        &warm_layout,
        &items,
        Some(cache_dir.as_path()),
        false,
        1,
        true,
    )?;
    drop(cache);
    let (mut item_s, mut exec_s, mut computed) = (0.0, 0.0, 0);
    for it in &items {
        let r = warm_layout.record(&it.id);
        item_s += r.seconds;
        computed += r.nodes.get("computed").copied().unwrap_or(0);
        let report: serde_json::Value = serde_json::from_slice(&std::fs::read(
            warm_layout.item_out(&it.id).join("run.json"),
        )?)?;
        exec_s += report["seconds"].as_f64().unwrap_or(0.0);
    }
    let per = |s: f64| 1000.0 * s / n as f64;
    let bookkeeping = per(warm.seconds - item_s);
    let run_fixed = per(item_s - exec_s);
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let text = format!(
        "ras batch, {n} items ({} scenes x {} graphs, small preset, 24 frames 128x96), {threads} CPU threads\n\
         cold batch (fills the cache):                {:.1} s\n\
         (1) rerun of the finished batch (all skipped): {rerun_s:.2} s   target < 5 s\n\
         (2) warm-cache batch into a new folder:      {:.2} s   ({computed} nodes computed)\n\
         per item in (2): batch bookkeeping {bookkeeping:.1} ms + ras run outside the scheduler \
         {run_fixed:.1} ms = {:.1} ms overhead (target < 100 ms); scheduler with all hits {:.1} ms\n",
        scenes.len(),
        n / scenes.len().max(1),
        cold.seconds,
        warm.seconds,
        bookkeeping + run_fixed,
        per(exec_s),
    );
    let json = serde_json::json!({
        "schema": "ras.bench-batch/1",
        "items": n,
        "threads": threads,
        "cold_seconds": cold.seconds,
        "rerun_finished_seconds": rerun_s,
        "warm_seconds": warm.seconds,
        "warm_nodes_computed": computed,
        "per_item_ms": { "batch_bookkeeping": bookkeeping, "run_outside_scheduler": run_fixed,
                         "overhead": bookkeeping + run_fixed, "scheduler_all_hits": per(exec_s) },
    });
    write_unique(
        &a.out.join("bench-batch.json"),
        &serde_json::to_vec_pretty(&json)?,
    )?;
    print!("{text}");
    Ok(ExitCode::SUCCESS)
}
