//! Computes `RAS_NODES_BUILD_ID`, a hash of every source file that can change what a built-in
//! node computes (the node crates, the engine, the plugin API, and the lock file). It enters
//! every built-in node's cache key, so a changed implementation never returns stale results,
//! while rebuilding unchanged code keeps the cache warm.

use std::path::{Path, PathBuf};

fn collect(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return;
    };
    for e in rd.flatten() {
        let p = e.path();
        let name = p
            .file_name()
            .and_then(|n| n.to_str())
            .unwrap_or_default()
            .to_string();
        if p.is_dir() {
            if name != "target" && !name.starts_with('.') && name != "tests" && name != "benches" {
                collect(&p, out);
            }
        } else if name.ends_with(".rs") || name.ends_with(".wgsl") || name == "Cargo.toml" {
            out.push(p);
        }
    }
}

fn main() {
    let manifest = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets it"));
    let root = manifest.join("../..");
    let mut files = Vec::new();
    for d in ["nodes", "engine", "plugins/api"] {
        let dir = root.join(d);
        println!("cargo:rerun-if-changed={}", dir.display());
        collect(&dir, &mut files);
    }
    let lock = root.join("Cargo.lock");
    println!("cargo:rerun-if-changed={}", lock.display());
    files.push(lock);
    files.sort();
    let mut h = blake3::Hasher::new();
    for f in &files {
        let rel = f.strip_prefix(&root).unwrap_or(f);
        h.update(rel.to_string_lossy().as_bytes());
        if let Ok(bytes) = std::fs::read(f) {
            h.update(&(bytes.len() as u64).to_le_bytes());
            h.update(&bytes);
        }
    }
    println!(
        "cargo:rustc-env=RAS_NODES_BUILD_ID={}",
        &h.finalize().to_hex()[..32]
    );
}
