//! Slurm: one `sbatch --array` job per submission; each array task runs one chunk of items with
//! the same per-item code as a local batch, against the shared `--cache-dir`.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::{Command, ExitCode};

use anyhow::{bail, Context, Result};
use clap::Args;
use ras_engine::cache::Cache;
use serde::{Deserialize, Serialize};

use crate::cmd_batch::{self, ItemArgs, ItemStatus, Layout};

pub const SUBMIT_ABOUT: &str = "\
Submit the unfinished items of a manifest as one Slurm array job.

Writes OUT/.batch/slurm/sub-N.sh (an sbatch script; each array task runs --chunk items with
`ras batch task`) and submits it with sbatch. OUT and --cache-dir must be on a filesystem every
compute node sees (the cache is safe for many writers on NFS: see ARCHITECTURE.md), and so must
the ras binary (--ras, default: this one) and the inputs. Items already done are not submitted;
failed ones only with --retry-failed. Follow with `ras batch status OUT` and `ras batch collect OUT`.

Example:
  ras batch submit videos.txt -o /shared/out --cache-dir /shared/ras-cache \\
      --partition gpu --gpus-per-task 1 --cpus-per-task 8 --mem 64G --time 2:00:00 \\
      --config configs/real-models.yaml";

#[derive(Args)]
pub struct SubmitArgs {
    #[command(flatten)]
    pub items: ItemArgs,
    /// Submit to Slurm (the only scheduler supported; the flag makes the intent explicit).
    #[arg(long)]
    pub slurm: bool,
    #[arg(long)]
    pub partition: Option<String>,
    #[arg(long, value_name = "N")]
    pub gpus_per_task: Option<u32>,
    #[arg(long, value_name = "N")]
    pub cpus_per_task: Option<u32>,
    /// Memory per task, e.g. 64G.
    #[arg(long)]
    pub mem: Option<String>,
    /// Time limit per task, e.g. 2:00:00.
    #[arg(long)]
    pub time: Option<String>,
    /// Items per array task.
    #[arg(long, default_value_t = 1)]
    pub chunk: usize,
    /// At most this many tasks at once (`--array=...%N`).
    #[arg(long, value_name = "N")]
    pub max_running: Option<usize>,
    /// Extra sbatch option, e.g. --sbatch-arg=--account=proj; repeatable.
    #[arg(long = "sbatch-arg", value_name = "OPT", allow_hyphen_values = true)]
    pub sbatch_args: Vec<String>,
    /// The ras binary the tasks run (must be visible on the compute nodes).
    #[arg(long)]
    pub ras: Option<PathBuf>,
    /// Write the script but do not call sbatch.
    #[arg(long)]
    pub dry_run: bool,
}

#[derive(Args)]
pub struct TaskArgs {
    /// Batch folder.
    pub out: PathBuf,
    #[arg(long)]
    pub submission: u32,
    /// The array task index (default: SLURM_ARRAY_TASK_ID).
    #[arg(long)]
    pub index: Option<usize>,
    #[arg(long)]
    pub cache_dir: Option<PathBuf>,
}

/// One submission: which items its tasks run.
#[derive(Serialize, Deserialize)]
struct Submission {
    n: u32,
    job_id: Option<String>,
    chunk: usize,
    items: Vec<String>,
    cache_dir: PathBuf,
    submitted_unix: u64,
}

fn slurm_dir(layout: &Layout) -> PathBuf {
    layout.out.join(".batch/slurm")
}

fn submissions(layout: &Layout) -> Vec<Submission> {
    let mut v: Vec<Submission> = std::fs::read_dir(slurm_dir(layout))
        .into_iter()
        .flatten()
        .flatten()
        .filter(|e| {
            let n = e.file_name().to_string_lossy().to_string();
            n.starts_with("sub-") && n.ends_with(".json")
        })
        .filter_map(|e| serde_json::from_slice(&std::fs::read(e.path()).ok()?).ok())
        .collect();
    v.sort_by_key(|s| s.n);
    v
}

/// Single-quotes for bash.
fn sh(s: &str) -> String {
    format!("'{}'", s.replace('\'', "'\\''"))
}

pub fn submit(a: SubmitArgs) -> Result<ExitCode> {
    if !a.slurm {
        bail!("ras batch submit: say which scheduler: --slurm (the only one supported)");
    }
    anyhow::ensure!(a.chunk >= 1, "--chunk must be at least 1");
    let layout = Layout::new(&a.items.out)?;
    let cache_dir = std::path::absolute(Cache::default_dir(a.items.cache_dir.as_deref()))?;
    let cache = Cache::open(&cache_dir)?;
    let items = cmd_batch::load_items(&a.items, &cache)?;
    drop(cache);
    cmd_batch::check_out(&layout, &items)?;
    layout.write_items(&items)?;
    let alive = job_states(&layout).unwrap_or_default();
    let todo: Vec<_> = cmd_batch::todo(&layout, &items, a.items.retry_failed)
        .into_iter()
        .filter(|it| {
            // Items a live task of an earlier submission holds are not submitted twice.
            let r = layout.record(&it.id);
            !(matches!(r.status, ItemStatus::Queued | ItemStatus::Running)
                && r.slurm_job.as_ref().is_some_and(|j| alive.contains_key(j)))
        })
        .collect();
    if todo.is_empty() {
        println!(
            "nothing to submit: all {} items are finished or in the queue{}",
            items.len(),
            if a.items.retry_failed {
                ""
            } else {
                " (failed items are resubmitted with --retry-failed)"
            }
        );
        layout.write_summary(&items)?;
        return Ok(ExitCode::SUCCESS);
    }
    let dir = slurm_dir(&layout);
    std::fs::create_dir_all(&dir)?;
    let n = submissions(&layout).last().map_or(0, |s| s.n + 1);
    let tasks = todo.len().div_ceil(a.chunk);
    let ras = match &a.ras {
        Some(p) => std::path::absolute(p)?,
        None => std::env::current_exe().context("cannot find the ras binary; pass --ras")?,
    };
    let mut script = String::from("#!/bin/bash\n");
    let mut opt = |k: &str, v: String| script.push_str(&format!("#SBATCH --{k}={v}\n"));
    opt("job-name", "ras-batch".into());
    opt(
        "array",
        format!(
            "0-{}{}",
            tasks - 1,
            a.max_running.map(|m| format!("%{m}")).unwrap_or_default()
        ),
    );
    opt("output", format!("{}/task-%A_%a.log", dir.display()));
    opt("chdir", std::env::current_dir()?.display().to_string());
    if let Some(p) = &a.partition {
        opt("partition", p.clone());
    }
    if let Some(g) = a.gpus_per_task {
        opt("gpus-per-task", g.to_string());
    }
    if let Some(c) = a.cpus_per_task {
        opt("cpus-per-task", c.to_string());
    }
    if let Some(m) = &a.mem {
        opt("mem", m.clone());
    }
    if let Some(t) = &a.time {
        opt("time", t.clone());
    }
    for extra in &a.sbatch_args {
        script.push_str(&format!("#SBATCH {extra}\n"));
    }
    script.push_str(&format!(
        "# {} items of {}, {} per task. Generated by `ras batch submit`.\nset -euo pipefail\nexec {} batch task {} --submission {n} --cache-dir {}\n",
        todo.len(),
        layout.out.display(),
        a.chunk,
        sh(&ras.display().to_string()),
        sh(&layout.out.display().to_string()),
        sh(&cache_dir.display().to_string()),
    ));
    let script_path = dir.join(format!("sub-{n}.sh"));
    cmd_batch::write_unique(&script_path, script.as_bytes())?;
    let mut sub = Submission {
        n,
        job_id: None,
        chunk: a.chunk,
        items: todo.iter().map(|it| it.id.clone()).collect(),
        cache_dir,
        submitted_unix: Cache::now_unix(),
    };
    let sub_path = dir.join(format!("sub-{n}.json"));
    if a.dry_run {
        cmd_batch::write_unique(&sub_path, &serde_json::to_vec_pretty(&sub)?)?;
        println!("wrote {} (not submitted: --dry-run)", script_path.display());
        return Ok(ExitCode::SUCCESS);
    }
    // The submission is recorded before sbatch runs: a task may start before sbatch returns.
    cmd_batch::write_unique(&sub_path, &serde_json::to_vec_pretty(&sub)?)?;
    let out = Command::new("sbatch")
        .arg("--parsable")
        .arg(&script_path)
        .output()
        .context("cannot run sbatch (is Slurm installed and on PATH?)")?;
    if !out.status.success() {
        bail!(
            "sbatch refused {}: {}",
            script_path.display(),
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    let job = String::from_utf8_lossy(&out.stdout)
        .trim()
        .split(';')
        .next()
        .unwrap_or("")
        .to_string();
    anyhow::ensure!(!job.is_empty(), "sbatch printed no job id");
    sub.job_id = Some(job.clone());
    cmd_batch::write_unique(&sub_path, &serde_json::to_vec_pretty(&sub)?)?;
    for (i, id) in sub.items.iter().enumerate() {
        let mut r = layout.record(id);
        // A fast task may already have started or finished this item.
        let ours = r
            .slurm_job
            .as_deref()
            .is_some_and(|j| j.starts_with(&format!("{job}_")));
        if !ours && !r.status.finished() {
            r.status = ItemStatus::Queued;
            r.slurm_job = Some(format!("{job}_{}", i / a.chunk));
            r.updated_unix = Cache::now_unix();
            layout.write_record(&r)?;
        }
    }
    layout.write_summary(&items)?;
    println!(
        "submitted job {job}: {tasks} array task(s), {} item(s); follow with `ras batch status {}`",
        sub.items.len(),
        layout.out.display()
    );
    Ok(ExitCode::SUCCESS)
}

pub fn task(a: TaskArgs) -> Result<ExitCode> {
    let layout = Layout::new(&a.out)?;
    let items = layout.read_items()?;
    let sub_path = slurm_dir(&layout).join(format!("sub-{}.json", a.submission));
    let sub: Submission = serde_json::from_slice(
        &std::fs::read(&sub_path).with_context(|| format!("cannot read {}", sub_path.display()))?,
    )?;
    let index = match a.index {
        Some(i) => i,
        None => std::env::var("SLURM_ARRAY_TASK_ID")
            .ok()
            .and_then(|v| v.parse().ok())
            .context("no --index and no SLURM_ARRAY_TASK_ID")?,
    };
    let job = std::env::var("SLURM_ARRAY_JOB_ID")
        .ok()
        .or(sub.job_id.clone())
        .map(|j| format!("{j}_{index}"));
    let cache_dir = a.cache_dir.unwrap_or(sub.cache_dir.clone());
    let mine: Vec<_> = sub
        .items
        .iter()
        .skip(index * sub.chunk)
        .take(sub.chunk)
        .collect();
    anyhow::ensure!(
        !mine.is_empty(),
        "array index {index} is past the {} items of submission {}",
        sub.items.len(),
        sub.n
    );
    // Hold the cache for the whole task, so gc waits for it.
    let cache = Cache::open(&cache_dir)?;
    let mut failed = 0;
    for id in mine {
        let Some(item) = items.iter().find(|it| &it.id == id) else {
            bail!("item {id} of submission {} is not in items.json", sub.n);
        };
        if layout.record(id).status.finished() && layout.item_out(id).join("run.json").is_file() {
            eprintln!("{id}: already finished");
            continue;
        }
        let cpus = std::env::var("SLURM_CPUS_PER_TASK")
            .ok()
            .and_then(|v| v.parse().ok());
        let o = cmd_batch::run_item(&layout, item, Some(cache_dir.as_path()), cpus, job.clone())?;
        eprintln!("{id}: {}", o.status.name());
        if o.status == ItemStatus::Failed || o.interrupted {
            failed += 1;
        }
        layout.write_summary(&items)?;
    }
    drop(cache);
    Ok(if failed > 0 {
        ExitCode::from(2)
    } else {
        ExitCode::SUCCESS
    })
}

/// State of every array task of this batch's jobs that Slurm still lists (`squeue`), keyed
/// `JOBID_TASK`; `None` when squeue cannot be run.
pub fn job_states(layout: &Layout) -> Option<BTreeMap<String, String>> {
    let jobs: Vec<String> = submissions(layout)
        .into_iter()
        .filter_map(|s| s.job_id)
        .collect();
    if jobs.is_empty() {
        return Some(BTreeMap::new());
    }
    let out = Command::new("squeue")
        .args(["-h", "-r", "-o", "%i %T", "-j", &jobs.join(",")])
        .output()
        .ok()?;
    if !out.status.success() {
        // squeue fails for job ids it no longer knows: nothing of ours is queued.
        let err = String::from_utf8_lossy(&out.stderr);
        return err.contains("Invalid job id").then(BTreeMap::new);
    }
    Some(
        String::from_utf8_lossy(&out.stdout)
            .lines()
            .filter_map(|l| {
                let (id, st) = l.trim().split_once(' ')?;
                Some((id.to_string(), st.to_string()))
            })
            .collect(),
    )
}

/// The jobs of this batch with what squeue and sacct say about them.
pub fn print_jobs(layout: &Layout) {
    let subs = submissions(layout);
    if subs.is_empty() {
        return;
    }
    println!("slurm jobs:");
    let queued = job_states(layout);
    for s in &subs {
        let Some(job) = &s.job_id else {
            println!("  submission {}: not submitted", s.n);
            continue;
        };
        let mut states: BTreeMap<String, usize> = BTreeMap::new();
        if let Some(q) = &queued {
            for (id, st) in q {
                if id.split('_').next() == Some(job.as_str()) {
                    *states.entry(st.clone()).or_default() += 1;
                }
            }
        }
        let acct = Command::new("sacct")
            .args(["-n", "-P", "-X", "-o", "JobID,State,ExitCode", "-j", job])
            .output();
        let acct = match acct {
            Ok(o) if o.status.success() => {
                let mut by: BTreeMap<String, usize> = BTreeMap::new();
                for l in String::from_utf8_lossy(&o.stdout).lines() {
                    if let Some(st) = l.split('|').nth(1) {
                        *by.entry(st.to_string()).or_default() += 1;
                    }
                }
                by.iter()
                    .map(|(k, v)| format!("{v} {k}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            }
            Ok(o) => format!(
                "sacct unavailable ({})",
                String::from_utf8_lossy(&o.stderr)
                    .lines()
                    .next()
                    .unwrap_or("")
                    .trim()
            ),
            Err(_) => "sacct not installed".into(),
        };
        println!(
            "  job {job} (submission {}, {} items): queue: {}; accounting: {}",
            s.n,
            s.items.len(),
            if states.is_empty() {
                "none left".to_string()
            } else {
                states
                    .iter()
                    .map(|(k, v)| format!("{v} {k}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            },
            acct
        );
    }
}
