use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::Subcommand;
use ras_engine::cache::Cache;

#[derive(Subcommand)]
pub enum CacheCmd {
    /// Entries, objects and bytes held.
    Stats {
        /// Cache folder (default: RAS_CACHE_DIR, else the user's cache folder).
        #[arg(long)]
        cache_dir: Option<PathBuf>,
    },
    /// Re-hash every object; corrupt ones are removed (the next run recomputes them).
    /// Exit code 1 if anything was corrupt.
    Verify {
        #[arg(long)]
        cache_dir: Option<PathBuf>,
    },
    /// Remove temporary files, incomplete entries, entries older than --older-than-days, and
    /// objects no entry refers to.
    Gc {
        #[arg(long)]
        cache_dir: Option<PathBuf>,
        #[arg(long, value_name = "DAYS")]
        older_than_days: Option<u64>,
    },
    /// Remove everything.
    Clear {
        #[arg(long)]
        cache_dir: Option<PathBuf>,
    },
}

pub fn run(cmd: CacheCmd) -> Result<ExitCode> {
    let open = |d: &Option<PathBuf>| Cache::open(&Cache::default_dir(d.as_deref()));
    match cmd {
        CacheCmd::Stats { cache_dir } => {
            let c = open(&cache_dir)?;
            let s = c.stats();
            println!("cache    {}", s.root.display());
            println!("entries  {}", s.actions);
            println!(
                "objects  {} ({:.1} MiB)",
                s.objects,
                s.object_bytes as f64 / (1024.0 * 1024.0)
            );
            println!("tmp      {}", s.tmp_files);
            Ok(ExitCode::SUCCESS)
        }
        CacheCmd::Verify { cache_dir } => {
            let c = open(&cache_dir)?;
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
            older_than_days,
        } => {
            let c = open(&cache_dir)?;
            let r = c.gc(older_than_days);
            println!(
                "removed {} objects ({:.1} MiB), {} entries, {} temporary files",
                r.removed_objects,
                r.removed_bytes as f64 / (1024.0 * 1024.0),
                r.removed_actions,
                r.removed_tmp
            );
            Ok(ExitCode::SUCCESS)
        }
        CacheCmd::Clear { cache_dir } => {
            let c = open(&cache_dir)?;
            c.clear()?;
            println!("cleared {}", c.root().display());
            Ok(ExitCode::SUCCESS)
        }
    }
}
