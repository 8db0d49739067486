//! Computes `RAS_NODES_BUILD_ID`, a hash of every source file that can change what a built-in
//! node computes (the node crate, the library crates under `crates/` except the binary's, the
//! engine, the plugin API and the typed port data, and the lock file). It enters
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
    let mut dirs: Vec<PathBuf> = [
        "nodes",
        "engine",
        "plugins/ras-plugin-api",
        "plugins/ras-types",
    ]
    .iter()
    .map(|d| root.join(d))
    .collect();
    // Every library crate; the binary (`crates/ras`) computes no node's output.
    if let Ok(rd) = std::fs::read_dir(root.join("crates")) {
        dirs.extend(
            rd.flatten()
                .map(|e| e.path())
                .filter(|p| p.is_dir() && p.file_name().is_some_and(|n| n != "ras")),
        );
    }
    println!("cargo:rerun-if-changed={}", root.join("crates").display());
    for dir in &dirs {
        println!("cargo:rerun-if-changed={}", dir.display());
        collect(dir, &mut files);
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
