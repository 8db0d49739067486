//! The `ras` binary end to end: runs, resumption after SIGKILL, graph checks, plugins, cache
//! maintenance.

mod common;

use common::{ok, ras, root};

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value as Json;

fn run_json(out_dir: &Path) -> Json {
    serde_json::from_slice(&std::fs::read(out_dir.join("run.json")).unwrap()).unwrap()
}

fn count(run: &Json, status: &str) -> usize {
    run["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|n| n["status"] == status)
        .count()
}

#[test]
fn rerunning_an_unchanged_graph_reports_every_node_cached() {
    let t = tempfile::tempdir().unwrap();
    let graph = root().join("graphs/examples/fanout.yaml");
    let cache = t.path().join("cache");
    let out = t.path().join("out");
    let run = |extra: &[&str]| {
        ok(ras()
            .arg("run")
            .arg(&graph)
            .arg("--out")
            .arg(&out)
            .arg("--cache-dir")
            .arg(&cache)
            .args(extra)
            .output()
            .unwrap());
        run_json(&out)
    };
    let first = run(&[]);
    assert_eq!(first["status"], "ok");
    assert_eq!(count(&first, "computed"), 13);
    let total: f64 =
        serde_json::from_slice::<Json>(&std::fs::read(out.join("total.json")).unwrap())
            .unwrap()
            .as_f64()
            .unwrap();
    assert_eq!(total, 60.0);
    let second = run(&[]);
    assert_eq!(count(&second, "cached"), 13, "{second}");
    assert_eq!(count(&second, "computed"), 0);
    // The cache folder can also come from the environment.
    let out2 = t.path().join("out2");
    ok(ras()
        .env("RAS_CACHE_DIR", &cache)
        .arg("run")
        .arg(&graph)
        .arg("-o")
        .arg(&out2)
        .output()
        .unwrap());
    assert_eq!(count(&run_json(&out2), "cached"), 13);
    // --no-cache computes everything.
    let out3 = t.path().join("out3");
    ok(ras()
        .arg("run")
        .arg(&graph)
        .arg("-o")
        .arg(&out3)
        .arg("--no-cache")
        .output()
        .unwrap());
    assert_eq!(count(&run_json(&out3), "computed"), 13);
}

#[test]
fn a_run_killed_halfway_resumes_and_recomputes_only_the_unfinished() {
    let t = tempfile::tempdir().unwrap();
    let graph = t.path().join("slow.yaml");
    std::fs::write(
        &graph,
        "version: 1\nnodes:\n  items: { type: debug.range, params: { n: 8 } }\n  each:\n    map: items.list\n    as: item\n    concurrency: 1\n    nodes:\n      slow: { type: debug.delay, inputs: { x: $item }, params: { ms: 400 } }\n    outputs: { v: slow.out }\n  total: { type: debug.sum, inputs: { items: each.v } }\noutputs: { total: total.out }\n",
    )
    .unwrap();
    let cache = t.path().join("cache");
    let out = t.path().join("out");
    let mut child = ras()
        .arg("run")
        .arg(&graph)
        .arg("-o")
        .arg(&out)
        .arg("--cache-dir")
        .arg(&cache)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let actions = cache.join("v1/actions");
    let finished = |dir: &Path| {
        walk(dir)
            .iter()
            .filter(|p| p.extension().is_some_and(|e| e == "json"))
            .count()
    };
    let start = Instant::now();
    while finished(&actions) < 4 {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "run made no progress"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let done = finished(&actions);
    assert!(
        done < 10,
        "the run was killed before it finished (10 node runs in all), {done} were done"
    );
    assert!(
        !out.join("run.json").exists(),
        "a killed run writes no report"
    );
    assert!(
        walk(&cache.join("v1/objects"))
            .iter()
            .all(|p| p.extension().is_none()),
        "no temporary names in place"
    );
    ok(ras()
        .arg("run")
        .arg(&graph)
        .arg("-o")
        .arg(&out)
        .arg("--cache-dir")
        .arg(&cache)
        .output()
        .unwrap());
    let rerun = run_json(&out);
    assert_eq!(count(&rerun, "cached"), done, "{rerun}");
    assert_eq!(count(&rerun, "computed"), 10 - done, "{rerun}");
    ok(ras()
        .arg("cache")
        .arg("verify")
        .arg("--cache-dir")
        .arg(&cache)
        .output()
        .unwrap());
}

fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    if let Ok(rd) = std::fs::read_dir(dir) {
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                out.extend(walk(&p));
            } else {
                out.push(p);
            }
        }
    }
    out
}

#[test]
fn graph_check_reports_file_line_node_and_port() {
    let t = tempfile::tempdir().unwrap();
    let bad = t.path().join("bad.yaml");
    std::fs::write(&bad, "version: 1\nnodes:\n  a: { type: debug.constant }\n  b:\n    type: debug.delay\n    inputs:\n      x: a.nope\n").unwrap();
    let out = ras()
        .args(["graph", "check"])
        .arg(&bad)
        .arg(root().join("graphs/examples/fanout.yaml"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains(&format!("{}:7: node `b`, port `x`", bad.display())),
        "{text}"
    );
    assert!(
        text.contains("ok   ") && text.contains("fanout.yaml"),
        "{text}"
    );
    let run = ras()
        .arg("run")
        .arg(&bad)
        .arg("-o")
        .arg(t.path().join("o"))
        .output()
        .unwrap();
    assert_eq!(run.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&run.stderr).contains("has no output `nope`"));
}

#[test]
fn graph_show_prints_text_and_dot() {
    let g = root().join("graphs/examples/fanout.yaml");
    let text =
        String::from_utf8(ok(ras().args(["graph", "show"]).arg(&g).output().unwrap()).stdout)
            .unwrap();
    assert!(
        text.contains("each [map over items.list as $item]"),
        "{text}"
    );
    let dot = String::from_utf8(
        ok(ras()
            .args(["graph", "show", "--dot"])
            .arg(&g)
            .output()
            .unwrap())
        .stdout,
    )
    .unwrap();
    assert!(
        dot.starts_with("digraph pipeline {")
            && dot.contains("subgraph \"cluster_each\"")
            && dot.contains("\"each/slow\""),
        "{dot}"
    );
}

/// Stage 4 is drawn as node types inside its iteration scope, and an ablation is a rewiring that
/// `ras graph diff` prints node by node.
#[test]
fn stage_four_is_a_visible_scope_and_ablations_diff_node_by_node() {
    let dot = String::from_utf8(
        ok(ras()
            .args(["graph", "show", "--dot"])
            .arg(root().join("graphs/replicate.yaml"))
            .output()
            .unwrap())
        .stdout,
    )
    .unwrap();
    let scope = dot
        .split("subgraph \"cluster_objects/align\"")
        .nth(1)
        .and_then(|s| s.split("\n    }\n").next())
        .unwrap_or_else(|| panic!("no iteration scope: {dot}"));
    for node in ["match.correspondences", "solve.umeyama", "score.mask_iou"] {
        assert!(
            scope.contains(node),
            "{node} is not inside the scope: {scope}"
        );
    }
    let diff = String::from_utf8(
        ok(ras()
            .args(["graph", "diff"])
            .arg(root().join("graphs/replicate.yaml"))
            .arg(root().join("graphs/ablations/icp-align.yaml"))
            .output()
            .unwrap())
        .stdout,
    )
    .unwrap();
    // The ablation is one node replaced, and nothing else: after the header ("A -> B: 1
    // change(s)"), the node lines of the diff (those not indented under a node) are that one.
    assert!(
        diff.lines().next().unwrap_or("").ends_with(": 1 change(s)"),
        "{diff}"
    );
    let changed: Vec<&str> = diff
        .lines()
        .skip(1)
        .filter(|l| !l.starts_with(' '))
        .collect();
    assert_eq!(changed, ["~ objects/align/solve (replaced)"], "{diff}");
    assert!(diff.contains("type: solve.umeyama -> solve.icp"), "{diff}");
    // The matcher and the lifting it bypassed stay in the graph, shown as not run.
    let text = String::from_utf8(
        ok(ras()
            .args(["graph", "show"])
            .arg(root().join("graphs/ablations/icp-align.yaml"))
            .output()
            .unwrap())
        .stdout,
    )
    .unwrap();
    for n in ["match", "lift"] {
        assert!(
            text.contains(&format!("({n} is unused: ")),
            "{n} is not shown as unused: {text}"
        );
    }
}

/// Builds the sample plugin in a target folder of its own (so it never waits for the lock of
/// the build that is running these tests) and returns the library's path.
fn sample_plugin() -> PathBuf {
    let target = root().join("target/plugin-test");
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let status = Command::new(cargo)
        .args([
            "build",
            "--quiet",
            "--offline",
            "-p",
            "ras-plugin-sample",
            "--target-dir",
        ])
        .arg(&target)
        .current_dir(root())
        .status()
        .unwrap();
    assert!(status.success(), "building the sample plugin failed");
    let lib = target.join("debug").join(format!(
        "{}ras_plugin_sample{}",
        std::env::consts::DLL_PREFIX,
        std::env::consts::DLL_SUFFIX
    ));
    assert!(lib.exists(), "{} missing", lib.display());
    lib
}

#[test]
fn external_plugins_load_run_and_fail_safely() {
    let lib = sample_plugin();
    let list = String::from_utf8(
        ok(ras()
            .args(["plugins", "list", "--plugin"])
            .arg(&lib)
            .output()
            .unwrap())
        .stdout,
    )
    .unwrap();
    assert!(list.contains("sample.scale  v1  [plugin sample"), "{list}");
    assert!(list.contains("debug.add  v1  [built-in]"), "{list}");
    assert!(
        list.contains("in   x: Scalar") && list.contains("param factor: float = 2.0"),
        "{list}"
    );
    let t = tempfile::tempdir().unwrap();
    let g = t.path().join("p.yaml");
    std::fs::write(&g, "version: 1\nnodes:\n  a: { type: debug.constant, params: { value: 4 } }\n  s: { type: sample.scale, inputs: { x: a.out }, params: { factor: 2.5 } }\n  p: { type: sample.panic, inputs: { x: a.out } }\noutputs: { scaled: s.out }\n").unwrap();
    let out = t.path().join("out");
    // Also loaded through RAS_PLUGIN_PATH.
    let r = ras()
        .env("RAS_PLUGIN_PATH", &lib)
        .arg("run")
        .arg(&g)
        .arg("-o")
        .arg(&out)
        .arg("--no-cache")
        .output()
        .unwrap();
    assert_eq!(
        r.status.code(),
        Some(3),
        "a node failed: {}",
        String::from_utf8_lossy(&r.stderr)
    );
    // A failed run does not replace the output folder: what it produced is in OUT.partial.
    assert!(
        !out.exists(),
        "a failed run must not look like a complete output"
    );
    let out = t.path().join("out.partial");
    let scaled: f64 =
        serde_json::from_slice::<Json>(&std::fs::read(out.join("scaled.json")).unwrap())
            .unwrap()
            .as_f64()
            .unwrap();
    assert_eq!(scaled, 10.0);
    let run = run_json(&out);
    let p = run["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|n| n["id"] == "p")
        .unwrap();
    assert_eq!(p["status"], "failed");
    assert!(
        p["error"].as_str().unwrap().contains("panicked on purpose"),
        "{p}"
    );
    // Unknown params of plugin nodes are caught at load like built-ins.
    std::fs::write(&g, "version: 1\nnodes:\n  a: { type: debug.constant }\n  s: { type: sample.scale, inputs: { x: a.out }, params: { factr: 2 } }\n").unwrap();
    let c = ras()
        .args(["graph", "check", "--plugin"])
        .arg(&lib)
        .arg(&g)
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&c.stdout).contains("unknown param `factr`"));
}

#[test]
fn a_library_that_is_not_a_plugin_is_refused_clearly() {
    let candidates = [
        "/lib/x86_64-linux-gnu/libm.so.6",
        "/usr/lib/x86_64-linux-gnu/libm.so.6",
        "/lib64/libm.so.6",
        "/usr/lib/libm.so.6",
    ];
    let Some(libm) = candidates.iter().find(|p| Path::new(p).exists()) else {
        panic!("no libm found at {candidates:?}; extend the list for this platform");
    };
    let out = ras()
        .args(["plugins", "list", "--plugin", libm])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("missing symbol `ras_plugin_abi_version`") && err.contains(libm),
        "{err}"
    );
    let out = ras()
        .args(["plugins", "list", "--plugin", "/nonexistent/libx.so"])
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&out.stderr).contains("cannot load library"));
}

#[test]
fn cache_commands_report_and_repair() {
    let t = tempfile::tempdir().unwrap();
    let cache = t.path().join("cache");
    ok(ras()
        .arg("run")
        .arg(root().join("graphs/examples/fanout.yaml"))
        .arg("-o")
        .arg(t.path().join("o"))
        .arg("--cache-dir")
        .arg(&cache)
        .output()
        .unwrap());
    let stats = String::from_utf8(
        ok(ras()
            .args(["cache", "stats", "--cache-dir"])
            .arg(&cache)
            .output()
            .unwrap())
        .stdout,
    )
    .unwrap();
    assert!(stats.contains("entries  13"), "{stats}");
    let victim = walk(&cache.join("v1/objects")).pop().unwrap();
    std::fs::write(&victim, b"garbage").unwrap();
    let v = ras()
        .args(["cache", "verify", "--cache-dir"])
        .arg(&cache)
        .output()
        .unwrap();
    assert_eq!(v.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&v.stdout).contains("1 corrupt"));
    let gc = String::from_utf8(
        ok(ras()
            .args(["cache", "gc", "--cache-dir"])
            .arg(&cache)
            .output()
            .unwrap())
        .stdout,
    )
    .unwrap();
    assert!(gc.contains("entries"), "{gc}");
    ok(ras()
        .args(["cache", "verify", "--cache-dir"])
        .arg(&cache)
        .output()
        .unwrap());
    ok(ras()
        .args(["cache", "clear", "--cache-dir"])
        .arg(&cache)
        .output()
        .unwrap());
    let stats = String::from_utf8(
        ok(ras()
            .args(["cache", "stats", "--cache-dir"])
            .arg(&cache)
            .output()
            .unwrap())
        .stdout,
    )
    .unwrap();
    assert!(stats.contains("entries  0"), "{stats}");
}

#[test]
fn help_teaches_the_concepts() {
    let help = String::from_utf8(ok(ras().arg("--help").output().unwrap()).stdout).unwrap();
    for word in ["GRAPH", "PORTS", "CACHED", "BACKENDS", "ras graph check"] {
        assert!(help.contains(word), "--help lacks {word}:\n{help}");
    }
    let run_help =
        String::from_utf8(ok(ras().args(["run", "--help"]).output().unwrap()).stdout).unwrap();
    assert!(
        run_help.contains("--set keyframes.k=30") && run_help.contains("Exit codes"),
        "{run_help}"
    );
}

#[test]
fn inputs_are_bound_and_checked() {
    let t = tempfile::tempdir().unwrap();
    let g = t.path().join("g.yaml");
    std::fs::write(&g, "version: 1\ninputs: { x: Scalar }\nnodes:\n  d: { type: debug.delay, inputs: { x: $x }, params: { ms: 0 } }\noutputs: { y: d.out }\n").unwrap();
    let out = t.path().join("o");
    ok(ras()
        .arg("run")
        .arg(&g)
        .arg("-o")
        .arg(&out)
        .arg("--no-cache")
        .args(["--input", "x=2.5"])
        .output()
        .unwrap());
    assert_eq!(
        std::fs::read_to_string(out.join("y.json")).unwrap().trim(),
        "2.5"
    );
    let missing = ras()
        .arg("run")
        .arg(&g)
        .arg("-o")
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        String::from_utf8_lossy(&missing.stderr).contains("graph input `x` (Scalar) was not given")
    );
    let bad = ras()
        .arg("run")
        .arg(&g)
        .arg("-o")
        .arg(&out)
        .args(["-i", "x=abc"])
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&bad.stderr).contains("is not a number"));
}

/// `ras models check` on a config of real backends, pointed at the project's generated ONNX
/// fixtures (each in a public exporter's layout) and its SAM 3D service in `--fake` mode.
#[test]
fn models_check_loads_every_configured_backend_and_names_what_fails() {
    let t = tempfile::tempdir().unwrap();
    common::onnx_fixtures(&t.path().join("fx"));
    let svc = common::FakeSam3d::start();
    let port = &svc.port;
    let config = |segment_dir: &str| {
        format!(
            "backends:\n  geometry: {{ backend: vggt-onnx, model: fx/vggt_community.onnx }}\n  segment: {{ backend: sam3-onnx, dir: {segment_dir} }}\n  match: {{ backend: mast3r-onnx, model: fx/mast3r_community.onnx }}\n  asset: {{ backend: sam3d-http, url: \"http://127.0.0.1:{port}\" }}\n  vlm: {{ backend: sim }}\n"
        )
    };
    let good = t.path().join("good.yaml");
    std::fs::write(&good, config("fx/sam3-transformers")).unwrap();
    let out = ras()
        .args(["models", "check", "--config"])
        .arg(&good)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(
        text.lines().filter(|l| l.starts_with("ok")).count(),
        5,
        "{text}"
    );
    assert!(
        text.contains("vision-encoder.onnx + text-encoder.onnx + geo-encoder-mask-decoder.onnx")
            && text.contains("adapter fake"),
        "{text}"
    );
    let bad = t.path().join("bad.yaml");
    std::fs::write(&bad, config("fx/no-such-export")).unwrap();
    let out = ras()
        .args(["models", "check", "--config"])
        .arg(&bad)
        .output()
        .unwrap();
    drop(svc);
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    assert_eq!(out.status.code(), Some(1), "{text}");
    let fail: Vec<&str> = text.lines().filter(|l| l.starts_with("FAIL")).collect();
    assert!(
        fail.len() == 1 && fail[0].contains("segment") && fail[0].contains("no-such-export"),
        "{text}"
    );
}
