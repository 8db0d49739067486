use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Context, Result};
use clap::Subcommand;
use ras_engine::cache::{Cache, GcOptions};

#[derive(Subcommand)]
pub enum CacheCmd {
    /// Entries, objects and bytes held; --by-graph: what each graph's runs use and share.
    Stats {
        /// Cache folder (default: RAS_CACHE_DIR, else the user's cache folder).
        #[arg(long)]
        cache_dir: Option<PathBuf>,
        /// One row per graph: runs recorded, entries used, entries shared with other graphs,
        /// bytes.
        #[arg(long)]
        by_graph: bool,
    },
    /// Re-hash every object; corrupt ones are removed (the next run recomputes them).
    /// Exit code 1 if anything was corrupt.
    Verify {
        #[arg(long)]
        cache_dir: Option<PathBuf>,
    },
    /// Remove temporary files, incomplete entries, entries unused for --keep-days, then the
    /// least recently used entries until the cache fits --max-size, then every object no entry
    /// refers to. Refused while a run uses the cache (runs hold a lease; see ARCHITECTURE.md).
    Gc {
        #[arg(long)]
        cache_dir: Option<PathBuf>,
        /// Remove entries not used (computed or hit) for this many days.
        #[arg(long, value_name = "DAYS", alias = "older-than-days")]
        keep_days: Option<f64>,
        /// Evict least-recently-used entries until the objects left fit, e.g. 50G, 800M.
        #[arg(long, value_name = "SIZE", value_parser = parse_size)]
        max_size: Option<u64>,
        /// Wait up to this many seconds for running jobs to release the cache.
        #[arg(long, value_name = "SECONDS", default_value_t = 0)]
        wait: u64,
    },
    /// Remove everything (refused while a run uses the cache).
    Clear {
        #[arg(long)]
        cache_dir: Option<PathBuf>,
        #[arg(long, value_name = "SECONDS", default_value_t = 0)]
        wait: u64,
    },
}

/// `800M`, `50G`, `1.5T`, `4096` (bytes); binary units.
pub fn parse_size(s: &str) -> Result<u64, String> {
    let t = s.trim();
    let (num, mult) = match t.char_indices().last() {
        Some((i, c)) if c.is_ascii_alphabetic() => {
            let m: u64 = match c.to_ascii_uppercase() {
                'K' => 1 << 10,
                'M' => 1 << 20,
                'G' => 1 << 30,
                'T' => 1 << 40,
                'B' => 1,
                _ => return Err(format!("`{s}`: unknown unit `{c}` (use K, M, G or T)")),
            };
            (&t[..i], m)
        }
        _ => (t, 1),
    };
    num.trim()
        .parse::<f64>()
        .ok()
        .filter(|v| v.is_finite() && *v >= 0.0)
        .map(|v| (v * mult as f64) as u64)
        .ok_or_else(|| format!("`{s}` is not a size (for example 800M or 50G)"))
}

fn mib(b: u64) -> f64 {
    b as f64 / (1024.0 * 1024.0)
}

pub fn run(cmd: CacheCmd) -> Result<ExitCode> {
    let dir = |d: &Option<PathBuf>| Cache::default_dir(d.as_deref());
    match cmd {
        CacheCmd::Stats {
            cache_dir,
            by_graph,
        } => {
            let c = Cache::open(&dir(&cache_dir))?;
            let s = c.stats();
            println!("cache    {}", s.root.display());
            println!("entries  {}", s.actions);
            println!("objects  {} ({:.1} MiB)", s.objects, mib(s.object_bytes));
            println!("tmp      {}", s.tmp_files);
            if by_graph {
                let rows = c.stats_by_graph();
                let w = rows.iter().map(|r| r.graph.len()).max().unwrap_or(5).max(5);
                println!(
                    "\n{:<w$}  {:>5}  {:>7}  {:>6}  {:>9}",
                    "graph", "runs", "entries", "shared", "MiB"
                );
                for r in &rows {
                    println!(
                        "{:<w$}  {:>5}  {:>7}  {:>6}  {:>9.1}",
                        r.graph,
                        r.runs,
                        r.entries,
                        r.shared_entries,
                        mib(r.bytes)
                    );
                }
                if rows.is_empty() {
                    println!("(no runs recorded yet)");
                }
            }
            Ok(ExitCode::SUCCESS)
        }
        CacheCmd::Verify { cache_dir } => {
            let c = Cache::open(&dir(&cache_dir))?;
            let r = c.verify();
            println!(
                "checked {} objects: {} corrupt (removed), {} entries refer to missing objects",
                r.checked,
                r.corrupt.len(),
                r.dangling_actions.len()
            );
            for p in &r.corrupt {
                println!("  corrupt {}", p.display());
            }
            Ok(if r.corrupt.is_empty() {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(1)
            })
        }
        CacheCmd::Gc {
            cache_dir,
            keep_days,
            max_size,
            wait,
        } => {
            if let Some(d) = keep_days {
                anyhow::ensure!(d >= 0.0, "--keep-days must not be negative");
            }
            let c = Cache::open_exclusive(&dir(&cache_dir), Duration::from_secs(wait))
                .context("ras cache gc")?;
            let r = c.gc(&GcOptions {
                keep_days,
                max_bytes: max_size,
            });
            println!(
                "removed {} objects ({:.1} MiB), {} entries, {} temporary files; {:.1} MiB kept",
                r.removed_objects,
                mib(r.removed_bytes),
                r.removed_actions,
                r.removed_tmp,
                mib(r.kept_bytes)
            );
            Ok(ExitCode::SUCCESS)
        }
        CacheCmd::Clear { cache_dir, wait } => {
            let c = Cache::open_exclusive(&dir(&cache_dir), Duration::from_secs(wait))
                .context("ras cache clear")?;
            c.clear()?;
            println!("cleared {}", c.root().display());
            Ok(ExitCode::SUCCESS)
        }
    }
}
