//! The content-addressed cache.
//!
//! Layout under the cache folder:
//!
//! ```text
//! v1/objects/ab/abcdef…   value wire bytes, named by the BLAKE3 hash of those bytes
//! v1/actions/12/123456…   JSON: which output hashes a node run with this key produced
//! v1/tmp/                 files being written (renamed into place when complete)
//! ```
//!
//! Two-level addressing is what gives early cutoff: an action key hashes the *content hashes* of
//! a node's inputs, so a node whose upstream recomputed but produced identical bytes still hits.
//!
//! Every file is written under `tmp/` and renamed into place, so a killed process leaves either
//! the old state or the new one, never half an entry. Objects are verified by re-hashing on
//! read; a corrupt object is reported, removed and recomputed by the caller.

use std::collections::{BTreeMap, BTreeSet};
use std::io;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{SystemTime, UNIX_EPOCH};

use ras_plugin_api::Value;
use serde::{Deserialize, Serialize};

use crate::hash::{hash_bytes, Digest};
use crate::CACHE_SCHEMA_VERSION;

#[derive(Debug, thiserror::Error)]
pub enum CacheError {
    #[error("cache {path}: {source}")]
    Io { path: PathBuf, source: io::Error },
    #[error("corrupt cache object {path}: {reason}")]
    Corrupt { path: PathBuf, reason: String },
}

/// What one node run produced, recorded under its cache key.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ActionEntry {
    pub node_type: String,
    /// Informational only (the key does not depend on where the node sits in a graph).
    pub node_path: String,
    pub outputs: BTreeMap<String, String>,
    /// How long the computation took, so a hit can report the time it saved.
    pub seconds: f64,
    pub created_unix: u64,
}

#[derive(Debug, Default, Clone, Serialize)]
pub struct CacheStats {
    pub root: PathBuf,
    pub actions: usize,
    pub objects: usize,
    pub object_bytes: u64,
    pub tmp_files: usize,
}

#[derive(Debug, Default, Clone, Serialize)]
pub struct VerifyReport {
    pub checked: usize,
    pub corrupt: Vec<PathBuf>,
    pub dangling_actions: Vec<PathBuf>,
}

#[derive(Debug, Default, Clone, Serialize)]
pub struct GcReport {
    pub removed_objects: usize,
    pub removed_bytes: u64,
    pub removed_actions: usize,
    pub removed_tmp: usize,
}

pub struct Cache {
    root: PathBuf,
    counter: AtomicU64,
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

    pub fn open(dir: &Path) -> Result<Cache, CacheError> {
        let root = dir.join(format!("v{CACHE_SCHEMA_VERSION}"));
        for sub in ["objects", "actions", "tmp"] {
            let p = root.join(sub);
            std::fs::create_dir_all(&p).map_err(io_err(&p))?;
        }
        Ok(Cache {
            root,
            counter: AtomicU64::new(0),
        })
    }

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

    /// Writes `bytes` to `dest` atomically (temporary name in the same filesystem, then rename).
    fn write_atomic(&self, dest: &Path, bytes: &[u8]) -> Result<(), CacheError> {
        let n = self.counter.fetch_add(1, Ordering::Relaxed);
        let tmp = self.root.join("tmp").join(
            format!(
                "{}-{n}-{:?}.tmp",
                std::process::id(),
                std::thread::current().id()
            )
            .replace(['(', ')'], ""),
        );
        std::fs::write(&tmp, bytes).map_err(io_err(&tmp))?;
        if let Some(parent) = dest.parent() {
            std::fs::create_dir_all(parent).map_err(io_err(parent))?;
        }
        std::fs::rename(&tmp, dest).map_err(io_err(dest))
    }

    /// Stores already-encoded value bytes under their known hash (skipped if present).
    pub fn put_encoded(&self, hash: &Digest, bytes: &[u8]) -> Result<(), CacheError> {
        let p = self.object_path(hash);
        if p.exists() {
            return Ok(());
        }
        self.write_atomic(&p, bytes)
    }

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

    /// The entry for a key; an unreadable entry is removed and counts as a miss.
    pub fn get_action(&self, key: &Digest) -> Option<ActionEntry> {
        let p = self.action_path(key);
        let bytes = std::fs::read(&p).ok()?;
        match serde_json::from_slice(&bytes) {
            Ok(e) => Some(e),
            Err(err) => {
                tracing::warn!("removing unreadable cache entry {}: {err}", p.display());
                let _ = std::fs::remove_file(&p);
                None
            }
        }
    }

    pub fn put_action(&self, key: &Digest, entry: &ActionEntry) -> Result<(), CacheError> {
        let bytes = serde_json::to_vec_pretty(entry).expect("entries serialise");
        self.write_atomic(&self.action_path(key), &bytes)
    }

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

    /// Removes leftover temporary files, actions whose objects are gone, actions older than
    /// `max_age_days` (if given), and objects no remaining action refers to.
    pub fn gc(&self, max_age_days: Option<u64>) -> GcReport {
        let mut r = GcReport::default();
        for p in self.files("tmp") {
            if std::fs::remove_file(&p).is_ok() {
                r.removed_tmp += 1;
            }
        }
        let now = Self::now_unix();
        let mut live: BTreeSet<String> = BTreeSet::new();
        for p in self.files("actions") {
            let entry: Option<ActionEntry> = std::fs::read(&p)
                .ok()
                .and_then(|b| serde_json::from_slice(&b).ok());
            let keep = entry.as_ref().is_some_and(|e| {
                let fresh =
                    max_age_days.is_none_or(|d| now.saturating_sub(e.created_unix) <= d * 86_400);
                let complete = e
                    .outputs
                    .values()
                    .all(|h| Digest::from_hex(h).is_some_and(|d| self.object_path(&d).exists()));
                fresh && complete
            });
            if keep {
                live.extend(entry.expect("kept entries parsed").outputs.into_values());
            } else if std::fs::remove_file(&p).is_ok() {
                r.removed_actions += 1;
            }
        }
        for p in self.files("objects") {
            let name = p
                .file_name()
                .and_then(|n| n.to_str())
                .unwrap_or_default()
                .to_string();
            if !live.contains(&name) {
                let len = p.metadata().map(|m| m.len()).unwrap_or(0);
                if std::fs::remove_file(&p).is_ok() {
                    r.removed_objects += 1;
                    r.removed_bytes += len;
                }
            }
        }
        r
    }

    pub fn clear(&self) -> Result<(), CacheError> {
        for sub in ["objects", "actions", "tmp"] {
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

    pub fn action_files(&self) -> Vec<PathBuf> {
        self.files("actions")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
        let r = c.gc(None);
        assert_eq!(r.removed_objects, 1);
        assert!(c.get_value(&keep).unwrap().is_some());
        assert!(c.get_value(&drop).unwrap().is_none());
        assert!(c.verify().corrupt.is_empty());
    }
}
