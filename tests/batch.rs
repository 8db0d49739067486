//! `ras batch`: many scenes × graphs through one cache, resumed after a kill, and submitted to a
//! real single-node Slurm cluster (scripts/slurm-local.sh).

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use common::{ok, ras, root};
use serde_json::Value as Json;

/// Small synthetic scenes: the smallest preset, few frames, small frames (CI has 2 cores).
fn synth(dir: &Path, seeds: std::ops::Range<u64>) -> Vec<PathBuf> {
    seeds
        .map(|seed| {
            let out = dir.join(format!("scene-{seed}"));
            ok(ras()
                .args(["synth", "--preset", "small", "--frames", "24"])
                .args(["--width", "128", "--height", "96", "--no-video"])
                .arg("--seed")
                .arg(seed.to_string())
                .arg("--out")
                .arg(&out)
                .output()
                .unwrap());
            out
        })
        .collect()
}

fn read_json(p: &Path) -> Json {
    serde_json::from_slice(&std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display())))
        .unwrap()
}

/// Item records by id (`OUT/.batch/status/*.json`).
fn records(out: &Path) -> Vec<Json> {
    let Ok(dir) = std::fs::read_dir(out.join(".batch/status")) else {
        return vec![];
    };
    dir.flatten()
        .filter(|e| e.path().extension().is_some_and(|x| x == "json"))
        .filter_map(|e| serde_json::from_slice(&std::fs::read(e.path()).ok()?).ok())
        .collect()
}

fn mtime(p: &Path) -> std::time::SystemTime {
    p.metadata().unwrap().modified().unwrap()
}

#[test]
fn batch_killed_halfway_resumes_with_exactly_the_missing_items() {
    let t = tempfile::tempdir().unwrap();
    synth(&t.path().join("scenes"), 0..5);
    let r = root().canonicalize().unwrap();
    let manifest = t.path().join("manifest.yaml");
    std::fs::write(
        &manifest,
        format!(
            "glob: scenes/*\ngraphs:\n  - {g}/graphs/replicate.yaml\n  - {g}/graphs/ablations/no-refine.yaml\nconfig: {g}/configs/synthetic.yaml\n",
            g = r.display()
        ),
    )
    .unwrap();
    let out = t.path().join("out");
    let cache = t.path().join("cache");
    let batch = |cmd: &mut Command| {
        cmd.args(["batch", "run"])
            .arg(&manifest)
            .arg("-o")
            .arg(&out)
            .arg("--cache-dir")
            .arg(&cache);
    };
    let mut first = ras();
    batch(&mut first);
    let mut child = first.stderr(std::process::Stdio::null()).spawn().unwrap();
    let start = Instant::now();
    loop {
        let done = records(&out)
            .iter()
            .filter(|r| r["status"] == "done")
            .count();
        if done >= 4 {
            break;
        }
        assert!(
            child.try_wait().unwrap().is_none(),
            "the batch ended before it could be killed"
        );
        assert!(start.elapsed() < Duration::from_secs(900), "too slow");
        std::thread::sleep(Duration::from_millis(100));
    }
    child.kill().unwrap(); // SIGKILL: no chance to clean up
    child.wait().unwrap();
    let before = records(&out);
    let done_before: Vec<(String, std::time::SystemTime)> = before
        .iter()
        .filter(|r| r["status"] == "done")
        .map(|r| {
            let id = r["id"].as_str().unwrap().to_string();
            let m = mtime(&out.join(&id).join("run.json"));
            (id, m)
        })
        .collect();
    assert!(done_before.len() >= 4 && done_before.len() < 10);
    let killed_at = std::time::SystemTime::now();

    let mut second = ras();
    batch(&mut second);
    let rerun = ok(second.output().unwrap());
    let stderr = String::from_utf8_lossy(&rerun.stderr);
    let missing = 10 - done_before.len();
    assert!(
        stderr.contains(&format!(
            "10 items: {} skipped (finished before), {missing} run (0 failed",
            done_before.len()
        )),
        "{stderr}"
    );
    let summary = read_json(&out.join("batch.json"));
    let items = summary["items"].as_array().unwrap();
    assert_eq!(items.len(), 10);
    let mut ids: Vec<&str> = items.iter().map(|i| i["id"].as_str().unwrap()).collect();
    ids.sort();
    ids.dedup();
    assert_eq!(ids.len(), 10, "ids are distinct");
    for it in items {
        let id = it["id"].as_str().unwrap();
        assert_eq!(it["status"], "done", "{it}");
        let run_json = out.join(id).join("run.json");
        match done_before.iter().find(|(d, _)| d == id) {
            // Finished items are not touched.
            Some((_, m)) => {
                assert_eq!(mtime(&run_json), *m, "{id} was rerun");
                assert_eq!(it["attempts"], 1, "{it}");
            }
            // Every missing item was computed by the rerun.
            None => assert!(
                mtime(&run_json) >= killed_at - Duration::from_secs(1),
                "{id}"
            ),
        }
    }
    // The two graphs share everything upstream of refinement: the second graph of a scene hits.
    let no_refine = items
        .iter()
        .find(|i| i["id"].as_str().unwrap().contains("-no-refine-"))
        .unwrap();
    assert!(
        no_refine["nodes"]["cached"].as_u64().unwrap() >= 5,
        "{no_refine}"
    );

    // A third run has nothing to do.
    let mut third = ras();
    batch(&mut third);
    let again = ok(third.output().unwrap());
    assert!(
        String::from_utf8_lossy(&again.stderr).contains("10 skipped (finished before), 0 run"),
        "{}",
        String::from_utf8_lossy(&again.stderr)
    );

    // The cache knows which graph used what, and how much the two share.
    let stats = ok(ras()
        .args(["cache", "stats", "--by-graph", "--cache-dir"])
        .arg(&cache)
        .output()
        .unwrap());
    let text = String::from_utf8_lossy(&stats.stdout);
    let row = |g: &str| -> Vec<String> {
        text.lines()
            .find(|l| l.starts_with(&format!("{g} ")))
            .unwrap_or_else(|| panic!("no row {g}: {text}"))
            .split_whitespace()
            .map(str::to_string)
            .collect()
    };
    let (full, abl) = (row("replicate"), row("no-refine"));
    let shared: usize = abl[3].parse().unwrap();
    assert!(shared >= 5 && shared < abl[2].parse().unwrap(), "{text}");
    assert!(full[1].parse::<usize>().unwrap() >= 5, "{text}");

    // collect: one status row per item; C3DR tables since the scenes have ground truth.
    ok(ras()
        .args(["batch", "collect", "--fast"])
        .arg(&out)
        .output()
        .unwrap());
    let table = std::fs::read_to_string(out.join("table.md")).unwrap();
    assert_eq!(table.lines().filter(|l| l.contains("| done |")).count(), 10);
    let c3dr = std::fs::read_to_string(out.join("c3dr.md")).unwrap();
    assert!(
        c3dr.contains("| replicate |") && c3dr.contains("| no-refine |"),
        "{c3dr}"
    );
}

#[test]
fn manifests_in_every_format_give_the_same_stable_ids() {
    let t = tempfile::tempdir().unwrap();
    let scenes = synth(&t.path().join("data"), 0..2);
    let r = root().canonicalize().unwrap();
    let graph = r.join("graphs/replicate.yaml");
    let config = r.join("configs/synthetic.yaml");
    std::fs::write(
        t.path().join("list.txt"),
        "# two scenes\ndata/scene-0\ndata/scene-1\n",
    )
    .unwrap();
    std::fs::write(
        t.path().join("list.csv"),
        format!(
            "input,graph\ndata/scene-0,{g}\ndata/scene-1,{g}\n",
            g = graph.display()
        ),
    )
    .unwrap();
    let ids = |manifest: &str, out: &str| -> Vec<String> {
        let o = t.path().join(out);
        let mut c = ras();
        c.current_dir(t.path())
            .args(["batch", "submit", "--slurm", "--dry-run", manifest, "-o"])
            .arg(&o)
            .arg("--graph")
            .arg(&graph)
            .arg("--config")
            .arg(&config)
            .arg("--cache-dir")
            .arg(t.path().join("cache"));
        ok(c.output().unwrap());
        let items = read_json(&o.join(".batch/items.json"));
        let mut v: Vec<String> = items
            .as_array()
            .unwrap()
            .iter()
            .map(|i| i["id"].as_str().unwrap().to_string())
            .collect();
        v.sort();
        v
    };
    let a = ids("list.txt", "a");
    assert_eq!(a.len(), 2);
    assert_eq!(a, ids("list.csv", "b"));
    assert_eq!(a, ids("data/scene-*", "c"));
    // The same scenes elsewhere keep their ids: ids come from content, not paths.
    let moved = t.path().join("moved");
    std::fs::rename(t.path().join("data"), &moved).unwrap();
    std::fs::create_dir_all(t.path().join("data")).unwrap();
    std::fs::rename(&moved, t.path().join("data/elsewhere")).unwrap();
    let _ = scenes;
    assert_eq!(a, ids("data/elsewhere/scene-*", "d"));
    let script = std::fs::read_to_string(t.path().join("a/.batch/slurm/sub-0.sh")).unwrap();
    assert!(script.contains("#SBATCH --array=0-1"), "{script}");
    assert!(script.contains("batch task"), "{script}");
    // A bad manifest names the file and what is wrong.
    std::fs::write(t.path().join("bad.csv"), "video\nx\n").unwrap();
    let bad = ras()
        .current_dir(t.path())
        .args(["batch", "run", "bad.csv", "-o", "bad-out"])
        .output()
        .unwrap();
    assert!(!bad.status.success());
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(
        err.contains("bad.csv") && err.contains("`input` column"),
        "{err}"
    );
}

#[test]
fn a_failed_cache_write_leaves_no_temporary_files() {
    // A file-size limit makes every large write fail with EFBIG, as a full disk fails with
    // ENOSPC, on the real write path.
    let t = tempfile::tempdir().unwrap();
    let scene = synth(t.path(), 0..1).remove(0);
    let cache = t.path().join("cache");
    let script = format!(
        "trap '' XFSZ; ulimit -f 64; exec \"$0\" run {} -i video={} -o {} --config {} --cache-dir {} -q",
        root().join("graphs/replicate.yaml").display(),
        scene.display(),
        t.path().join("out").display(),
        root().join("configs/synthetic.yaml").display(),
        cache.display()
    );
    let out = Command::new("bash")
        .arg("-c")
        .arg(&script)
        .arg(env!("CARGO_BIN_EXE_ras"))
        .env_remove("RAS_PLUGIN_PATH")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("could not store") || !out.status.success(),
        "the limit must bite: {stderr}"
    );
    let tmp: Vec<_> = std::fs::read_dir(cache.join("v1/tmp"))
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .collect();
    assert!(tmp.is_empty(), "left behind: {tmp:?}");
}

/// Stops the local cluster however the test ends.
struct Cluster {
    dir: PathBuf,
    conf: String,
}

impl Drop for Cluster {
    fn drop(&mut self) {
        let _ = Command::new("bash")
            .arg(root().join("scripts/slurm-local.sh"))
            .arg("stop")
            .arg(&self.dir)
            .status();
    }
}

/// Why the local cluster cannot run here, if it cannot.
fn slurm_unavailable() -> Option<String> {
    let have = |b: &str| {
        Command::new("sh")
            .arg("-c")
            .arg(format!("command -v {b} || test -x /usr/sbin/{b}"))
            .output()
            .is_ok_and(|o| o.status.success())
    };
    for b in ["sbatch", "slurmctld", "slurmd", "munged"] {
        if !have(b) {
            return Some(format!(
                "`{b}` is not installed (scripts/setup installs Slurm)"
            ));
        }
    }
    let uid = Command::new("id").arg("-u").output().ok()?;
    if String::from_utf8_lossy(&uid.stdout).trim() != "0" {
        return Some("slurmd must run as root to start jobs, and this test is not root".into());
    }
    None
}

#[test]
fn slurm_array_job_runs_every_item_and_a_second_submit_is_all_cache_hits() {
    if let Some(why) = slurm_unavailable() {
        eprintln!("SKIPPED slurm test: {why}");
        return;
    }
    let t = tempfile::tempdir().unwrap();
    let dir = t.path().join("slurm");
    let started = Command::new("bash")
        .arg(root().join("scripts/slurm-local.sh"))
        .arg("start")
        .arg(&dir)
        .output()
        .unwrap();
    let conf = String::from_utf8_lossy(&started.stdout)
        .trim()
        .trim_start_matches("export SLURM_CONF=")
        .to_string();
    let cluster = Cluster {
        dir: dir.clone(),
        conf,
    };
    assert!(
        started.status.success(),
        "scripts/slurm-local.sh start failed: {}",
        String::from_utf8_lossy(&started.stderr)
    );
    let scenes = synth(&t.path().join("scenes"), 0..3);
    let list = t.path().join("scenes.txt");
    std::fs::write(
        &list,
        scenes
            .iter()
            .map(|s| s.display().to_string() + "\n")
            .collect::<String>(),
    )
    .unwrap();
    let cache = t.path().join("cache");
    let slurm = |args: &[&str], out: &Path| {
        let mut c = ras();
        c.env("SLURM_CONF", &cluster.conf).args(args).arg(out);
        c
    };
    let submit = |out: &Path| {
        let mut c = slurm(
            &[
                "batch",
                "submit",
                "--slurm",
                "--cpus-per-task",
                "1",
                "--mem",
                "2G",
                "-o",
            ],
            out,
        );
        c.arg(&list)
            .arg("--cache-dir")
            .arg(&cache)
            .arg("--graph")
            .arg(root().join("graphs/replicate.yaml"))
            .arg("--config")
            .arg(root().join("configs/synthetic.yaml"));
        let o = ok(c.output().unwrap());
        let text = String::from_utf8_lossy(&o.stdout).to_string();
        assert!(text.contains("submitted job"), "{text}");
    };
    let wait = |out: &Path| {
        let start = Instant::now();
        loop {
            let rs = records(out);
            if rs.len() == 3
                && rs
                    .iter()
                    .all(|r| r["status"] == "done" || r["status"] == "failed")
            {
                return rs;
            }
            if start.elapsed() > Duration::from_secs(900) {
                let logs: String = std::fs::read_dir(out.join(".batch/slurm"))
                    .into_iter()
                    .flatten()
                    .flatten()
                    .filter(|e| e.path().extension().is_some_and(|x| x == "log"))
                    .map(|e| std::fs::read_to_string(e.path()).unwrap_or_default())
                    .collect();
                panic!("the array job did not finish: {rs:?}\n{logs}");
            }
            std::thread::sleep(Duration::from_millis(500));
        }
    };
    let first = t.path().join("first");
    submit(&first);
    let rs = wait(&first);
    for r in &rs {
        assert_eq!(r["status"], "done", "{r}");
        assert!(r["slurm_job"].as_str().unwrap().contains('_'), "{r}");
        assert!(r["nodes"]["computed"].as_u64().unwrap() > 0, "{r}");
    }
    let status = ok(slurm(&["batch", "status"], &first).output().unwrap());
    let st = String::from_utf8_lossy(&status.stdout);
    assert!(st.contains("3 items: 3 done"), "{st}");
    // The same manifest into a new batch folder with the same cache: every node is a hit.
    let second = t.path().join("second");
    submit(&second);
    for r in wait(&second) {
        assert_eq!(r["status"], "done", "{r}");
        assert_eq!(r["nodes"].get("computed"), None, "all cache hits: {r}");
        assert!(r["nodes"]["cached"].as_u64().unwrap() > 0, "{r}");
    }
    // Submitting a finished batch again submits nothing.
    let mut again = slurm(&["batch", "submit", "--slurm", "-o"], &first);
    again
        .arg(&list)
        .arg("--cache-dir")
        .arg(&cache)
        .arg("--graph")
        .arg(root().join("graphs/replicate.yaml"))
        .arg("--config")
        .arg(root().join("configs/synthetic.yaml"));
    let again = ok(again.output().unwrap());
    assert!(String::from_utf8_lossy(&again.stdout).contains("nothing to submit"));
    let mut collect = ras();
    collect.args(["batch", "collect", "--fast"]).arg(&first);
    ok(collect.output().unwrap());
    let table = std::fs::read_to_string(first.join("table.md")).unwrap();
    assert_eq!(
        table.lines().filter(|l| l.contains("| done |")).count(),
        3,
        "{table}"
    );
    assert!(first.join("c3dr.md").is_file() && first.join("table.csv").is_file());
}

#[test]
fn cache_gc_is_refused_while_a_job_elsewhere_holds_the_cache() {
    // A running job on another host shows up only as its lease file on the shared filesystem.
    let t = tempfile::tempdir().unwrap();
    let cache = t.path().join("cache");
    ok(ras()
        .args(["cache", "stats", "--cache-dir"])
        .arg(&cache)
        .output()
        .unwrap());
    let lease = cache.join("v1/locks/shared-node17-4242-0-0.json");
    std::fs::write(
        &lease,
        br#"{"host":"node17","pid":4242,"command":"ras batch task"}"#,
    )
    .unwrap();
    for cmd in ["gc", "clear"] {
        let refused = ras()
            .args(["cache", cmd, "--cache-dir"])
            .arg(&cache)
            .output()
            .unwrap();
        assert_eq!(refused.status.code(), Some(1), "{cmd}");
        let err = String::from_utf8_lossy(&refused.stderr);
        assert!(
            err.contains("in use by 1 run") && err.contains("node17 pid 4242"),
            "{err}"
        );
    }
    assert!(lease.exists());
    // Once the job is dead (its lease no longer refreshed), gc goes ahead and removes the lease.
    std::fs::File::options()
        .write(true)
        .open(&lease)
        .unwrap()
        .set_modified(std::time::SystemTime::now() - Duration::from_secs(3600))
        .unwrap();
    let gc = ok(ras()
        .args(["cache", "gc", "--max-size", "1G", "--cache-dir"])
        .arg(&cache)
        .output()
        .unwrap());
    assert!(String::from_utf8_lossy(&gc.stdout).contains("removed"));
    assert!(!lease.exists());
}
