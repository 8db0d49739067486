//! The promises of ARCHITECTURE.md's RELIABILITY section, end to end through the binary: cache
//! keys hold content, never paths; outputs are written as a unit; inputs are never
//! overwritten; failures are clean and say what went wrong once.

mod common;

use common::{ok, ras, root};

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value as Json;

fn run_json(out_dir: &Path) -> Json {
    serde_json::from_slice(&std::fs::read(out_dir.join("run.json")).unwrap()).unwrap()
}

fn statuses(run: &Json) -> Vec<String> {
    run["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| n["status"].as_str().unwrap().to_string())
        .collect()
}

fn failed(out: &Output) -> String {
    assert!(!out.status.success(), "expected a failure");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// A folder of real video frames (PNG), made by `ras synth` and kept without its ground truth,
/// so that it is a plain frame folder as a user would give.
fn frame_folder(dir: &Path) -> PathBuf {
    frame_folder_sized(dir, 64, 48)
}

fn frame_folder_sized(dir: &Path, width: u32, height: u32) -> PathBuf {
    let scene = dir.join("synth");
    ok(ras()
        .args([
            "synth",
            "--seed",
            "5",
            "--frames",
            "3",
            "--no-video",
            "--out",
        ])
        .arg(&scene)
        .args([
            "--width",
            &width.to_string(),
            "--height",
            &height.to_string(),
        ])
        .output()
        .unwrap());
    let frames = dir.join("frames");
    std::fs::rename(scene.join("frames"), &frames).unwrap();
    frames
}

fn write_graph(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

const LOAD: &str = "version: 1\ninputs: { video: Path }\nnodes:\n  frames: { type: io.load_frames, inputs: { source: $video } }\n  n: { type: debug.constant, params: { value: 3 } }\noutputs: { frames: frames.frames, n: n.out }\n";

#[test]
fn the_same_input_at_another_path_is_all_cached() {
    let t = tempfile::tempdir().unwrap();
    let frames = frame_folder(t.path());
    let graph = write_graph(t.path(), "load.yaml", LOAD);
    let cache = t.path().join("cache");
    let run = |input: &Path, out: &Path| {
        ok(ras()
            .arg("run")
            .arg(&graph)
            .arg("-i")
            .arg(format!("video={}", input.display()))
            .arg("-o")
            .arg(out)
            .arg("--cache-dir")
            .arg(&cache)
            .output()
            .unwrap());
        run_json(out)
    };
    let first = run(&frames, &t.path().join("out-a"));
    assert!(statuses(&first).iter().all(|s| s == "computed"), "{first}");
    // The same frames copied elsewhere, into another output folder: nothing recomputes.
    let moved = t.path().join("mounted/elsewhere/frames");
    std::fs::create_dir_all(&moved).unwrap();
    for e in std::fs::read_dir(&frames).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), moved.join(e.file_name())).unwrap();
    }
    let second = run(&moved, &t.path().join("out-b"));
    assert!(statuses(&second).iter().all(|s| s == "cached"), "{second}");
    // Editing a frame in place is a change.
    let first_png = std::fs::read_dir(&moved)
        .unwrap()
        .map(|e| e.unwrap().path())
        .min()
        .unwrap();
    let other = std::fs::read_dir(&moved)
        .unwrap()
        .map(|e| e.unwrap().path())
        .max()
        .unwrap();
    std::fs::copy(&other, &first_png).unwrap();
    let third = run(&moved, &t.path().join("out-b"));
    let frames_status = third["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|n| n["id"] == "frames")
        .unwrap()["status"]
        .clone();
    assert_eq!(frames_status, "computed", "{third}");
}

#[test]
fn a_second_run_into_the_same_output_leaves_no_stale_files() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("out");
    let two = write_graph(
        t.path(),
        "two.yaml",
        "version: 1\nnodes:\n  a: { type: debug.constant, params: { value: 1 } }\n  b: { type: debug.constant, params: { value: 2 } }\noutputs: { a: a.out, b: b.out }\n",
    );
    let one = write_graph(
        t.path(),
        "one.yaml",
        "version: 1\nnodes:\n  a: { type: debug.constant, params: { value: 5 } }\noutputs: { a: a.out }\n",
    );
    for g in [&two, &one] {
        ok(ras()
            .arg("run")
            .arg(g)
            .arg("-o")
            .arg(&out)
            .arg("--no-cache")
            .output()
            .unwrap());
    }
    assert!(
        !out.join("b.json").exists(),
        "b.json of the first run is stale"
    );
    assert_eq!(
        std::fs::read_to_string(out.join("a.json")).unwrap().trim(),
        "5.0"
    );
    // Nothing but the output itself is left beside it.
    let names: Vec<String> = std::fs::read_dir(t.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.'))
        .collect();
    assert!(names.is_empty(), "leftovers: {names:?}");
}

#[test]
fn a_run_killed_at_any_point_leaves_the_previous_output_whole() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("out");
    let graph = root().join("graphs/examples/fanout.yaml");
    ok(ras()
        .arg("run")
        .arg(&graph)
        .arg("-o")
        .arg(&out)
        .arg("--no-cache")
        .output()
        .unwrap());
    let snapshot = |dir: &Path| -> Vec<(PathBuf, Vec<u8>)> {
        let mut v: Vec<_> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.file_name().unwrap() != "run.json")
            .map(|p| (p.clone(), std::fs::read(&p).unwrap()))
            .collect();
        v.sort();
        v
    };
    let before = snapshot(&out);
    // Kill reruns at several points of their life: before, during and after the nodes ran.
    for delay_ms in [30, 150, 400, 700] {
        let mut child = ras()
            .arg("run")
            .arg(&graph)
            .arg("-o")
            .arg(&out)
            .arg("--no-cache")
            .arg("--set")
            .arg("offset=11")
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        std::thread::sleep(Duration::from_millis(delay_ms));
        child.kill().unwrap(); // SIGKILL
        let finished = child.wait().unwrap().success();
        let now = snapshot(&out);
        if finished {
            // It won the race: then its output is complete and new.
            assert_ne!(now, before);
            return;
        }
        assert_eq!(
            now, before,
            "killed after {delay_ms} ms: the old output changed"
        );
    }
    // The next complete run replaces it and cleans up after the killed ones.
    ok(ras()
        .arg("run")
        .arg(&graph)
        .arg("-o")
        .arg(&out)
        .arg("--no-cache")
        .output()
        .unwrap());
    let hidden: Vec<_> = std::fs::read_dir(t.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .filter(|n| n.to_string_lossy().starts_with('.'))
        .collect();
    assert!(hidden.is_empty(), "leftover staging folders: {hidden:?}");
}

#[test]
fn outputs_over_inputs_are_refused_before_anything_runs() {
    let t = tempfile::tempdir().unwrap();
    let scene = t.path().join("scene");
    std::fs::create_dir_all(scene.join("gt")).unwrap();
    std::fs::write(scene.join("gt/scene.json"), "{\"truth\": 1}").unwrap();
    let graph = write_graph(
        t.path(),
        "g.yaml",
        "version: 1\ninputs: { video: Path }\nnodes:\n  c: { type: debug.constant }\noutputs: { c: c.out }\n",
    );
    for bad in [scene.join("gt"), scene.clone(), t.path().to_path_buf()] {
        let out = ras()
            .arg("run")
            .arg(&graph)
            .arg("-i")
            .arg(format!("video={}", scene.display()))
            .arg("-o")
            .arg(&bad)
            .output()
            .unwrap();
        let err = failed(&out);
        assert!(err.contains("refusing to write there"), "{err}");
        assert_eq!(out.status.code(), Some(1));
    }
    assert_eq!(
        std::fs::read_to_string(scene.join("gt/scene.json")).unwrap(),
        "{\"truth\": 1}"
    );
    // ras eval does not write its report over the ground truth or the prediction either.
    for (pred, report) in [
        (t.path().join("pred"), scene.join("gt/scene.json")),
        (t.path().join("pred"), t.path().join("pred/scene.json")),
    ] {
        let out = ras()
            .args(["eval", "--pred"])
            .arg(&pred)
            .arg("--gt")
            .arg(&scene)
            .arg("--out")
            .arg(&report)
            .output()
            .unwrap();
        let err = failed(&out);
        assert!(err.contains("refusing to write"), "{err}");
    }
    // A folder the user has that is not a ras output is not replaced.
    let mine = t.path().join("mine");
    std::fs::create_dir(&mine).unwrap();
    std::fs::write(mine.join("notes.txt"), "keep me").unwrap();
    let err = failed(
        &ras()
            .arg("run")
            .arg(&graph)
            .arg("-i")
            .arg(format!("video={}", scene.display()))
            .arg("-o")
            .arg(&mine)
            .output()
            .unwrap(),
    );
    assert!(err.contains("not a ras output"), "{err}");
    assert_eq!(
        std::fs::read_to_string(mine.join("notes.txt")).unwrap(),
        "keep me"
    );
}

#[test]
fn an_unwritable_output_is_found_before_the_pipeline_starts() {
    let t = tempfile::tempdir().unwrap();
    // A regular file where the output's parent folder should be: no permission tricks, so the
    // test means the same as root and as a user.
    let blocker = t.path().join("blocker");
    std::fs::write(&blocker, "a file").unwrap();
    let started = Instant::now();
    let out = ras()
        .arg("run")
        .arg(root().join("graphs/examples/fanout.yaml"))
        .arg("-o")
        .arg(blocker.join("out"))
        .arg("--no-cache")
        .output()
        .unwrap();
    let err = failed(&out);
    assert!(err.contains("--out"), "{err}");
    assert!(!err.contains("node runs"), "a node ran: {err}");
    assert!(started.elapsed() < Duration::from_secs(20));
}

#[test]
fn usage_errors_have_their_own_exit_code_and_messages_are_plain() {
    let t = tempfile::tempdir().unwrap();
    let graph = root().join("graphs/examples/fanout.yaml");
    let bad_set = ras()
        .arg("run")
        .arg(&graph)
        .arg("-o")
        .arg(t.path().join("o"))
        .args(["--set", "nonsense"])
        .output()
        .unwrap();
    assert_eq!(bad_set.status.code(), Some(2), "{}", failed(&bad_set));
    let clap_error = ras().args(["run", "--no-such-flag"]).output().unwrap();
    assert_eq!(clap_error.status.code(), Some(2));
    // A failing node: exit 3, distinct from both.
    let fail = write_graph(
        t.path(),
        "fail.yaml",
        "version: 1\nnodes:\n  c: { type: debug.constant, params: { value: 7 } }\n  f: { type: debug.fail_if, inputs: { x: c.out }, params: { value: 7 } }\noutputs: { f: f.out }\n",
    );
    let out = ras()
        .arg("run")
        .arg(&fail)
        .arg("-o")
        .arg(t.path().join("f"))
        .arg("--no-cache")
        .output()
        .unwrap();
    let err = failed(&out);
    assert_eq!(out.status.code(), Some(3), "{err}");
    // Not a terminal: no colour codes, no Rust debug formatting.
    assert!(!err.contains('\u{1b}'), "ANSI codes in: {err}");
    for debug in ["Some(", "Err(", "Os {", "kind:"] {
        assert!(!err.contains(debug), "debug output `{debug}` in: {err}");
    }
    // `ras synth` refuses impossible cameras and empty videos.
    for args in [&["--hfov", "180"][..], &["--hfov", "0"], &["--frames", "0"]] {
        let out = ras()
            .args(["synth", "--out"])
            .arg(t.path().join("s"))
            .args(args)
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}: {}", failed(&out));
    }
}

#[test]
fn sigterm_stops_as_gracefully_as_ctrl_c() {
    let t = tempfile::tempdir().unwrap();
    let cache = t.path().join("cache");
    let out = t.path().join("out");
    let graph = root().join("graphs/examples/fanout.yaml");
    let child = ras()
        .arg("run")
        .arg(&graph)
        .arg("-o")
        .arg(&out)
        .arg("--cache-dir")
        .arg(&cache)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(300));
    let status = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let done = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&done.stderr);
    if done.status.success() {
        return; // finished before the signal landed: nothing to check
    }
    assert_eq!(done.status.code(), Some(130), "{err}");
    assert!(err.contains("interrupted"), "{err}");
    // What finished is cached: the rerun completes and reuses it.
    ok(ras()
        .arg("run")
        .arg(&graph)
        .arg("-o")
        .arg(&out)
        .arg("--cache-dir")
        .arg(&cache)
        .output()
        .unwrap());
    let run = run_json(&out);
    assert!(
        statuses(&run).iter().any(|s| s == "cached"),
        "nothing finished before SIGTERM was kept: {run}"
    );
}

/// A full disk: a 1 MiB tmpfs holds the output and the cache. The run fails with a message
/// that says why, and leaves no temporary files filling the disk. Needs root (mount); skipped
/// with a message elsewhere.
#[test]
fn a_full_disk_fails_cleanly_and_leaves_no_temporary_files() {
    let t = tempfile::tempdir().unwrap();
    let disk = t.path().join("disk");
    std::fs::create_dir(&disk).unwrap();
    let mounted = Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=1m", "tmpfs"])
        .arg(&disk)
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if !mounted {
        eprintln!("SKIPPED a_full_disk_fails_cleanly: cannot mount a tmpfs here (needs root)");
        return;
    }
    struct Unmount(PathBuf);
    impl Drop for Unmount {
        fn drop(&mut self) {
            let _ = Command::new("umount").arg(&self.0).status();
        }
    }
    let _guard = Unmount(disk.clone());
    // 3 frames of 640x480 RGB (2.7 MB decoded) do not fit in 1 MiB.
    let graph = write_graph(t.path(), "load.yaml", LOAD);
    let frames = frame_folder_sized(t.path(), 640, 480);
    let out = ras()
        .arg("run")
        .arg(&graph)
        .arg("-i")
        .arg(format!("video={}", frames.display()))
        .arg("-o")
        .arg(disk.join("out"))
        .arg("--cache-dir")
        .arg(disk.join("cache"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    let mut leftovers = Vec::new();
    let mut stack = vec![disk.clone()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if p
                .file_name()
                .is_some_and(|n| n.to_string_lossy().ends_with(".tmp"))
            {
                leftovers.push(p);
            }
        }
    }
    assert!(
        leftovers.is_empty(),
        "temporary files left: {leftovers:?}\n{err}"
    );
    if !out.status.success() {
        assert!(
            err.contains("No space left") || err.contains("space"),
            "the message names the cause: {err}"
        );
    }
}
