//! Helpers shared by the end-to-end tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The `ras` binary under test, with plugin and log settings of the caller's environment removed.
pub fn ras() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_ras"));
    c.env_remove("RAS_PLUGIN_PATH").env_remove("RUST_LOG");
    c
}

/// The repository root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Asserts a command succeeded, showing its output if not.
pub fn ok(out: Output) -> Output {
    assert!(
        out.status.success(),
        "ras failed: {}\nstdout:\n{}\nstderr:\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// `ras synth` of one scene of the small preset, with `frames` frames of 320x240 and no video
/// file: fewer, smaller frames than the preset's own, to keep a test quick.
pub fn synth_small(scene: &Path, seed: u32, frames: u32) {
    ok(ras()
        .args(["synth", "--seed", &seed.to_string()])
        .args(["--frames", &frames.to_string()])
        .args(["--width", "320", "--height", "240", "--no-video", "--out"])
        .arg(scene)
        .output()
        .unwrap());
}

/// `ras run GRAPH` (relative to the repository root) on a synthesised scene, quiet, under
/// `configs/synthetic.yaml`, with `extra` arguments appended; returns the run's `run.json`.
pub fn run_graph(
    graph: &str,
    scene: &Path,
    cache: &Path,
    out: &Path,
    extra: &[&std::ffi::OsStr],
) -> serde_json::Value {
    ok(ras()
        .arg("run")
        .arg(root().join(graph))
        .args(extra)
        .arg("--input")
        .arg(format!("video={}", scene.display()))
        .arg("--config")
        .arg(root().join("configs/synthetic.yaml"))
        .arg("--cache-dir")
        .arg(cache)
        .arg("-o")
        .arg(out)
        .arg("-q")
        .output()
        .unwrap());
    serde_json::from_slice(&std::fs::read(out.join("run.json")).unwrap()).unwrap()
}

/// Writes the project's tiny ONNX fixtures (scripts/make_onnx_fixtures.py) into `dir`.
pub fn onnx_fixtures(dir: &Path) {
    let gen = Command::new("python3")
        .arg(root().join("scripts/make_onnx_fixtures.py"))
        .arg(dir)
        .output()
        .expect("python3 is needed");
    assert!(
        gen.status.success(),
        "{}",
        String::from_utf8_lossy(&gen.stderr)
    );
}

/// `scripts/sam3d_service.py --fake` on a free port; stopped when dropped (also on panic).
pub struct FakeSam3d {
    child: std::process::Child,
    pub port: String,
}

impl FakeSam3d {
    pub fn start() -> FakeSam3d {
        use std::io::{BufRead, BufReader};
        let mut child = Command::new("python3")
            .arg(root().join("scripts/sam3d_service.py"))
            .args(["--fake", "--port", "0"])
            .stdout(std::process::Stdio::piped())
            .spawn()
            .expect("python3 is needed");
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap())
            .read_line(&mut line)
            .unwrap();
        let port = line.trim().trim_start_matches("listening on ").to_string();
        FakeSam3d { child, port }
    }
}

impl Drop for FakeSam3d {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
