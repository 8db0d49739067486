//! Scheduler and cache behaviour, through the engine's library API.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use ras_engine::cache::Cache;
use ras_engine::config::OnFailure;
use ras_engine::exec::{Executor, RunOptions, RunResult};
use ras_engine::graph::{load_graph_str, Overrides};
use ras_engine::report::{NodeStatus, RunStatus};
use ras_engine::{
    Config, Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs, PortType,
    Registry, Value,
};

/// Waits at a shared two-party barrier (with a timeout, so a sequential scheduler fails the
/// test instead of hanging it). Both instances can only pass if they run at the same time.
struct BarrierNode {
    manifest: NodeManifest,
    barrier: Arc<(std::sync::Mutex<usize>, std::sync::Condvar)>,
}

impl Node for BarrierNode {
    fn manifest(&self) -> &NodeManifest {
        &self.manifest
    }

    fn run(&self, ctx: &NodeContext<'_>, _inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        let (lock, cv) = &*self.barrier;
        let mut arrived = lock.lock().unwrap();
        *arrived += 1;
        cv.notify_all();
        let wait = Duration::from_millis(ctx.params.i64("timeout_ms")? as u64);
        let (arrived, timeout) = cv.wait_timeout_while(arrived, wait, |n| *n < 2).unwrap();
        if timeout.timed_out() {
            return Err(NodeError::failed(format!(
                "only {} of 2 barrier nodes were running at once",
                *arrived
            )));
        }
        Ok(NodeOutputs::new().with("out", Value::scalar(ctx.params.f64("value")?)))
    }
}

fn registry() -> Registry {
    let mut r = ras_engine::debug::registry();
    let manifest = NodeManifest::new("test.barrier", "1", "two must run at once")
        .output("out", PortType::Scalar, "value")
        .param(
            "value",
            ras_engine::ParamKind::Float {
                min: None,
                max: None,
            },
            Some(serde_json::json!(1.0)),
            "",
        )
        .param(
            "timeout_ms",
            ras_engine::ParamKind::Int {
                min: Some(0),
                max: None,
            },
            Some(serde_json::json!(20_000)),
            "",
        );
    r.builtin(
        BarrierNode {
            manifest,
            barrier: Arc::new(Default::default()),
        },
        "test",
    );
    r
}

struct Harness {
    _dir: tempfile::TempDir,
    cache_dir: PathBuf,
    reg: Registry,
    config: Config,
}

impl Harness {
    fn new() -> Harness {
        let dir = tempfile::tempdir().unwrap();
        let cache_dir = dir.path().join("cache");
        Harness {
            _dir: dir,
            cache_dir,
            reg: registry(),
            config: Config::default(),
        }
    }

    fn cache(&self) -> Cache {
        Cache::open(&self.cache_dir).unwrap()
    }

    fn run(&self, src: &str, sets: &[(&str, serde_json::Value)]) -> RunResult {
        let ov = Overrides(
            sets.iter()
                .map(|(k, v)| (k.to_string(), v.clone()))
                .collect(),
        );
        let plan = load_graph_str(src, Path::new("test.yaml"), &self.reg, &ov)
            .unwrap_or_else(|e| panic!("{e}"));
        let exec = Executor::new(RunOptions {
            config: self.config.clone(),
            cache: Some(Arc::new(self.cache())),
            progress: None,
            scratch: self._dir.path().join("scratch"),
        })
        .unwrap();
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()
            .unwrap();
        rt.block_on(exec.run(&plan, BTreeMap::new())).unwrap()
    }
}

fn statuses(r: &RunResult) -> BTreeMap<String, NodeStatus> {
    r.report
        .nodes
        .iter()
        .map(|n| {
            (
                format!(
                    "{}{}",
                    n.id,
                    n.object
                        .as_ref()
                        .map(|o| format!("#{o}"))
                        .unwrap_or_default()
                ),
                n.status,
            )
        })
        .collect()
}

const CHAIN: &str = "version: 1
nodes:
  a: { type: debug.constant, params: { value: 1.5 } }
  b: { type: debug.constant, params: { value: 2 } }
  sum: { type: debug.add, inputs: { a: a.out, b: b.out } }
  rounded: { type: debug.round, inputs: { x: sum.out }, params: { step: 1 } }
  after: { type: debug.delay, inputs: { x: rounded.out }, params: { ms: 0 } }
  side: { type: debug.delay, inputs: { x: a.out }, params: { ms: 0 } }
outputs: { result: after.out }
";

#[test]
fn unchanged_graph_is_fully_cached_on_rerun() {
    let h = Harness::new();
    let first = h.run(CHAIN, &[]);
    assert!(
        first
            .report
            .nodes
            .iter()
            .all(|n| n.status == NodeStatus::Computed),
        "{:?}",
        statuses(&first)
    );
    assert_eq!(first.outputs["result"].as_scalar(), Some(3.0));
    let second = h.run(CHAIN, &[]);
    assert_eq!(second.report.nodes.len(), 6);
    assert!(
        second
            .report
            .nodes
            .iter()
            .all(|n| n.status == NodeStatus::Cached),
        "{:?}",
        statuses(&second)
    );
    assert_eq!(second.outputs["result"].as_scalar(), Some(3.0));
}

#[test]
fn changing_a_param_recomputes_exactly_what_depends_on_it() {
    let h = Harness::new();
    h.run(CHAIN, &[]);
    let r = h.run(CHAIN, &[("b.value", serde_json::json!(5))]);
    let s = statuses(&r);
    use NodeStatus::*;
    let expected: BTreeMap<String, NodeStatus> = [
        ("a", Cached),
        ("b", Computed),
        ("sum", Computed),
        ("rounded", Computed),
        ("after", Computed),
        ("side", Cached),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    assert_eq!(s, expected);
    assert_eq!(r.outputs["result"].as_scalar(), Some(6.0));
}

#[test]
fn unchanged_output_stops_recomputation_below_it() {
    let h = Harness::new();
    h.run(CHAIN, &[]);
    // 1.5 + 2 = 3.5 and 1.7 + 2 = 3.7 both round to 3: `after` must not recompute.
    let r = h.run(CHAIN, &[("a.value", serde_json::json!(1.7))]);
    let s = statuses(&r);
    assert_eq!(s["a"], NodeStatus::Computed);
    assert_eq!(s["sum"], NodeStatus::Computed);
    assert_eq!(s["rounded"], NodeStatus::Computed);
    assert_eq!(s["after"], NodeStatus::Cached, "early cutoff: {s:?}");
    assert_eq!(s["side"], NodeStatus::Computed);
}

#[test]
fn a_corrupt_cache_object_is_detected_and_recomputed() {
    let h = Harness::new();
    h.run(CHAIN, &[]);
    let cache = h.cache();
    let objects = cache.object_files();
    assert!(!objects.is_empty());
    for p in &objects {
        let mut bytes = std::fs::read(p).unwrap();
        let n = bytes.len();
        bytes[n - 2] ^= 0x55;
        std::fs::write(p, bytes).unwrap();
    }
    let r = h.run(CHAIN, &[]);
    let s = statuses(&r);
    // Every object was damaged, so the sources and everything fed by unique values recompute.
    // (`side` and `after` may legitimately hit: their outputs equal values that upstream
    // nodes had just re-stored, and objects are shared by content.)
    for n in ["a", "b", "sum", "rounded"] {
        assert_eq!(s[n], NodeStatus::Computed, "{s:?}");
    }
    assert_eq!(r.report.status, RunStatus::Ok);
    assert_eq!(r.outputs["result"].as_scalar(), Some(3.0));
    assert!(
        h.cache().verify().corrupt.is_empty(),
        "recomputed objects replace the corrupt ones"
    );
    let third = h.run(CHAIN, &[]);
    assert!(third
        .report
        .nodes
        .iter()
        .all(|n| n.status == NodeStatus::Cached));
}

#[test]
fn independent_nodes_run_concurrently() {
    let h = Harness::new();
    let src = "version: 1\nnodes:\n  x: { type: test.barrier, params: { value: 1 } }\n  y: { type: test.barrier, params: { value: 2 } }\n  s: { type: debug.add, inputs: { a: x.out, b: y.out } }\noutputs: { s: s.out }\n";
    let r = h.run(src, &[]);
    assert_eq!(r.report.status, RunStatus::Ok, "{:?}", r.report.nodes);
    assert_eq!(r.outputs["s"].as_scalar(), Some(3.0));
}

#[test]
fn cpu_limit_of_one_serialises_and_the_barrier_notices() {
    // The converse of the test above: with one CPU slot the two barrier nodes cannot meet.
    let mut h = Harness::new();
    h.config.resources.cpu = 1;
    let src = "version: 1\nnodes:\n  x: { type: test.barrier, params: { value: 1, timeout_ms: 1000 } }\n  y: { type: test.barrier, params: { value: 2, timeout_ms: 1000 } }\n";
    let r = h.run(src, &[]);
    assert_eq!(r.report.status, RunStatus::Failed);
    assert!(r.report.nodes.iter().any(|n| n
        .error
        .as_deref()
        .is_some_and(|e| e.contains("only 1 of 2"))));
}

const FANOUT: &str = "version: 1
nodes:
  items: { type: debug.range, params: { n: 5 } }
  each:
    map: items.list
    as: item
    concurrency: 2
    nodes:
      check: { type: debug.fail_if, inputs: { x: $item }, params: { value: 3 } }
      twice: { type: debug.add, inputs: { a: check.out, b: check.out } }
    outputs: { value: twice.out }
  total: { type: debug.sum, inputs: { items: each.value } }
outputs: { total: total.out, values: each.value }
";

#[test]
fn one_failing_object_does_not_stop_the_others() {
    let h = Harness::new();
    let r = h.run(FANOUT, &[]);
    assert_eq!(r.report.status, RunStatus::Failed);
    let failed: Vec<_> = r
        .report
        .nodes
        .iter()
        .filter(|n| n.status == NodeStatus::Failed)
        .collect();
    assert_eq!(failed.len(), 1);
    assert_eq!(
        (failed[0].id.as_str(), failed[0].object.as_deref()),
        ("each/check", Some("3"))
    );
    let skipped: Vec<_> = r
        .report
        .nodes
        .iter()
        .filter(|n| n.status == NodeStatus::Skipped)
        .collect();
    assert_eq!(
        (
            skipped.len(),
            skipped[0].id.as_str(),
            skipped[0].object.as_deref()
        ),
        (1, "each/twice", Some("3"))
    );
    // 0, 1, 2, 4 doubled.
    assert_eq!(r.outputs["total"].as_scalar(), Some(14.0));
    let values: Vec<f64> = r.outputs["values"]
        .items
        .iter()
        .map(|v| v.as_scalar().unwrap())
        .collect();
    assert_eq!(values, [0.0, 2.0, 4.0, 8.0]);
}

#[test]
fn abort_policy_fails_the_map() {
    let mut h = Harness::new();
    h.config.objects.on_failure = OnFailure::Abort;
    let r = h.run(FANOUT, &[]);
    assert!(!r.outputs.contains_key("total"));
    assert!(r
        .report
        .nodes
        .iter()
        .any(|n| n.id == "total" && n.status == NodeStatus::Skipped));
}

#[test]
fn a_panicking_node_is_a_node_failure() {
    let h = Harness::new();
    let r = h.run("version: 1\nnodes:\n  a: { type: debug.constant }\n  p: { type: debug.panic, inputs: { x: a.out } }\n  ok: { type: debug.delay, inputs: { x: a.out }, params: { ms: 0 } }\noutputs: { ok: ok.out }\n", &[]);
    let p = r.report.nodes.iter().find(|n| n.id == "p").unwrap();
    assert_eq!(p.status, NodeStatus::Failed);
    assert!(
        p.error.as_deref().unwrap().contains("asked to panic"),
        "{:?}",
        p.error
    );
    assert!(r.outputs.contains_key("ok"));
}

#[test]
fn uncached_nodes_always_run() {
    let h = Harness::new();
    let src = "version: 1\nnodes:\n  a: { type: debug.constant }\n  d: { type: debug.delay, inputs: { x: a.out }, params: { ms: 0 }, cache: false }\n";
    h.run(src, &[]);
    let s = statuses(&h.run(src, &[]));
    assert_eq!((s["a"], s["d"]), (NodeStatus::Cached, NodeStatus::Computed));
}

#[test]
fn map_elements_are_cached_individually() {
    let h = Harness::new();
    h.run(FANOUT, &[]);
    let r = h.run(&FANOUT.replace("n: 5", "n: 6"), &[]);
    let s = statuses(&r);
    assert_eq!(s["items"], NodeStatus::Computed);
    for i in [0, 1, 2, 4] {
        assert_eq!(s[&format!("each/twice#{i}")], NodeStatus::Cached);
    }
    assert_eq!(s["each/twice#5"], NodeStatus::Computed);
    assert_eq!(r.outputs["total"].as_scalar(), Some(24.0));
}

#[test]
fn degraded_outputs_are_used_but_not_cached() {
    // `fb` falls back when its input is 4; `after` reads it. The run uses the fallback answer
    // and says so; the next run asks again instead of serving the fallback from the cache.
    const SRC: &str = "version: 1\nparams: { v: 4 }\nnodes:\n  a: { type: debug.constant, params: { value: $v } }\n  fb: { type: debug.fallback, inputs: { x: a.out }, params: { value: 4 } }\n  after: { type: debug.add, inputs: { a: fb.out, b: fb.out } }\noutputs: { r: after.out }\n";
    let h = Harness::new();
    let first = h.run(SRC, &[]);
    assert_eq!(first.report.status, RunStatus::Degraded);
    assert_eq!(first.outputs["r"].as_scalar(), Some(8.0));
    let s = statuses(&first);
    assert_eq!(s["fb"], NodeStatus::Degraded);
    let fb = first.report.nodes.iter().find(|n| n.id == "fb").unwrap();
    assert!(
        fb.error.as_deref().unwrap_or("").contains("fallback"),
        "{fb:?}"
    );
    let second = h.run(SRC, &[]);
    let s = statuses(&second);
    assert_eq!(s["a"], NodeStatus::Cached);
    assert_eq!(
        s["fb"],
        NodeStatus::Degraded,
        "a degraded result was served from cache"
    );
    // Its output did not change, so what reads it is a normal hit (early cutoff still works).
    assert_eq!(s["after"], NodeStatus::Cached);
    // Once the fallback is no longer needed, the real result is cached like any other.
    let third = h.run(SRC, &[("v", serde_json::json!(5))]);
    assert_eq!(third.report.status, RunStatus::Ok);
    let fourth = h.run(SRC, &[("v", serde_json::json!(5))]);
    assert!(statuses(&fourth).values().all(|s| *s == NodeStatus::Cached));
}
