//! The content-addressed cache.
//!
//! Layout under the cache folder:
//!
//! ```text
//! v1/objects/ab/abcdef…   value wire bytes, named by the BLAKE3 hash of those bytes
//! v1/actions/12/123456…   JSON: which output hashes a node run with this key produced
//! v1/tmp/                 files being written (renamed into place when complete)
//! v1/refs/GRAPH/…         JSON: which action keys one run of graph GRAPH used (for stats)
//! v1/digests/ab/…         memo: content digest of an input file by (path, size, mtime, inode)
//! v1/locks/               leases: runs share the cache, gc/clear hold it alone (cache_lock)
//! ```
//!
//! Two-level addressing is what gives early cutoff: an action key hashes the *content hashes* of
//! a node's inputs, so a node whose upstream recomputed but produced identical bytes still hits.
//!
//! Every file is written under `tmp/` (a name unique across hosts), fsynced and renamed into
//! place, so a killed process leaves either the old state or the new one, never half an entry,
//! and a failed write (a full disk) removes its temporary file. Nothing relies on `flock`, so
//! many processes on many hosts can share one cache folder on NFS: two writers of the same
//! object write the same bytes and either rename wins; two writers of the same action both
//! succeed and the last rename is the entry (both are complete and equivalent). Objects are
//! verified by re-hashing on read; a corrupt object is reported, removed and recomputed by the
//! caller.
//!
//! Least-recently-used order for `gc --max-size` is the modification time of action files, which
//! a hit refreshes (access times are unreliable: `noatime`, `relatime`, NFS attribute caches).
//!
//! The layout maps one-to-one onto an object store (a later remote cache): `objects/` and
//! `actions/` are immutable blobs under their hex names (PUT-if-absent; a re-PUT of an action is
//! harmless), `refs/` are small append-only records, and LRU is the object store's
//! last-modified/lifecycle rule. Only `locks/` and `tmp/` have no remote counterpart: an object
//! store PUT is atomic by itself, and a remote cache is cleaned by lifecycle rules, not by gc.

use std::collections::{BTreeMap, BTreeSet};
use std::io;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use ras_plugin_api::Value;
use serde::{Deserialize, Serialize};

use crate::cache_lock::{self, ExclusiveError, Lease};
use crate::hash::{hash_bytes, Digest};
use crate::CACHE_SCHEMA_VERSION;

/// Why a cache operation failed. Each names the file or folder involved, so a message is
/// actionable without a backtrace.
#[derive(Debug, thiserror::Error)]
pub enum CacheError {
    /// A filesystem call on `path` failed (permissions, a full disk, a vanished NFS mount).
    #[error("cache {path}: {source}")]
    Io {
        /// The file or folder the call was on.
        path: PathBuf,
        /// The operating system's error.
        source: io::Error,
    },
    /// An object whose bytes no longer hash to its name, or an entry that does not parse;
    /// the caller removes it and recomputes.
    #[error("corrupt cache object {path}: {reason}")]
    Corrupt {
        /// The damaged file.
        path: PathBuf,
        /// What the check found.
        reason: String,
    },
    /// `gc` or `clear` holds the cache alone; opening it for a run would race the deletion.
    #[error("cache {path} is being cleaned by {holder}; try again when it has finished")]
    Locked {
        /// The cache folder.
        path: PathBuf,
        /// Who holds the exclusive lease (host, pid, command).
        holder: String,
    },
    /// `gc` or `clear` was asked for while runs hold the cache: cleaning would delete their
    /// results.
    #[error("cache {path} is in use by {} run(s): {}; cleaning it now would delete their results (wait for them, or pass --wait SECONDS)", .holders.len(), .holders.join("; "))]
    InUse {
        /// The cache folder.
        path: PathBuf,
        /// One line per run holding a shared lease (host, pid, command).
        holders: Vec<String>,
    },
}

/// What one node run produced, recorded under its cache key.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ActionEntry {
    /// The node type that ran (`geometry.estimate`), for `cache stats` and debugging.
    pub node_type: String,
    /// Informational only (the key does not depend on where the node sits in a graph).
    pub node_path: String,
    /// Output port -> hex digest of the object holding its value.
    pub outputs: BTreeMap<String, String>,
    /// How long the computation took, so a hit can report the time it saved.
    pub seconds: f64,
    /// When the entry was written, seconds since the Unix epoch.
    pub created_unix: u64,
}

/// A summary of what the cache folder holds (`ras cache stats`).
#[derive(Debug, Default, Clone, Serialize)]
pub struct CacheStats {
    /// The cache folder (its `v1/` level).
    pub root: PathBuf,
    /// Action entries (node runs recorded).
    pub actions: usize,
    /// Objects (distinct values).
    pub objects: usize,
    /// Total bytes of the objects.
    pub object_bytes: u64,
    /// Files left in `tmp/` by writes that never finished (a crash); `gc` removes them.
    pub tmp_files: usize,
}

/// What `ras cache verify` found: every object re-hashed, every action's outputs looked up.
#[derive(Debug, Default, Clone, Serialize)]
pub struct VerifyReport {
    /// Objects re-hashed.
    pub checked: usize,
    /// Objects whose bytes no longer match their name (removed by verify).
    pub corrupt: Vec<PathBuf>,
    /// Actions naming an object that is gone (they would miss, and be recomputed).
    pub dangling_actions: Vec<PathBuf>,
}

/// What one `gc` removed and kept.
#[derive(Debug, Default, Clone, Serialize)]
pub struct GcReport {
    /// Objects deleted.
    pub removed_objects: usize,
    /// Bytes of the objects deleted.
    pub removed_bytes: u64,
    /// Action entries deleted.
    pub removed_actions: usize,
    /// Temporary files deleted.
    pub removed_tmp: usize,
    /// Bytes of objects left.
    pub kept_bytes: u64,
}

/// What `gc` may remove besides garbage (temporary files, incomplete entries, unreferenced
/// objects, which always go).
#[derive(Debug, Default, Clone, Copy)]
pub struct GcOptions {
    /// Remove entries not used (computed or hit) for this many days.
    pub keep_days: Option<f64>,
    /// Then remove least-recently-used entries until the objects still referenced fit.
    pub max_bytes: Option<u64>,
}

/// One graph's share of the cache (`ras cache stats --by-graph`).
#[derive(Debug, Default, Clone, Serialize)]
pub struct GraphUsage {
    /// The graph file's label, as `ras run` set it.
    pub graph: String,
    /// Runs recorded for this graph.
    pub runs: usize,
    /// Distinct entries its runs used that still exist.
    pub entries: usize,
    /// Of those, entries some other graph's runs used too.
    pub shared_entries: usize,
    /// Bytes of the objects those entries name (each object once).
    pub bytes: u64,
}

/// A run's record of the entries it used, under `refs/GRAPH/`.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct RefRecord {
    graph: String,
    created_unix: u64,
    keys: Vec<String>,
}

/// An open cache folder. Opening takes a shared lease (runs) or an exclusive one (gc/clear), so
/// cleaning never deletes what a live run is about to read; dropping it records what this run
/// used, for `stats --by-graph`.
pub struct Cache {
    root: PathBuf,
    counter: AtomicU64,
    /// Keeps gc/clear away while this cache is open (or, for gc/clear, keeps runs away).
    _lease: Option<Lease>,
    /// The graph whose run this is: set by `ras run`, so that stats can say what graphs share.
    label: Option<String>,
    used: Mutex<BTreeSet<String>>,
}

fn io_err(path: &Path) -> impl FnOnce(io::Error) -> CacheError + '_ {
    move |source| CacheError::Io {
        path: path.to_path_buf(),
        source,
    }
}

impl Cache {
    /// The cache folder a run uses: `--cache-dir`, else `RAS_CACHE_DIR`, else the user's cache
    /// folder (`$XDG_CACHE_HOME/ras` or `~/.cache/ras`).
    pub fn default_dir(flag: Option<&Path>) -> PathBuf {
        if let Some(p) = flag {
            return p.to_path_buf();
        }
        if let Some(p) = std::env::var_os("RAS_CACHE_DIR").filter(|v| !v.is_empty()) {
            return PathBuf::from(p);
        }
        if let Some(p) = std::env::var_os("XDG_CACHE_HOME").filter(|v| !v.is_empty()) {
            return PathBuf::from(p).join("ras");
        }
        if let Some(home) = std::env::var_os("HOME").filter(|v| !v.is_empty()) {
            return PathBuf::from(home).join(".cache").join("ras");
        }
        std::env::temp_dir().join("ras-cache")
    }

    /// Opens a cache for use by a run: takes a shared lease, waiting while gc/clear runs.
    pub fn open(dir: &Path) -> Result<Cache, CacheError> {
        let root = Self::prepare(dir)?;
        let locks = root.join("locks");
        let lease = cache_lock::shared(&locks).map_err(io_err(&locks))?;
        Ok(Self::with_lease(root, lease))
    }

    /// Opens a cache for gc/clear: the exclusive lease, refused while another gc holds it or any
    /// live run holds a shared lease (after waiting up to `wait` for them to end).
    pub fn open_exclusive(dir: &Path, wait: Duration) -> Result<Cache, CacheError> {
        let root = Self::prepare(dir)?;
        let locks = root.join("locks");
        let lease = cache_lock::exclusive(&locks, wait).map_err(|e| match e {
            ExclusiveError::Io(source) => CacheError::Io {
                path: locks.clone(),
                source,
            },
            ExclusiveError::Held(holder) => CacheError::Locked {
                path: dir.to_path_buf(),
                holder,
            },
            ExclusiveError::InUse(holders) => CacheError::InUse {
                path: dir.to_path_buf(),
                holders,
            },
        })?;
        Ok(Self::with_lease(root, lease))
    }

    fn prepare(dir: &Path) -> Result<PathBuf, CacheError> {
        let root = dir.join(format!("v{CACHE_SCHEMA_VERSION}"));
        for sub in ["objects", "actions", "tmp", "locks"] {
            let p = root.join(sub);
            std::fs::create_dir_all(&p).map_err(io_err(&p))?;
        }
        // Input digests of every run on this cache are remembered beside it.
        crate::hash::set_digest_memo_dir(Some(root.join("digests")));
        Ok(root)
    }

    fn with_lease(root: PathBuf, lease: Lease) -> Cache {
        Cache {
            root,
            counter: AtomicU64::new(0),
            _lease: Some(lease),
            label: None,
            used: Mutex::new(BTreeSet::new()),
        }
    }

    /// Names the graph this cache serves, so the entries its run used are recorded under
    /// `refs/LABEL/` when the cache is dropped (`ras cache stats --by-graph`).
    pub fn with_label(mut self, label: &str) -> Cache {
        self.label = Some(label.to_string());
        self
    }

    fn note_used(&self, key: &Digest) {
        if self.label.is_some() {
            self.used
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .insert(key.to_hex());
        }
    }

    /// The cache folder (its `v1/` level).
    pub fn root(&self) -> &Path {
        &self.root
    }

    fn object_path(&self, d: &Digest) -> PathBuf {
        let hex = d.to_hex();
        self.root.join("objects").join(&hex[..2]).join(hex)
    }

    fn action_path(&self, key: &Digest) -> PathBuf {
        let hex = key.to_hex();
        self.root
            .join("actions")
            .join(&hex[..2])
            .join(format!("{hex}.json"))
    }

    /// Writes `bytes` to `dest` atomically: a temporary file in `tmp/` (same filesystem, a name
    /// no other process on any host uses), fsynced, then renamed. Any failure removes the
    /// temporary file, so a full disk leaves nothing behind.
    fn write_atomic(&self, dest: &Path, bytes: &[u8]) -> Result<(), CacheError> {
        let n = self.counter.fetch_add(1, Ordering::Relaxed);
        let tmp = self
            .root
            .join("tmp")
            .join(format!("{}-{n}.tmp", cache_lock::unique_name("w")));
        let written = (|| {
            let mut f = std::fs::File::create(&tmp).map_err(io_err(&tmp))?;
            f.write_all(bytes).map_err(io_err(&tmp))?;
            f.sync_all().map_err(io_err(&tmp))?;
            drop(f);
            if let Some(parent) = dest.parent() {
                std::fs::create_dir_all(parent).map_err(io_err(parent))?;
            }
            std::fs::rename(&tmp, dest).map_err(io_err(dest))
        })();
        if written.is_err() {
            let _ = std::fs::remove_file(&tmp);
        }
        written
    }

    /// Stores already-encoded value bytes under their known hash (skipped if present).
    pub fn put_encoded(&self, hash: &Digest, bytes: &[u8]) -> Result<(), CacheError> {
        let p = self.object_path(hash);
        if p.exists() {
            return Ok(());
        }
        self.write_atomic(&p, bytes)
    }

    /// Stores a value as an object (wire bytes named by their hash) and returns that digest;
    /// storing bytes already present writes nothing.
    pub fn put_value(&self, v: &Value) -> Result<Digest, CacheError> {
        let bytes = v.encode();
        let h = hash_bytes(&bytes);
        self.put_encoded(&h, &bytes)?;
        Ok(h)
    }

    /// Reads and verifies a value. `Ok(None)`: absent. A corrupt object is deleted and reported.
    pub fn get_value(&self, hash: &Digest) -> Result<Option<Value>, CacheError> {
        let p = self.object_path(hash);
        let bytes = match std::fs::read(&p) {
            Ok(b) => b,
            Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(CacheError::Io { path: p, source: e }),
        };
        let actual = hash_bytes(&bytes);
        if &actual != hash {
            let _ = std::fs::remove_file(&p);
            return Err(CacheError::Corrupt {
                path: p,
                reason: format!("content hashes to {}", actual.short()),
            });
        }
        match Value::decode(&bytes) {
            Ok(v) => Ok(Some(v)),
            Err(e) => {
                let _ = std::fs::remove_file(&p);
                Err(CacheError::Corrupt {
                    path: p,
                    reason: e.to_string(),
                })
            }
        }
    }

    /// The entry for a key; an unreadable entry is removed and counts as a miss. A hit marks the
    /// entry used now (its file's modification time), which is the order `gc --max-size` uses.
    pub fn get_action(&self, key: &Digest) -> Option<ActionEntry> {
        let p = self.action_path(key);
        let bytes = std::fs::read(&p).ok()?;
        match serde_json::from_slice(&bytes) {
            Ok(e) => {
                if let Ok(f) = std::fs::File::options().append(true).open(&p) {
                    let _ = f.set_modified(SystemTime::now());
                }
                self.note_used(key);
                Some(e)
            }
            Err(err) => {
                tracing::warn!("removing unreadable cache entry {}: {err}", p.display());
                let _ = std::fs::remove_file(&p);
                None
            }
        }
    }

    /// Records what a node run with action key `key` produced. Written atomically; the last of two
    /// concurrent writers of one key wins, and both entries are equivalent.
    pub fn put_action(&self, key: &Digest, entry: &ActionEntry) -> Result<(), CacheError> {
        let bytes = serde_json::to_vec_pretty(entry).expect("entries serialise");
        self.write_atomic(&self.action_path(key), &bytes)?;
        self.note_used(key);
        Ok(())
    }

    /// Content digest of an input file or folder: [`crate::hash::hash_path`], whose file
    /// digests are memoised in this cache's `digests/` folder (set when the cache is opened).
    pub fn content_digest(&self, path: &Path) -> io::Result<Digest> {
        crate::hash::hash_path(path)
    }

    /// Seconds since the Unix epoch (0 if the clock is before it), the time base of entries.
    pub fn now_unix() -> u64 {
        SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map(|d| d.as_secs())
            .unwrap_or(0)
    }

    fn files(&self, sub: &str) -> Vec<PathBuf> {
        let mut out = Vec::new();
        let base = self.root.join(sub);
        let Ok(dirs) = std::fs::read_dir(&base) else {
            return out;
        };
        for d in dirs.flatten() {
            let p = d.path();
            if p.is_dir() {
                if let Ok(files) = std::fs::read_dir(&p) {
                    out.extend(files.flatten().map(|f| f.path()));
                }
            } else {
                out.push(p);
            }
        }
        out.sort();
        out
    }

    /// Counts entries, objects and their bytes; walks the folder, so it costs O(files).
    pub fn stats(&self) -> CacheStats {
        let objects = self.files("objects");
        CacheStats {
            root: self.root.clone(),
            actions: self.files("actions").len(),
            object_bytes: objects
                .iter()
                .filter_map(|p| p.metadata().ok())
                .map(|m| m.len())
                .sum(),
            objects: objects.len(),
            tmp_files: self.files("tmp").len(),
        }
    }

    /// Re-hashes every object and checks every action's outputs exist. Corrupt objects are
    /// removed (the next run recomputes them); actions pointing at missing objects are listed.
    pub fn verify(&self) -> VerifyReport {
        let mut r = VerifyReport::default();
        for p in self.files("objects") {
            r.checked += 1;
            let name = p
                .file_name()
                .and_then(|n| n.to_str())
                .and_then(Digest::from_hex);
            let ok = match (name, std::fs::read(&p)) {
                (Some(d), Ok(bytes)) => hash_bytes(&bytes) == d,
                _ => false,
            };
            if !ok {
                let _ = std::fs::remove_file(&p);
                r.corrupt.push(p);
            }
        }
        for p in self.files("actions") {
            let entry: Option<ActionEntry> = std::fs::read(&p)
                .ok()
                .and_then(|b| serde_json::from_slice(&b).ok());
            let complete = entry.is_some_and(|e| {
                e.outputs
                    .values()
                    .all(|h| Digest::from_hex(h).is_some_and(|d| self.object_path(&d).exists()))
            });
            if !complete {
                r.dangling_actions.push(p);
            }
        }
        r
    }

    /// Per graph (the label `ras run` gives its cache): the entries its recorded runs used, how
    /// many of them other graphs used too, and the bytes they hold. Sorted by graph name.
    pub fn stats_by_graph(&self) -> Vec<GraphUsage> {
        let mut keys: BTreeMap<String, (usize, BTreeSet<String>)> = BTreeMap::new();
        let refs = self.root.join("refs");
        for dir in std::fs::read_dir(&refs).into_iter().flatten().flatten() {
            for f in std::fs::read_dir(dir.path())
                .into_iter()
                .flatten()
                .flatten()
            {
                let Some(rec) = std::fs::read(f.path())
                    .ok()
                    .and_then(|b| serde_json::from_slice::<RefRecord>(&b).ok())
                else {
                    continue;
                };
                let e = keys.entry(rec.graph).or_default();
                e.0 += 1;
                e.1.extend(rec.keys);
            }
        }
        let mut users: BTreeMap<&str, usize> = BTreeMap::new();
        for (_, ks) in keys.values() {
            for k in ks {
                *users.entry(k.as_str()).or_default() += 1;
            }
        }
        keys.iter()
            .map(|(graph, (runs, ks))| {
                let mut u = GraphUsage {
                    graph: graph.clone(),
                    runs: *runs,
                    ..Default::default()
                };
                let mut objects = BTreeSet::new();
                for k in ks {
                    let Some(entry) = Digest::from_hex(k).and_then(|d| self.read_entry(&d)) else {
                        continue;
                    };
                    u.entries += 1;
                    if users.get(k.as_str()).copied().unwrap_or(0) > 1 {
                        u.shared_entries += 1;
                    }
                    objects.extend(entry.outputs.into_values());
                }
                u.bytes = objects
                    .iter()
                    .filter_map(|h| Digest::from_hex(h))
                    .filter_map(|d| self.object_path(&d).metadata().ok())
                    .map(|m| m.len())
                    .sum();
                u
            })
            .collect()
    }

    /// An entry without marking it used.
    fn read_entry(&self, key: &Digest) -> Option<ActionEntry> {
        std::fs::read(self.action_path(key))
            .ok()
            .and_then(|b| serde_json::from_slice(&b).ok())
    }

    /// Removes leftover temporary files, entries whose objects are gone, entries not used for
    /// `keep_days`, then least-recently-used entries until the referenced objects fit in
    /// `max_bytes`, and finally every object no remaining entry refers to. Meant for a cache
    /// opened with [`Cache::open_exclusive`], so no run can be between writing an object and
    /// writing the entry that names it.
    pub fn gc(&self, opts: &GcOptions) -> GcReport {
        let mut r = GcReport::default();
        for p in self.files("tmp") {
            if std::fs::remove_file(&p).is_ok() {
                r.removed_tmp += 1;
            }
        }
        let now = SystemTime::now();
        let size_of = |h: &str| -> Option<u64> {
            let d = Digest::from_hex(h)?;
            self.object_path(&d).metadata().ok().map(|m| m.len())
        };
        // (last used, path, outputs) of every complete entry.
        let mut kept: Vec<(SystemTime, PathBuf, Vec<String>)> = Vec::new();
        for p in self.files("actions") {
            let entry: Option<ActionEntry> = std::fs::read(&p)
                .ok()
                .and_then(|b| serde_json::from_slice(&b).ok());
            let used = p
                .metadata()
                .and_then(|m| m.modified())
                .unwrap_or(UNIX_EPOCH);
            let keep = entry.as_ref().is_some_and(|e| {
                let fresh = opts.keep_days.is_none_or(|d| {
                    now.duration_since(used)
                        .unwrap_or(Duration::ZERO)
                        .as_secs_f64()
                        <= d * 86_400.0
                });
                fresh && e.outputs.values().all(|h| size_of(h).is_some())
            });
            if keep {
                let outs = entry.expect("kept entries parsed").outputs.into_values();
                kept.push((used, p, outs.collect()));
            } else if std::fs::remove_file(&p).is_ok() {
                r.removed_actions += 1;
            }
        }
        let mut refs: BTreeMap<String, usize> = BTreeMap::new();
        for (_, _, outs) in &kept {
            for h in outs {
                *refs.entry(h.clone()).or_default() += 1;
            }
        }
        let mut live_bytes: u64 = refs.keys().filter_map(|h| size_of(h)).sum();
        if let Some(max) = opts.max_bytes {
            kept.sort_by(|a, b| a.0.cmp(&b.0).then_with(|| a.1.cmp(&b.1)));
            for (_, p, outs) in &kept {
                if live_bytes <= max {
                    break;
                }
                if std::fs::remove_file(p).is_err() {
                    continue;
                }
                r.removed_actions += 1;
                for h in outs {
                    let n = refs.get_mut(h).expect("counted above");
                    *n -= 1;
                    if *n == 0 {
                        refs.remove(h);
                        live_bytes -= size_of(h).unwrap_or(0);
                    }
                }
            }
        }
        for p in self.files("objects") {
            let name = p
                .file_name()
                .and_then(|n| n.to_str())
                .unwrap_or_default()
                .to_string();
            if !refs.contains_key(&name) {
                let len = p.metadata().map(|m| m.len()).unwrap_or(0);
                if std::fs::remove_file(&p).is_ok() {
                    r.removed_objects += 1;
                    r.removed_bytes += len;
                }
            }
        }
        r.kept_bytes = live_bytes;
        r
    }

    /// Removes every entry and object (keeps the lock folder); callers hold the exclusive lease.
    pub fn clear(&self) -> Result<(), CacheError> {
        for sub in ["objects", "actions", "tmp", "refs", "digests"] {
            let p = self.root.join(sub);
            if p.exists() {
                std::fs::remove_dir_all(&p).map_err(io_err(&p))?;
            }
            std::fs::create_dir_all(&p).map_err(io_err(&p))?;
        }
        Ok(())
    }

    /// Paths of all stored objects (tests use this to corrupt one on purpose).
    pub fn object_files(&self) -> Vec<PathBuf> {
        self.files("objects")
    }

    /// Paths of all action entries (tests age or remove them on purpose).
    pub fn action_files(&self) -> Vec<PathBuf> {
        self.files("actions")
    }
}

impl Drop for Cache {
    /// Records which entries this graph's run used (best effort: the record only feeds stats).
    fn drop(&mut self) {
        let Some(label) = &self.label else { return };
        let keys: Vec<String> =
            std::mem::take(&mut *self.used.lock().unwrap_or_else(|e| e.into_inner()))
                .into_iter()
                .collect();
        if keys.is_empty() {
            return;
        }
        let safe: String = label
            .chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || c == '-' || c == '_' || c == '.' {
                    c
                } else {
                    '_'
                }
            })
            .collect();
        let rec = RefRecord {
            graph: label.clone(),
            created_unix: Self::now_unix(),
            keys,
        };
        let bytes = serde_json::to_vec(&rec).expect("records serialise");
        // Named by content: the same run repeated adds no file.
        let dest = self.root.join("refs").join(safe).join(format!(
            "{}.json",
            hash_bytes(&rec.keys.join("\n").into_bytes()).to_hex()
        ));
        if !dest.exists() {
            if let Err(e) = self.write_atomic(&dest, &bytes) {
                tracing::debug!("could not record the cache use of `{label}`: {e}");
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ras_plugin_api::PortType;

    #[test]
    fn values_round_trip_and_corruption_is_detected() {
        let dir = tempfile::tempdir().unwrap();
        let c = Cache::open(dir.path()).unwrap();
        let v = Value::scalar(42.0);
        let h = c.put_value(&v).unwrap();
        assert_eq!(c.get_value(&h).unwrap(), Some(v));
        let p = c.object_files().pop().unwrap();
        let mut bytes = std::fs::read(&p).unwrap();
        let last = bytes.len() - 1;
        bytes[last] ^= 0xff;
        std::fs::write(&p, bytes).unwrap();
        assert!(matches!(c.get_value(&h), Err(CacheError::Corrupt { .. })));
        assert_eq!(
            c.get_value(&h).unwrap(),
            None,
            "corrupt objects are removed"
        );
    }

    #[test]
    fn gc_keeps_referenced_objects_only() {
        let dir = tempfile::tempdir().unwrap();
        let c = Cache::open(dir.path()).unwrap();
        let keep = c.put_value(&Value::scalar(1.0)).unwrap();
        let drop = c.put_value(&Value::scalar(2.0)).unwrap();
        let entry = ActionEntry {
            node_type: "t".into(),
            node_path: "n".into(),
            outputs: [("out".to_string(), keep.to_hex())].into(),
            seconds: 0.0,
            created_unix: Cache::now_unix(),
        };
        c.put_action(&hash_bytes(b"key"), &entry).unwrap();
        let r = c.gc(&GcOptions::default());
        assert_eq!(r.removed_objects, 1);
        assert!(c.get_value(&keep).unwrap().is_some());
        assert!(c.get_value(&drop).unwrap().is_none());
        assert!(c.verify().corrupt.is_empty());
    }

    fn entry_for(h: &Digest) -> ActionEntry {
        ActionEntry {
            node_type: "t".into(),
            node_path: "n".into(),
            outputs: [("out".to_string(), h.to_hex())].into(),
            seconds: 0.0,
            created_unix: Cache::now_unix(),
        }
    }

    #[test]
    fn many_writers_of_the_same_entry_all_succeed_and_leave_one_complete_entry() {
        let dir = tempfile::tempdir().unwrap();
        let key = hash_bytes(b"same node");
        std::thread::scope(|s| {
            for i in 0..8 {
                let d = dir.path();
                s.spawn(move || {
                    // Each writer is its own process in real life: its own Cache, own lease.
                    let c = Cache::open(d).unwrap();
                    let v = Value::scalar(7.0);
                    let h = c.put_value(&v).unwrap();
                    let mut e = entry_for(&h);
                    e.seconds = i as f64;
                    c.put_action(&key, &e).unwrap();
                });
            }
        });
        let c = Cache::open(dir.path()).unwrap();
        let e = c.get_action(&key).expect("one entry won");
        assert!((0.0..8.0).contains(&e.seconds));
        let h = Digest::from_hex(&e.outputs["out"]).unwrap();
        assert_eq!(c.get_value(&h).unwrap(), Some(Value::scalar(7.0)));
        assert_eq!(c.stats().tmp_files, 0);
        assert_eq!(c.stats().objects, 1);
    }

    #[test]
    fn a_failed_write_leaves_no_temporary_file() {
        let dir = tempfile::tempdir().unwrap();
        let c = Cache::open(dir.path()).unwrap();
        // The object's fan-out folder is a file: the rename cannot happen after the data is
        // written and synced.
        let v = Value::scalar(3.0);
        let h = hash_bytes(&v.encode());
        let fan = c.root().join("objects").join(&h.to_hex()[..2]);
        std::fs::write(&fan, b"in the way").unwrap();
        assert!(c.put_value(&v).is_err());
        assert_eq!(c.stats().tmp_files, 0, "the temporary file was removed");
    }

    #[test]
    fn gc_max_size_evicts_least_recently_used_entries_and_keep_days_old_ones() {
        let dir = tempfile::tempdir().unwrap();
        let c = Cache::open(dir.path()).unwrap();
        let mut keys = Vec::new();
        for i in 0..4u8 {
            let v = Value::json(
                PortType::Json,
                serde_json::json!({ "i": i, "pad": "x".repeat(1000) }),
            );
            let h = c.put_value(&v).unwrap();
            let k = hash_bytes(&[i]);
            c.put_action(&k, &entry_for(&h)).unwrap();
            keys.push((k, h));
        }
        // Entry i was last used i days ago... except entry 3, which a hit just refreshed.
        for (i, (k, _)) in keys.iter().enumerate() {
            let t = SystemTime::now() - Duration::from_secs(86_400 * i as u64 + 60);
            std::fs::File::options()
                .append(true)
                .open(c.action_path(k))
                .unwrap()
                .set_modified(t)
                .unwrap();
        }
        assert!(c.get_action(&keys[3].0).is_some());
        let one = c.object_path(&keys[0].1).metadata().unwrap().len();
        drop(c);
        let c = Cache::open_exclusive(dir.path(), Duration::ZERO).unwrap();
        // Room for two objects: the two least recently used entries (2 and 1 days) go.
        let r = c.gc(&GcOptions {
            keep_days: None,
            max_bytes: Some(2 * one),
        });
        assert_eq!(r.removed_actions, 2, "{r:?}");
        assert_eq!(r.kept_bytes, 2 * one);
        for (i, (k, h)) in keys.iter().enumerate() {
            let alive = i == 0 || i == 3;
            assert_eq!(c.read_entry(k).is_some(), alive, "entry {i}");
            assert_eq!(c.get_value(h).unwrap().is_some(), alive, "object {i}");
        }
        // keep_days 0.5: entry 0 (used a minute ago) stays, nothing else was left to remove.
        let r = c.gc(&GcOptions {
            keep_days: Some(0.5),
            max_bytes: None,
        });
        assert_eq!(r.removed_actions, 0);
    }

    #[test]
    fn gc_is_refused_while_a_run_has_the_cache_open() {
        let dir = tempfile::tempdir().unwrap();
        let run = Cache::open(dir.path()).unwrap();
        let err = Cache::open_exclusive(dir.path(), Duration::ZERO)
            .err()
            .expect("refused");
        assert!(matches!(err, CacheError::InUse { .. }), "{err}");
        assert!(err.to_string().contains("in use by 1 run"), "{err}");
        drop(run);
        assert!(Cache::open_exclusive(dir.path(), Duration::ZERO).is_ok());
    }

    #[test]
    fn stats_by_graph_counts_what_graphs_share() {
        let dir = tempfile::tempdir().unwrap();
        let shared = hash_bytes(b"shared");
        for (graph, own) in [("full", b"a"), ("ablation", b"b")] {
            let c = Cache::open(dir.path()).unwrap().with_label(graph);
            let h = c.put_value(&Value::scalar(1.0)).unwrap();
            if c.get_action(&shared).is_none() {
                c.put_action(&shared, &entry_for(&h)).unwrap();
            }
            let h2 = c.put_value(&Value::text(graph.to_string())).unwrap();
            c.put_action(&hash_bytes(own), &entry_for(&h2)).unwrap();
        }
        let c = Cache::open(dir.path()).unwrap();
        let by = c.stats_by_graph();
        assert_eq!(by.len(), 2);
        for u in &by {
            assert_eq!((u.runs, u.entries, u.shared_entries), (1, 2, 1), "{u:?}");
            assert!(u.bytes > 0);
        }
    }

    #[test]
    fn content_digest_ignores_location_and_memo_follows_edits() {
        let dir = tempfile::tempdir().unwrap();
        let c = Cache::open(&dir.path().join("cache")).unwrap();
        let (a, b) = (dir.path().join("a"), dir.path().join("b"));
        for d in [&a, &b] {
            std::fs::create_dir_all(d.join("gt")).unwrap();
            std::fs::write(d.join("gt/scene.json"), b"{}").unwrap();
            std::fs::write(d.join("video.mp4"), b"frames").unwrap();
        }
        let da = c.content_digest(&a).unwrap();
        assert_eq!(da, c.content_digest(&b).unwrap());
        assert_eq!(da, c.content_digest(&a).unwrap(), "memoised");
        std::fs::write(a.join("gt/scene.json"), b"{\"changed\": 1}").unwrap();
        assert_ne!(da, c.content_digest(&a).unwrap());
    }
}
