//! Content digests.
//!
//! Everything the cache keys on is a [`Digest`]: values (hash of their wire encoding), files and
//! folders (hash of their bytes and relative names), and keys themselves.

use std::collections::HashMap;
use std::fmt;
use std::io;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, OnceLock};

use ras_plugin_api::Value;

/// A 256-bit BLAKE3 digest. BLAKE3 hashes several GB/s on one core, so hashing video-sized
/// tensors never dominates a node run.
#[derive(Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Digest(pub [u8; 32]);

impl Digest {
    /// Lowercase hex, 64 characters: the name of cache objects and actions.
    pub fn to_hex(&self) -> String {
        let mut s = String::with_capacity(64);
        for b in self.0 {
            s.push_str(&format!("{b:02x}"));
        }
        s
    }

    /// The inverse of [`Digest::to_hex`]; `None` unless exactly 64 hex digits.
    pub fn from_hex(s: &str) -> Option<Digest> {
        if s.len() != 64 {
            return None;
        }
        let mut out = [0u8; 32];
        for (i, o) in out.iter_mut().enumerate() {
            *o = u8::from_str_radix(s.get(2 * i..2 * i + 2)?, 16).ok()?;
        }
        Some(Digest(out))
    }

    /// The first 12 hex digits, for messages (`ras graph check` prints graph hashes this way).
    pub fn short(&self) -> String {
        self.to_hex()[..12].to_string()
    }
}

impl fmt::Debug for Digest {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Digest({})", self.short())
    }
}

impl fmt::Display for Digest {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.to_hex())
    }
}

/// Hash of a value's wire encoding, streamed (no copy of the blobs).
pub fn hash_value(v: &Value) -> Digest {
    let mut h = blake3::Hasher::new();
    v.encode_to(&mut h).expect("hashing cannot fail");
    Digest(*h.finalize().as_bytes())
}

/// BLAKE3 of `b`, the hash of every cache object.
pub fn hash_bytes(b: &[u8]) -> Digest {
    Digest(*blake3::hash(b).as_bytes())
}

/// Digest of a file's bytes, or of a folder's manifest: every file's relative name, size and
/// digest, sorted by name. Moving a model or scene folder keeps its digest; editing any file in
/// it changes it.
///
/// File digests are memoised by (path, size, mtime, inode, device), in memory and, once
/// [`set_digest_memo_dir`] names a folder, on disk, so a 2 GB video is not re-read on every
/// run. This is the trade-off Bazel and ccache make: a file rewritten in place with the same
/// size inside the same mtime tick would keep its old digest. Files modified in the last
/// [`RACY_SECONDS`] are therefore never memoised (git's "racy" rule).
pub fn hash_path(path: &Path) -> io::Result<Digest> {
    if path.is_dir() {
        let mut files = Vec::new();
        collect_files(path, path, &mut files)?;
        files.sort();
        let mut h = blake3::Hasher::new();
        h.update(b"ras-folder-manifest/1\0");
        for rel in files {
            let p = path.join(&rel);
            let size = std::fs::metadata(&p)?.len();
            h.update(rel.as_bytes());
            h.update(&[0]);
            h.update(&size.to_le_bytes());
            h.update(&file_digest(&p)?.0);
        }
        Ok(Digest(*h.finalize().as_bytes()))
    } else {
        file_digest(path)
    }
}

/// A file modified this recently is hashed every time (see [`hash_path`]).
pub const RACY_SECONDS: u64 = 2;

/// Keeps file digests across runs in `dir` (one small file per path; written atomically, so
/// many processes may share it). `None` keeps them in memory only.
pub fn set_digest_memo_dir(dir: Option<PathBuf>) {
    *memo().dir.lock().expect("memo lock") = dir;
}

#[derive(Clone, PartialEq, Eq, Hash)]
struct Stamp {
    path: PathBuf,
    size: u64,
    mtime_ns: i128,
    inode: u64,
    device: u64,
}

impl Stamp {
    fn of(path: &Path) -> io::Result<(Stamp, bool)> {
        let meta = std::fs::metadata(path)?;
        let mtime = meta.modified()?;
        let mtime_ns = match mtime.duration_since(std::time::UNIX_EPOCH) {
            Ok(d) => d.as_nanos() as i128,
            Err(e) => -(e.duration().as_nanos() as i128),
        };
        let racy = std::time::SystemTime::now()
            .duration_since(mtime)
            .map(|age| age.as_secs() < RACY_SECONDS)
            .unwrap_or(true);
        #[cfg(unix)]
        let (inode, device) = {
            use std::os::unix::fs::MetadataExt;
            (meta.ino(), meta.dev())
        };
        #[cfg(not(unix))]
        let (inode, device) = (0, 0);
        let path = std::fs::canonicalize(path)?;
        Ok((
            Stamp {
                path,
                size: meta.len(),
                mtime_ns,
                inode,
                device,
            },
            racy,
        ))
    }

    fn line(&self) -> String {
        format!(
            "{} {} {} {}",
            self.size, self.mtime_ns, self.inode, self.device
        )
    }
}

struct Memo {
    dir: Mutex<Option<PathBuf>>,
    mem: Mutex<HashMap<Stamp, Digest>>,
}

fn memo() -> &'static Memo {
    static MEMO: OnceLock<Memo> = OnceLock::new();
    MEMO.get_or_init(|| Memo {
        dir: Mutex::new(None),
        mem: Mutex::new(HashMap::new()),
    })
}

fn file_digest(path: &Path) -> io::Result<Digest> {
    let (stamp, racy) = Stamp::of(path)?;
    let m = memo();
    if !racy {
        if let Some(d) = m.mem.lock().expect("memo lock").get(&stamp) {
            return Ok(*d);
        }
    }
    let disk = m
        .dir
        .lock()
        .expect("memo lock")
        .clone()
        .map(|dir| dir.join(hash_bytes(stamp.path.to_string_lossy().as_bytes()).to_hex()));
    if let (Some(f), false) = (&disk, racy) {
        // `<stamp> <digest>`: a stale or foreign line is simply a miss.
        if let Ok(text) = std::fs::read_to_string(f) {
            if let Some((line, hex)) = text.trim_end().rsplit_once(' ') {
                if line == stamp.line() {
                    if let Some(d) = Digest::from_hex(hex) {
                        m.mem.lock().expect("memo lock").insert(stamp, d);
                        return Ok(d);
                    }
                }
            }
        }
    }
    let mut h = blake3::Hasher::new();
    let mut f = std::fs::File::open(path)?;
    io::copy(&mut f, &mut h)?;
    let d = Digest(*h.finalize().as_bytes());
    if !racy {
        if let Some(f) = disk {
            // Best effort: a memo that cannot be written only costs a re-hash next time.
            let _ = write_memo(&f, &format!("{} {}\n", stamp.line(), d.to_hex()));
        }
        m.mem.lock().expect("memo lock").insert(stamp, d);
    }
    Ok(d)
}

fn write_memo(dest: &Path, text: &str) -> io::Result<()> {
    let dir = dest.parent().expect("memo files live in the memo folder");
    std::fs::create_dir_all(dir)?;
    let tmp = dir.join(format!(
        ".{}.{}.tmp",
        dest.file_name().and_then(|n| n.to_str()).unwrap_or("memo"),
        std::process::id()
    ));
    let r = std::fs::write(&tmp, text).and_then(|_| std::fs::rename(&tmp, dest));
    if r.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    r
}

fn collect_files(root: &Path, dir: &Path, out: &mut Vec<String>) -> io::Result<()> {
    for entry in std::fs::read_dir(dir)? {
        let entry = entry?;
        let p = entry.path();
        if p.is_dir() {
            collect_files(root, &p, out)?;
        } else {
            let rel = p
                .strip_prefix(root)
                .unwrap_or(&p)
                .to_string_lossy()
                .replace('\\', "/");
            out.push(rel);
        }
    }
    Ok(())
}

/// Incremental builder for cache keys: every field is length-prefixed so that no two different
/// field sequences can produce the same byte stream.
pub struct KeyBuilder(blake3::Hasher);

impl Default for KeyBuilder {
    fn default() -> Self {
        Self::new()
    }
}

impl KeyBuilder {
    /// An empty key; add fields in a fixed order, since the order is part of the key.
    pub fn new() -> Self {
        KeyBuilder(blake3::Hasher::new())
    }

    /// Adds one named field; name and bytes are both length-prefixed.
    pub fn field(&mut self, name: &str, bytes: &[u8]) -> &mut Self {
        self.0.update(&(name.len() as u64).to_le_bytes());
        self.0.update(name.as_bytes());
        self.0.update(&(bytes.len() as u64).to_le_bytes());
        self.0.update(bytes);
        self
    }

    /// The key so far (the builder can keep growing afterwards).
    pub fn finish(&self) -> Digest {
        Digest(*self.0.finalize().as_bytes())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hex_round_trip() {
        let d = hash_bytes(b"abc");
        assert_eq!(Digest::from_hex(&d.to_hex()), Some(d));
        assert_eq!(Digest::from_hex("zz"), None);
    }

    #[test]
    fn value_hash_is_hash_of_encoding() {
        let v = Value::scalar(3.5);
        assert_eq!(hash_value(&v), hash_bytes(&v.encode()));
    }

    #[test]
    fn key_fields_are_unambiguous() {
        let a = KeyBuilder::new().field("a", b"bc").finish();
        let b = KeyBuilder::new().field("ab", b"c").finish();
        assert_ne!(a, b);
    }

    #[test]
    fn folder_digest_tracks_content_not_location() {
        let t1 = tempfile::tempdir().unwrap();
        let t2 = tempfile::tempdir().unwrap();
        for t in [&t1, &t2] {
            std::fs::create_dir_all(t.path().join("sub")).unwrap();
            std::fs::write(t.path().join("sub/x.bin"), b"123").unwrap();
            std::fs::write(t.path().join("y.txt"), b"hello").unwrap();
        }
        assert_eq!(hash_path(t1.path()).unwrap(), hash_path(t2.path()).unwrap());
        std::fs::write(t2.path().join("y.txt"), b"hellO").unwrap();
        assert_ne!(hash_path(t1.path()).unwrap(), hash_path(t2.path()).unwrap());
    }

    #[test]
    fn memoised_digests_follow_edits() {
        let t = tempfile::tempdir().unwrap();
        let f = t.path().join("video.bin");
        std::fs::write(&f, b"frame one").unwrap();
        let first = hash_path(&f).unwrap();
        assert_eq!(first, hash_bytes(b"frame one"));
        // Same size, new bytes: a fresh file is racy, so it is re-hashed, never served stale.
        std::fs::write(&f, b"frame two").unwrap();
        assert_eq!(hash_path(&f).unwrap(), hash_bytes(b"frame two"));
        // An old file is memoised on disk, keyed by its stamp; a changed stamp is a miss.
        let memo_dir = t.path().join("memo");
        set_digest_memo_dir(Some(memo_dir.clone()));
        let old = std::time::SystemTime::now() - std::time::Duration::from_secs(60);
        std::fs::File::options()
            .write(true)
            .open(&f)
            .unwrap()
            .set_modified(old)
            .unwrap();
        assert_eq!(hash_path(&f).unwrap(), hash_bytes(b"frame two"));
        // (Other tests of this binary open caches, which point the memo elsewhere meanwhile, so
        // the memo file itself is not asserted here; its stamp check is below.)
        std::fs::write(&f, b"frame 3!!").unwrap();
        assert_eq!(hash_path(&f).unwrap(), hash_bytes(b"frame 3!!"));
        set_digest_memo_dir(None);
    }
}
