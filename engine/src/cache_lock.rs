//! Who may use a cache folder: many runs at once (shared leases) or one `gc`/`clear` alone
//! (the exclusive lease), without `flock`.
//!
//! `flock`/`fcntl` locks are unreliable on the network filesystems clusters share a cache on
//! (NFSv3 needs a lock daemon that is often absent; some mounts silently make them local), and a
//! lock held by a node that died is never released. So a lease is a plain file:
//!
//! ```text
//! v1/locks/shared-HOST-PID-NONCE.json   one per open cache (every run), content: who
//! v1/locks/exclusive.json               held by gc/clear while they delete
//! ```
//!
//! - A file is created with `O_EXCL` (`create_new`), which NFSv3 and later implement atomically
//!   on the server, and its modification time is refreshed by rewriting it every
//!   [`HEARTBEAT`]. A lease whose file has not been refreshed for [`stale_after`] belongs to a
//!   process that died (kill -9, a lost node) and is ignored. Ages are measured against the
//!   modification time of a file the checker itself just wrote, so both sides use the file
//!   server's clock and clock skew between hosts does not matter.
//! - A run creates its shared lease first and then looks for a fresh exclusive lease; if there is
//!   one it withdraws and waits. gc creates the exclusive lease first, waits [`grace`] and then
//!   looks for fresh shared leases; if there are any it withdraws and fails (or waits, with
//!   `--wait`). Because each side announces itself before looking, at least one of them sees the
//!   other. The grace period covers NFS clients' cached directory listings and negative lookups
//!   (`acdirmax`, 60 s by default): on a network filesystem gc waits 65 s before trusting an
//!   empty listing; on a local one it waits nothing. `RAS_CACHE_LOCK_GRACE_SECS` overrides.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, SystemTime};

/// How often a held lease's file is rewritten.
pub const HEARTBEAT: Duration = Duration::from_secs(20);

/// A lease not refreshed for this long is dead (`RAS_CACHE_LEASE_STALE_SECS` overrides; tests use
/// a few seconds).
pub fn stale_after() -> Duration {
    env_secs("RAS_CACHE_LEASE_STALE_SECS").unwrap_or(Duration::from_secs(180))
}

fn env_secs(name: &str) -> Option<Duration> {
    std::env::var(name)
        .ok()
        .and_then(|v| v.trim().parse::<f64>().ok())
        .filter(|s| *s >= 0.0)
        .map(Duration::from_secs_f64)
}

/// How long gc waits after announcing itself before it trusts what it sees (see the module docs).
pub fn grace(dir: &Path) -> Duration {
    if let Some(d) = env_secs("RAS_CACHE_LOCK_GRACE_SECS") {
        return d;
    }
    if is_network_fs(dir) {
        Duration::from_secs(65)
    } else {
        Duration::ZERO
    }
}

/// Whether `dir` lies on a network filesystem, from the longest matching mount point of
/// `/proc/self/mounts` (false where that cannot be read).
pub fn is_network_fs(dir: &Path) -> bool {
    let dir = std::fs::canonicalize(dir).unwrap_or_else(|_| dir.to_path_buf());
    let Ok(mounts) = std::fs::read_to_string("/proc/self/mounts") else {
        return false;
    };
    let mut best: Option<(usize, String)> = None;
    for line in mounts.lines() {
        let mut f = line.split_whitespace();
        let (Some(_), Some(mp), Some(fs)) = (f.next(), f.next(), f.next()) else {
            continue;
        };
        let mp = mp.replace("\\040", " ");
        if dir.starts_with(&mp) && best.as_ref().is_none_or(|(n, _)| mp.len() > *n) {
            best = Some((mp.len(), fs.to_string()));
        }
    }
    best.is_some_and(|(_, fs)| {
        fs.starts_with("nfs")
            || fs.starts_with("fuse.")
            || [
                "cifs",
                "smb3",
                "lustre",
                "gpfs",
                "ceph",
                "beegfs",
                "glusterfs",
                "9p",
            ]
            .contains(&fs.as_str())
    })
}

/// This host's name (from `/proc`, else `$HOSTNAME`, else `host`); leases record it so a
/// stale lease from a dead process can be told from a live one on another host.
pub fn hostname() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .or_else(|| std::env::var("HOSTNAME").ok())
        .unwrap_or_else(|| "host".into())
}

/// Unique among processes and hosts sharing a folder: host, pid, a per-process counter and the
/// clock's nanoseconds (pids repeat across hosts and after reboots).
pub fn unique_name(prefix: &str) -> String {
    static N: AtomicU64 = AtomicU64::new(0);
    let nanos = SystemTime::now()
        .duration_since(SystemTime::UNIX_EPOCH)
        .map(|d| d.subsec_nanos())
        .unwrap_or(0);
    let host: String = hostname()
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect();
    format!(
        "{prefix}-{host}-{}-{}-{nanos:x}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    )
}

/// A held lease; the file is refreshed by a thread and removed on drop.
#[derive(Debug)]
pub struct Lease {
    path: PathBuf,
    stop: Arc<(Mutex<bool>, Condvar)>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Lease {
    /// The lease file, removed when the lease is dropped.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn start(path: PathBuf) -> Lease {
        let stop = Arc::new((Mutex::new(false), Condvar::new()));
        let (p, s) = (path.clone(), stop.clone());
        let thread = std::thread::Builder::new()
            .name("ras-cache-lease".into())
            .spawn(move || {
                let (lock, cv) = &*s;
                let mut stopped = lock.lock().unwrap_or_else(|e| e.into_inner());
                loop {
                    // Checked before waiting too: a stop set before this thread first ran
                    // would otherwise cost a whole heartbeat.
                    if *stopped {
                        return;
                    }
                    let (g, timeout) = cv
                        .wait_timeout(stopped, HEARTBEAT)
                        .unwrap_or_else(|e| e.into_inner());
                    stopped = g;
                    if !*stopped && timeout.timed_out() {
                        let _ = refresh(&p);
                    }
                }
            })
            .ok();
        Lease { path, stop, thread }
    }
}

impl Drop for Lease {
    fn drop(&mut self) {
        {
            let (lock, cv) = &*self.stop;
            *lock.lock().unwrap_or_else(|e| e.into_inner()) = true;
            cv.notify_all();
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        let _ = std::fs::remove_file(&self.path);
    }
}

fn content() -> Vec<u8> {
    serde_json::to_vec(&serde_json::json!({
        "host": hostname(),
        "pid": std::process::id(),
        "command": std::env::args().collect::<Vec<_>>().join(" "),
    }))
    .unwrap_or_default()
}

/// Rewrites a lease file in place, so its modification time is the file server's "now".
fn refresh(path: &Path) -> std::io::Result<()> {
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .truncate(true)
        .open(path)?;
    f.write_all(&content())
}

fn create_new(path: &Path) -> std::io::Result<()> {
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(path)?;
    f.write_all(&content())
}

/// The server-clock "now": the modification time of a file just written by us.
fn server_now(dir: &Path, fallback: &Path) -> SystemTime {
    let probe = dir.join(format!("{}.probe", unique_name("now")));
    let t = std::fs::write(&probe, b"")
        .and_then(|_| std::fs::metadata(&probe))
        .and_then(|m| m.modified());
    let _ = std::fs::remove_file(&probe);
    t.or_else(|_| std::fs::metadata(fallback).and_then(|m| m.modified()))
        .unwrap_or_else(|_| SystemTime::now())
}

fn fresh(path: &Path, now: SystemTime) -> bool {
    std::fs::metadata(path)
        .and_then(|m| m.modified())
        .is_ok_and(|t| now.duration_since(t).unwrap_or(Duration::ZERO) < stale_after())
}

/// Who holds a lease file (for messages).
pub fn describe(path: &Path) -> String {
    std::fs::read(path)
        .ok()
        .and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok())
        .map(|v| {
            format!(
                "{} pid {} ({})",
                v["host"].as_str().unwrap_or("?"),
                v["pid"],
                v["command"].as_str().unwrap_or("?")
            )
        })
        .unwrap_or_else(|| path.display().to_string())
}

/// File name of the exclusive lease that gc/clear take in `locks/`.
pub const EXCLUSIVE: &str = "exclusive.json";

/// Takes a shared lease in `locks`, waiting while a live gc/clear holds the exclusive one.
pub fn shared(locks: &Path) -> std::io::Result<Lease> {
    std::fs::create_dir_all(locks)?;
    let path = locks.join(format!("{}.json", unique_name("shared")));
    let excl = locks.join(EXCLUSIVE);
    let mut told = false;
    loop {
        create_new(&path)?;
        let lease = Lease::start(path.clone());
        if !excl.exists() || !fresh(&excl, server_now(locks, &path)) {
            return Ok(lease);
        }
        drop(lease);
        if !told {
            tracing::warn!(
                "cache is being cleaned by {}; waiting for it to finish",
                describe(&excl)
            );
            eprintln!("waiting: the cache is being cleaned by {}", describe(&excl));
            told = true;
        }
        std::thread::sleep(Duration::from_millis(500));
    }
}

/// Why the exclusive lease could not be taken.
#[derive(Debug)]
pub enum ExclusiveError {
    /// Reading or writing the lock folder failed.
    Io(std::io::Error),
    /// Another gc/clear holds it.
    Held(String),
    /// Runs hold shared leases (their descriptions).
    InUse(Vec<String>),
}

/// Takes the exclusive lease: announces it, waits the grace period, then requires that no live
/// shared lease exists, waiting up to `wait` for running jobs to finish. Dead leases are removed.
pub fn exclusive(locks: &Path, wait: Duration) -> Result<Lease, ExclusiveError> {
    std::fs::create_dir_all(locks).map_err(ExclusiveError::Io)?;
    let excl = locks.join(EXCLUSIVE);
    if let Err(e) = create_new(&excl) {
        if e.kind() != std::io::ErrorKind::AlreadyExists {
            return Err(ExclusiveError::Io(e));
        }
        if fresh(&excl, server_now(locks, &excl)) {
            return Err(ExclusiveError::Held(describe(&excl)));
        }
        // A dead gc's lease: take it over by renaming ours over it.
        let mine = locks.join(format!("{}.json", unique_name("takeover")));
        create_new(&mine).map_err(ExclusiveError::Io)?;
        std::fs::rename(&mine, &excl).map_err(ExclusiveError::Io)?;
    }
    let lease = Lease::start(excl.clone());
    std::thread::sleep(grace(locks));
    let deadline = std::time::Instant::now() + wait;
    loop {
        let now = server_now(locks, &excl);
        let mut live = Vec::new();
        for entry in std::fs::read_dir(locks)
            .map_err(ExclusiveError::Io)?
            .flatten()
        {
            let p = entry.path();
            let name = entry.file_name().to_string_lossy().to_string();
            if !name.starts_with("shared-") {
                continue;
            }
            if fresh(&p, now) {
                live.push(describe(&p));
            } else {
                let _ = std::fs::remove_file(&p);
            }
        }
        if live.is_empty() {
            return Ok(lease);
        }
        if std::time::Instant::now() >= deadline {
            return Err(ExclusiveError::InUse(live));
        }
        std::thread::sleep(Duration::from_millis(500));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gc_is_refused_while_a_run_holds_the_cache_and_runs_wait_for_gc() {
        let d = tempfile::tempdir().unwrap();
        let locks = d.path().join("locks");
        let run = shared(&locks).unwrap();
        match exclusive(&locks, Duration::ZERO) {
            Err(ExclusiveError::InUse(who)) => {
                assert_eq!(who.len(), 1);
                assert!(who[0].contains(&std::process::id().to_string()), "{who:?}");
            }
            other => panic!("gc must be refused while a run holds the cache: {other:?}"),
        }
        assert!(!locks.join(EXCLUSIVE).exists(), "a refused gc withdraws");
        drop(run);
        let gc = exclusive(&locks, Duration::ZERO).unwrap();
        assert!(matches!(
            exclusive(&locks, Duration::ZERO),
            Err(ExclusiveError::Held(_))
        ));
        // A run that starts during gc waits until gc ends.
        let started = std::time::Instant::now();
        let t = std::thread::spawn(move || {
            let l = shared(&locks).unwrap();
            (std::time::Instant::now(), l.path().to_path_buf())
        });
        std::thread::sleep(Duration::from_millis(700));
        let released = std::time::Instant::now();
        drop(gc);
        let (acquired, _) = t.join().unwrap();
        assert!(acquired >= released, "the run waited for gc");
        assert!(started.elapsed() < Duration::from_secs(10));
    }

    #[test]
    fn a_dead_runs_lease_does_not_block_gc() {
        let d = tempfile::tempdir().unwrap();
        let locks = d.path().join("locks");
        std::fs::create_dir_all(&locks).unwrap();
        let dead = locks.join("shared-otherhost-1-0-0.json");
        std::fs::write(&dead, br#"{"host":"otherhost","pid":1}"#).unwrap();
        let old = SystemTime::now() - Duration::from_secs(3600);
        std::fs::File::options()
            .write(true)
            .open(&dead)
            .unwrap()
            .set_modified(old)
            .unwrap();
        let gc = exclusive(&locks, Duration::ZERO).unwrap();
        assert!(!dead.exists(), "dead leases are removed");
        drop(gc);
        assert!(!locks.join(EXCLUSIVE).exists());
    }
}
