//! Content digests.
//!
//! Everything the cache keys on is a [`Digest`]: values (hash of their wire encoding), files and
//! folders (hash of their bytes and relative names), and keys themselves.

use std::fmt;
use std::io;
use std::path::Path;

use ras_plugin_api::Value;

/// A 256-bit BLAKE3 digest. BLAKE3 hashes several GB/s on one core, so hashing video-sized
/// tensors never dominates a node run.
#[derive(Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Digest(pub [u8; 32]);

impl Digest {
    pub fn to_hex(&self) -> String {
        let mut s = String::with_capacity(64);
        for b in self.0 {
            s.push_str(&format!("{b:02x}"));
        }
        s
    }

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

pub fn hash_bytes(b: &[u8]) -> Digest {
    Digest(*blake3::hash(b).as_bytes())
}

/// Digest of a file's bytes, or of a folder's files (relative names and bytes, sorted by name),
/// so that moving a model folder keeps its digest and editing any file in it changes it.
pub fn hash_path(path: &Path) -> io::Result<Digest> {
    let mut h = blake3::Hasher::new();
    if path.is_dir() {
        let mut files = Vec::new();
        collect_files(path, path, &mut files)?;
        files.sort();
        for rel in files {
            h.update(rel.as_bytes());
            h.update(&[0]);
            let mut f = std::fs::File::open(path.join(&rel))?;
            let n = io::copy(&mut f, &mut h)?;
            h.update(&n.to_le_bytes());
        }
    } else {
        let mut f = std::fs::File::open(path)?;
        io::copy(&mut f, &mut h)?;
    }
    Ok(Digest(*h.finalize().as_bytes()))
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
    pub fn new() -> Self {
        KeyBuilder(blake3::Hasher::new())
    }

    pub fn field(&mut self, name: &str, bytes: &[u8]) -> &mut Self {
        self.0.update(&(name.len() as u64).to_le_bytes());
        self.0.update(name.as_bytes());
        self.0.update(&(bytes.len() as u64).to_le_bytes());
        self.0.update(bytes);
        self
    }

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
}
