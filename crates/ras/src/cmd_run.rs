use std::collections::BTreeMap;
use std::io::IsTerminal;
use std::path::{Component, Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::Ordering;
use std::sync::Arc;

use anyhow::{bail, Context, Result};
use clap::Args;
use ras_engine::cache::Cache;
use ras_engine::exec::{path_input, path_of, Executor, RunOptions};
use ras_engine::report::RunStatus;
use ras_engine::{PortType, Value};

use crate::output::{self, OutputDir};
use crate::{common, PluginArgs};

pub const LONG_ABOUT: &str = "\
Run a pipeline graph.

Graph inputs are bound with --input NAME=PATH (or just PATH when the graph has one input).
Params are overridden with --set: `--set k=30` sets graph param k, `--set keyframes.k=30` sets
param k of node keyframes, `--set objects.pose.iterations=3` reaches into a map.
A --config file chooses model backends, resource limits and plugins.

Outputs land in --out: each graph output of type Files is written as the files it holds,
JSON-like outputs as NAME.json, anything else as NAME.rasv (the engine's wire format).
OUT/run.json records every node run (computed, cached, failed or skipped, with seconds).

The cache lives in --cache-dir, else RAS_CACHE_DIR, else the user's cache folder; --no-cache
computes everything and stores nothing. Ctrl-C stops scheduling new nodes and keeps everything
finished so far: rerun the same command to resume. A second Ctrl-C exits at once.

OUT is written as a unit: the run fills a staging folder beside it and swaps it in when done,
so OUT is always the previous complete output or the new one, never a mix, and holds no stale
files of an earlier run. A run with failed nodes leaves OUT as it was and puts what it did
produce in OUT.partial. OUT may not be, contain or lie inside an input, and an existing OUT
must be an earlier ras output or empty. A node that falls back (a VLM query that failed) is
reported as degraded: the run succeeds, but that result is not cached, so a rerun retries it.

--record FILE.rrd writes a rerun recording of every stage (open it with `rerun FILE.rrd`;
docs/recording.md lists the entity paths). A recording run runs every node (no cache reads) so
that each records what it did; it still stores its results.

Exit codes: 0 ok (also degraded), 1 error before running (bad graph, config or input),
2 usage error (bad command line), 3 some node failed, 130 interrupted (Ctrl-C or SIGTERM).";

#[derive(Args)]
pub struct RunArgs {
    /// The graph to run (YAML).
    pub graph: PathBuf,
    /// Bind a graph input: NAME=PATH, or PATH for a graph with a single input. Repeatable.
    #[arg(long = "input", short = 'i', value_name = "[NAME=]PATH")]
    pub inputs: Vec<String>,
    /// Output folder.
    #[arg(long, short = 'o')]
    pub out: PathBuf,
    /// Config file: model backends, resources, plugins, param overrides.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Override a param (see above). Repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    #[arg(long)]
    pub cache_dir: Option<PathBuf>,
    /// Compute everything; read and write no cache.
    #[arg(long)]
    pub no_cache: bool,
    /// Worker threads for CPU nodes (default: the config's resources.cpu, else all cores).
    #[arg(long, short = 'j')]
    pub jobs: Option<usize>,
    /// No progress bar and no summary table.
    #[arg(long, short = 'q')]
    pub quiet: bool,
    /// Treat damaged input as an error: a video that decodes to fewer frames than its container
    /// declares fails the run instead of warning (sets `strict` on every io.load_frames node).
    #[arg(long)]
    pub strict: bool,
    /// Write a rerun recording of every stage to FILE (open it with `rerun FILE`). Every node
    /// runs (no cache reads) so that each records what it did; results are still cached.
    /// A FILE inside --out is part of the output (swapped in with it).
    #[arg(long, value_name = "FILE.rrd")]
    pub record: Option<PathBuf>,
    #[command(flatten)]
    pub plugins: PluginArgs,
}

impl RunArgs {
    /// A run of `graph` on one input folder with default settings (what `demo` and `bench` do).
    pub fn on_input(
        graph: PathBuf,
        input: &Path,
        out: PathBuf,
        config: PathBuf,
        cache_dir: Option<PathBuf>,
        quiet: bool,
    ) -> RunArgs {
        RunArgs {
            graph,
            inputs: vec![format!("video={}", input.display())],
            out,
            config: Some(config),
            sets: vec![],
            cache_dir,
            no_cache: false,
            jobs: None,
            quiet,
            strict: false,
            record: None,
            plugins: Default::default(),
        }
    }
}

pub fn run(a: RunArgs) -> Result<ExitCode> {
    if let Some(r) = &a.record {
        crate::record::check(r, &a.out)?;
    }
    let mut cfg = common::config(a.config.as_deref())?;
    if let Some(j) = a.jobs {
        cfg.resources.cpu = j.max(1);
    }
    let reg = common::registry(&a.plugins, &cfg)?;
    let mut ov = common::overrides(&cfg, &a.sets)?;
    let plan = common::graph(&a.graph, &reg, &ov)?;
    let inputs = bind_inputs(&plan.inputs, &a.inputs)?;
    // Backends are settled and the config checked before any node runs.
    let setup = crate::backend_setup::prepare(&mut cfg, &plan, &inputs, &common::backends())?;
    for n in &setup.notes {
        tracing::info!("{n}");
        if !a.quiet {
            eprintln!("note: {n}");
        }
    }
    // Exporters record provenance (graph hash, node versions, backends) through their
    // `provenance` param, so it is part of their cache key like any other input.
    let mut extra = provenance_overrides(&plan, &setup);
    if a.strict {
        extra.extend(
            plan.root
                .nodes
                .iter()
                .filter(|n| matches!(&n.kind, ras_engine::graph::PlanKind::Task { type_name, .. } if type_name == "io.load_frames"))
                .map(|n| (format!("{}.strict", n.id), serde_json::json!(true))),
        );
    }
    let plan = match extra {
        extra if extra.is_empty() => plan,
        extra => {
            ov.0.extend(extra);
            common::graph(&a.graph, &reg, &ov)?
        }
    };
    // Everything the run reads is protected from its output, and the output folder is checked
    // (and staged) before any node runs.
    let mut read_paths: Vec<PathBuf> = inputs.values().filter_map(path_of).collect();
    read_paths.push(a.graph.clone());
    read_paths.extend(a.config.clone());
    read_paths.extend(backend_files(&cfg));
    let staged = OutputDir::prepare(&a.out, &read_paths)?;
    let cache = if a.no_cache {
        None
    } else {
        let dir = Cache::default_dir(a.cache_dir.as_deref());
        output::refuse_overlap(
            &a.out,
            std::slice::from_ref(&dir),
            "--out (the cache folder)",
        )?;
        Some(Arc::new(
            Cache::open(&dir)?.with_label(&common::graph_label(&a.graph)),
        ))
    };
    let out_dir = staged.staging().to_path_buf();
    let scratch = out_dir.join(".scratch");
    let recording = match &a.record {
        Some(path) => Some(crate::record::start(path, &a.out, &out_dir)?),
        None => None,
    };
    let mut exec = Executor::new(RunOptions {
        config: cfg,
        cache,
        progress: (!a.quiet && std::io::stderr().is_terminal()).then(|| {
            Arc::new(crate::progress::NodeBar::new()) as Arc<dyn ras_engine::exec::RunProgress>
        }),
        scratch: scratch.clone(),
    })?;
    if let Some(r) = &recording {
        exec = exec.with_recorder(r.recorder());
    }
    let cancel = exec.cancel_flag();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .worker_threads(2)
        .build()?;
    let result = rt.block_on(async {
        tokio::spawn(stop_on_signals(cancel));
        exec.run(&plan, inputs).await
    })?;
    let _ = std::fs::remove_dir_all(&scratch);
    for (name, v) in &result.outputs {
        write_output(&out_dir, name, v)
            .with_context(|| format!("writing graph output `{name}`"))?;
    }
    result
        .report
        .write(&out_dir.join("run.json"))
        .context("writing run.json")?;
    // Before the output is swapped in: a recording inside --out is in the staging folder.
    // A failed run's recording is kept too (in OUT.partial): it shows where it went wrong.
    drop(exec);
    if let Some(r) = recording {
        r.finish(a.quiet)?;
    }
    // Only a run that produced its outputs replaces the previous ones: an interrupted or
    // failed run leaves the last complete output in place (its records are in the cache).
    match result.report.status {
        RunStatus::Ok | RunStatus::Degraded => staged.commit()?,
        RunStatus::Failed => {
            let partial = staged.keep_partial()?;
            eprintln!(
                "{} was left as it was: nodes failed. What this run produced is in {} (not a \
                 complete output)",
                a.out.display(),
                partial.display()
            );
        }
        RunStatus::Interrupted => eprintln!(
            "{} was left as it was: the run was interrupted (rerun the same command to resume)",
            a.out.display()
        ),
    }
    if !a.quiet {
        eprint!("{}", result.report.summary_table());
        for n in &setup.notes {
            eprintln!("note: {n}");
        }
    }
    for n in result
        .report
        .nodes
        .iter()
        .filter(|n| n.error.is_some() && n.status == ras_engine::report::NodeStatus::Failed)
    {
        eprintln!(
            "failed: node `{}`{} ({}): {}",
            n.id,
            n.object
                .as_ref()
                .map(|o| format!(" object {o}"))
                .unwrap_or_default(),
            plan.file.display(),
            n.error.as_deref().unwrap_or("")
        );
    }
    for n in result
        .report
        .nodes
        .iter()
        .filter(|n| n.status == ras_engine::report::NodeStatus::Degraded)
    {
        eprintln!(
            "degraded: node `{}`{}: {} (not cached; the next run tries again)",
            n.id,
            n.object
                .as_ref()
                .map(|o| format!(" object {o}"))
                .unwrap_or_default(),
            n.error.as_deref().unwrap_or("")
        );
    }
    Ok(match result.report.status {
        RunStatus::Ok | RunStatus::Degraded => ExitCode::SUCCESS,
        RunStatus::Failed => ExitCode::from(crate::exit::NODE_FAILED),
        RunStatus::Interrupted => ExitCode::from(crate::exit::INTERRUPTED),
    })
}

/// Files and folders named by backend sections (models, ground truth): inputs too, so `-o`
/// may not overwrite them.
fn backend_files(cfg: &ras_engine::Config) -> Vec<PathBuf> {
    fn strings<'a>(v: &'a serde_json::Value, out: &mut Vec<&'a str>) {
        match v {
            serde_json::Value::String(s) => out.push(s),
            serde_json::Value::Array(a) => a.iter().for_each(|x| strings(x, out)),
            serde_json::Value::Object(m) => m.values().for_each(|x| strings(x, out)),
            _ => {}
        }
    }
    let mut names = Vec::new();
    cfg.backends.values().for_each(|v| strings(v, &mut names));
    names
        .into_iter()
        .filter(|s| !s.contains("://"))
        .map(|s| {
            let p = Path::new(s);
            if p.is_absolute() {
                p.to_path_buf()
            } else {
                cfg.base_dir.join(p)
            }
        })
        .filter(|p| p.exists())
        .collect()
}

/// Ctrl-C and SIGTERM (what `kill`, Slurm and container runtimes send) both stop scheduling
/// and let running nodes finish, so everything finished is cached; a second signal exits now.
async fn stop_on_signals(cancel: Arc<std::sync::atomic::AtomicBool>) {
    #[cfg(unix)]
    let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
        .map_err(|e| tracing::warn!("cannot listen for SIGTERM: {e}"))
        .ok();
    for n in 0.. {
        #[cfg(unix)]
        {
            let sigterm = async {
                match term.as_mut() {
                    Some(t) => {
                        t.recv().await;
                    }
                    None => std::future::pending::<()>().await,
                }
            };
            tokio::select! {
                r = tokio::signal::ctrl_c() => if r.is_err() { return },
                _ = sigterm => {}
            }
        }
        #[cfg(not(unix))]
        if tokio::signal::ctrl_c().await.is_err() {
            return;
        }
        if n > 0 {
            std::process::exit(crate::exit::INTERRUPTED.into());
        }
        eprintln!("\ninterrupted: finishing running nodes; everything finished is cached (signal again to exit now)");
        cancel.store(true, Ordering::Relaxed);
    }
}

/// `--set`-style overrides giving every root-level `export.*` node with a `provenance` param
/// the run's provenance.
fn provenance_overrides(
    plan: &ras_engine::Plan,
    setup: &crate::backend_setup::Setup,
) -> BTreeMap<String, serde_json::Value> {
    use ras_engine::graph::{PlanKind, Scope};
    fn collect(s: &Scope, out: &mut BTreeMap<String, serde_json::Value>) {
        for n in &s.nodes {
            match &n.kind {
                PlanKind::Task { type_name, reg, .. } => {
                    out.insert(type_name.clone(), serde_json::json!({ "version": reg.manifest().version, "build": reg.build_id }));
                }
                PlanKind::Map { scope, .. } | PlanKind::Iterate { scope, .. } => {
                    collect(scope, out)
                }
            }
        }
    }
    let mut nodes = BTreeMap::new();
    collect(&plan.root, &mut nodes);
    // Content only: the graph by its hash and file name, never its path (this enters the
    // exporters' cache keys, which must not change when the same graph is run from elsewhere).
    let provenance = serde_json::json!({
        "graph": plan.file.file_name().map(|n| n.to_string_lossy().into_owned()),
        "graph_hash": plan.graph_hash.to_hex(),
        "ras_version": env!("CARGO_PKG_VERSION"),
        "nodes": nodes,
        "backends": setup.provenance,
    });
    plan.root
        .nodes
        .iter()
        .filter(|n| matches!(&n.kind, PlanKind::Task { reg, .. } if reg.manifest().params.iter().any(|p| p.name == "provenance") && reg.manifest().type_name.starts_with("export.")))
        .map(|n| (format!("{}.provenance", n.id), provenance.clone()))
        .collect()
}

/// Binds `--input` arguments to the graph's declared inputs.
pub fn bind_inputs(
    declared: &[(String, PortType)],
    args: &[String],
) -> Result<BTreeMap<String, Value>> {
    let mut out = BTreeMap::new();
    for arg in args {
        let (name, raw) = match arg.split_once('=') {
            Some((n, v)) if declared.iter().any(|(d, _)| d == n) => (n.to_string(), v.to_string()),
            _ if declared.len() == 1 => (declared[0].0.clone(), arg.clone()),
            _ => {
                return Err(crate::exit::usage(format!(
                "--input `{arg}`: say which graph input it binds, as NAME=VALUE (graph inputs: {})",
                declared
                    .iter()
                    .map(|(n, t)| format!("{n}: {t}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            )))
            }
        };
        let ty = &declared
            .iter()
            .find(|(d, _)| *d == name)
            .expect("matched above")
            .1;
        let v = match ty {
            PortType::Path => path_input(Path::new(&raw)).with_context(|| format!("--input {name}: cannot read {raw}"))?,
            PortType::Text => Value::text(raw),
            PortType::Scalar => Value::scalar(raw.parse().with_context(|| format!("--input {name}: `{raw}` is not a number"))?),
            PortType::Json => Value::json(PortType::Json, serde_json::from_str(&raw).with_context(|| format!("--input {name}: not JSON"))?),
            other => bail!("graph input `{name}` has type {other}, which cannot be given on the command line (use Path and a loader node)"),
        };
        out.insert(name, v);
    }
    for (name, ty) in declared {
        if !out.contains_key(name) {
            return Err(crate::exit::usage(format!(
                "graph input `{name}` ({ty}) was not given: pass --input {name}=..."
            )));
        }
    }
    Ok(out)
}

/// A relative path that stays inside the output folder.
fn safe_relative(p: &str) -> Option<PathBuf> {
    let path = Path::new(p);
    if path.components().all(|c| matches!(c, Component::Normal(_))) && !p.is_empty() {
        Some(path.to_path_buf())
    } else {
        None
    }
}

pub fn write_atomic(dest: &Path, bytes: &[u8]) -> std::io::Result<()> {
    if let Some(parent) = dest.parent() {
        std::fs::create_dir_all(parent)?;
    }
    let tmp = dest.with_file_name(format!(
        ".{}.tmp",
        dest.file_name().and_then(|n| n.to_str()).unwrap_or("out")
    ));
    let r = std::fs::write(&tmp, bytes).and_then(|_| std::fs::rename(&tmp, dest));
    if r.is_err() {
        // A full disk must not stay full of our half-written files.
        let _ = std::fs::remove_file(&tmp);
    }
    r
}

pub fn write_output(out: &Path, name: &str, v: &Value) -> Result<()> {
    match &v.ty {
        PortType::Files => {
            let files = v
                .meta
                .get("files")
                .and_then(|f| f.as_array())
                .context("Files value without a file list")?;
            for f in files {
                let rel = f
                    .get("path")
                    .and_then(|p| p.as_str())
                    .context("file entry without path")?;
                let idx = f
                    .get("blob")
                    .and_then(|b| b.as_u64())
                    .context("file entry without blob")? as usize;
                let Some(rel_path) = safe_relative(rel) else {
                    bail!("refusing to write `{rel}`: not a plain relative path")
                };
                let bytes = v
                    .blobs
                    .get(idx)
                    .context("file entry names a missing blob")?;
                write_atomic(&out.join(rel_path), bytes)?;
            }
        }
        _ if v.blobs.is_empty()
            && v.items
                .iter()
                .all(|i| i.blobs.is_empty() && i.items.is_empty()) =>
        {
            let json = if v.items.is_empty() {
                v.meta.clone()
            } else {
                serde_json::Value::Array(v.items.iter().map(|i| i.meta.clone()).collect())
            };
            write_atomic(
                &out.join(format!("{name}.json")),
                &serde_json::to_vec_pretty(&json)?,
            )?;
        }
        _ => write_atomic(&out.join(format!("{name}.rasv")), &v.encode())?,
    }
    Ok(())
}
