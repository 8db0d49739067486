//! `iterate` scopes: order, loop-carried state, keep/stop, typing, caching, and objects
//! iterating concurrently inside a `map`.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::Duration;

use ras_engine::cache::Cache;
use ras_engine::config::Resources;
use ras_engine::exec::{Executor, RunOptions, RunResult};
use ras_engine::graph::{load_graph_str, Overrides, ValidationErrors};
use ras_engine::report::{NodeStatus, RunStatus};
use ras_engine::{
    Config, Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs, ParamKind,
    PortType, Registry, Value,
};

type Run = dyn Fn(&NodeContext<'_>, &NodeInputs) -> Result<NodeOutputs, NodeError> + Send + Sync;

/// A test node type whose behaviour is a closure.
struct Closure(NodeManifest, Box<Run>);

impl Node for Closure {
    fn manifest(&self) -> &NodeManifest {
        &self.0
    }
    fn run(&self, ctx: &NodeContext<'_>, inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        (self.1)(ctx, inputs)
    }
}

fn scalar(inputs: &NodeInputs, port: &str) -> f64 {
    inputs
        .get_opt(port)
        .and_then(Value::as_scalar)
        .unwrap_or(0.0)
}

fn float() -> ParamKind {
    ParamKind::Float {
        min: None,
        max: None,
    }
}

/// How many times `t.add` ran (to tell cache hits from recomputation).
#[derive(Default)]
struct Counters {
    add: AtomicUsize,
}

fn registry(counters: Arc<Counters>) -> Registry {
    let mut r = Registry::new();
    let j = |x: f64| Some(serde_json::json!(x));
    r.builtin(
        Closure(
            NodeManifest::new("t.add", "1", "a + b + k")
                .input("a", PortType::Scalar, "")
                .optional_input("b", PortType::Scalar, "")
                .param("k", float(), j(0.0), "")
                .output("out", PortType::Scalar, ""),
            Box::new(move |ctx, i| {
                counters.add.fetch_add(1, Ordering::SeqCst);
                Ok(NodeOutputs::new().with(
                    "out",
                    Value::scalar(scalar(i, "a") + scalar(i, "b") + ctx.params.f64("k")?),
                ))
            }),
        ),
        "t",
    );
    r.builtin(
        Closure(
            NodeManifest::new("t.const", "1", "a number")
                .param("value", float(), j(0.0), "")
                .output("out", PortType::Scalar, ""),
            Box::new(|ctx, _| {
                Ok(NodeOutputs::new().with("out", Value::scalar(ctx.params.f64("value")?)))
            }),
        ),
        "t",
    );
    r.builtin(
        Closure(
            NodeManifest::new("t.score", "1", "-(x - peak)^2")
                .input("x", PortType::Scalar, "")
                .param("peak", float(), j(3.0), "")
                .output("out", PortType::Scalar, ""),
            Box::new(|ctx, i| {
                let d = scalar(i, "x") - ctx.params.f64("peak")?;
                Ok(NodeOutputs::new().with("out", Value::scalar(-d * d)))
            }),
        ),
        "t",
    );
    r.builtin(
        Closure(
            NodeManifest::new("t.ge", "1", "1 if x >= limit")
                .input("x", PortType::Scalar, "")
                .param("limit", float(), j(0.0), "")
                .output("out", PortType::Scalar, ""),
            Box::new(|ctx, i| {
                let hit = scalar(i, "x") >= ctx.params.f64("limit")?;
                Ok(NodeOutputs::new().with("out", Value::scalar(hit as u8 as f64)))
            }),
        ),
        "t",
    );
    r.builtin(
        Closure(
            NodeManifest::new("t.text", "1", "a text")
                .optional_input("x", PortType::Scalar, "")
                .output("out", PortType::Text, ""),
            Box::new(|_, _| Ok(NodeOutputs::new().with("out", Value::text("hi")))),
        ),
        "t",
    );
    r.builtin(
        Closure(
            NodeManifest::new("t.list", "1", "[0, 10, 20]").output(
                "out",
                PortType::list_of(PortType::Scalar),
                "",
            ),
            Box::new(|_, _| {
                Ok(NodeOutputs::new().with(
                    "out",
                    Value::list(
                        PortType::Scalar,
                        vec![Value::scalar(0.0), Value::scalar(10.0), Value::scalar(20.0)],
                    ),
                ))
            }),
        ),
        "t",
    );
    r.builtin(
        Closure(
            NodeManifest::new("t.degrade", "1", "x, marked as a fallback")
                .input("x", PortType::Scalar, "")
                .output("out", PortType::Scalar, ""),
            Box::new(|_, i| {
                Ok(NodeOutputs::new()
                    .with("out", Value::scalar(scalar(i, "x")))
                    .degrade("test fallback"))
            }),
        ),
        "t",
    );
    // Two-party barrier: passes only once a second instance is running at the same time.
    let barrier: Arc<(Mutex<usize>, Condvar)> = Arc::default();
    r.builtin(
        Closure(
            NodeManifest::new("t.barrier", "1", "x, once a second instance is running")
                .input("x", PortType::Scalar, "")
                .output("out", PortType::Scalar, ""),
            Box::new(move |_, i| {
                let (lock, cv) = &*barrier;
                let mut n = lock.lock().unwrap();
                *n += 1;
                cv.notify_all();
                let (n, t) = cv
                    .wait_timeout_while(n, Duration::from_secs(10), |n| *n < 2)
                    .unwrap();
                if t.timed_out() {
                    return Err(NodeError::failed(format!("only {} running at once", *n)));
                }
                Ok(NodeOutputs::new().with("out", Value::scalar(scalar(i, "x"))))
            }),
        ),
        "t",
    );
    r
}

fn plan(src: &str, counters: &Arc<Counters>) -> Result<ras_engine::Plan, ValidationErrors> {
    load_graph_str(
        src,
        Path::new("iter.yaml"),
        &registry(counters.clone()),
        &Overrides::default(),
    )
}

fn run(src: &str, cache: Option<&Path>) -> (RunResult, Arc<Counters>) {
    let counters = Arc::new(Counters::default());
    let p = plan(src, &counters).unwrap_or_else(|e| panic!("{e}"));
    let config = Config {
        resources: Resources {
            cpu: 4,
            ..Resources::default()
        },
        ..Config::default()
    };
    let exec = Executor::new(RunOptions {
        config,
        cache: cache.map(|d| Arc::new(Cache::open(d).unwrap())),
        progress: None,
        scratch: std::env::temp_dir().join("ras-iterate-test"),
    })
    .unwrap();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    let r = rt.block_on(exec.run(&p, BTreeMap::new())).unwrap();
    (r, counters)
}

fn num(r: &RunResult, out: &str) -> f64 {
    r.outputs[out].as_scalar().unwrap()
}

fn nums(r: &RunResult, out: &str) -> Vec<f64> {
    r.outputs[out]
        .items
        .iter()
        .map(|v| v.as_scalar().unwrap())
        .collect()
}

fn scope_status(r: &RunResult) -> NodeStatus {
    r.report
        .nodes
        .iter()
        .find(|n| n.id == "loop")
        .map(|n| n.status)
        .expect("the scope has a record")
}

const COUNT: &str = "version: 1
params: { k: 4 }
nodes:
  zero: { type: t.const, params: { value: 0 } }
  step: { type: t.const, params: { value: 1 } }
  loop:
    iterate: { times: $k }
    state: { x: zero.out }
    nodes:
      inc: { type: t.add, inputs: { a: $x, b: step.out } }
    next: { x: inc.out }
outputs: { x: loop.x, h: loop.x_history }
";

#[test]
fn each_iteration_reads_the_previous_state_in_order() {
    let (r, c) = run(COUNT, None);
    assert_eq!(r.report.status, RunStatus::Ok);
    assert_eq!(num(&r, "x"), 4.0);
    assert_eq!(nums(&r, "h"), vec![0.0, 1.0, 2.0, 3.0, 4.0]);
    assert_eq!(c.add.load(Ordering::SeqCst), 4);
}

#[test]
fn zero_iterations_keep_the_initial_state() {
    let src = COUNT.replace("params: { k: 4 }", "params: { k: 0 }");
    let (r, c) = run(&src, None);
    assert_eq!(num(&r, "x"), 0.0);
    assert_eq!(nums(&r, "h"), vec![0.0]);
    assert_eq!(c.add.load(Ordering::SeqCst), 0);
}

#[test]
fn the_iteration_index_is_an_element() {
    let src = "version: 1
nodes:
  zero: { type: t.const, params: { value: 0 } }
  loop:
    iterate: { times: 4 }
    as: i
    state: { x: zero.out }
    nodes:
      inc: { type: t.add, inputs: { a: $x, b: $i }, params: { k: 1 } }
    next: { x: inc.out }
outputs: { h: loop.x_history }
";
    let (r, _) = run(src, None);
    // x(i+1) = x(i) + i + 1
    assert_eq!(nums(&r, "h"), vec![0.0, 1.0, 3.0, 6.0, 10.0]);
}

const BEST: &str = "version: 1
nodes:
  zero: { type: t.const, params: { value: 0 } }
  score0: { type: t.score, inputs: { x: zero.out }, params: { peak: 3 } }
  loop:
    iterate: { times: 6, keep: best_by(score) }
    state: { x: zero.out, score: score0.out }
    nodes:
      inc: { type: t.add, inputs: { a: $x }, params: { k: 1 } }
      score: { type: t.score, inputs: { x: inc.out }, params: { peak: 3 } }
    next: { x: inc.out, score: score.out }
outputs: { x: loop.x, score: loop.score, h: loop.x_history, s: loop.score_history }
";

#[test]
fn best_by_keeps_the_best_state_including_the_initial_one() {
    let (r, _) = run(BEST, None);
    assert_eq!(num(&r, "x"), 3.0);
    assert_eq!(num(&r, "score"), 0.0);
    assert_eq!(nums(&r, "h"), vec![0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
    assert_eq!(nums(&r, "s")[3], 0.0);
    // A peak below the start: every iteration is worse, the initial state is kept.
    let (r, _) = run(&BEST.replace("peak: 3", "peak: -2"), None);
    assert_eq!(num(&r, "x"), 0.0);
}

#[test]
fn ties_keep_the_earliest_state() {
    // x = 0, 1, 2, ...: scores -(x-1.5)^2 tie between x = 1 and x = 2.
    let (r, _) = run(&BEST.replace("peak: 3", "peak: 1.5"), None);
    assert_eq!(num(&r, "x"), 1.0);
}

#[test]
fn stop_ends_the_loop_and_discards_that_iteration() {
    let src = "version: 1
nodes:
  zero: { type: t.const, params: { value: 0 } }
  loop:
    iterate: { times: 10, stop: done.out }
    state: { x: zero.out }
    nodes:
      inc: { type: t.add, inputs: { a: $x }, params: { k: 1 } }
      done: { type: t.ge, inputs: { x: inc.out }, params: { limit: 3 } }
    next: { x: inc.out }
outputs: { x: loop.x, h: loop.x_history }
";
    let (r, c) = run(src, None);
    assert_eq!(nums(&r, "h"), vec![0.0, 1.0, 2.0]);
    assert_eq!(num(&r, "x"), 2.0);
    assert_eq!(c.add.load(Ordering::SeqCst), 3);
}

#[test]
fn body_nodes_that_neither_next_nor_stop_reads_are_not_run() {
    // `unused` (and `feeds_unused`, which only it reads) are what an overlay leaves behind when
    // it replaces a node by one that reads other inputs: they stay in the graph, unread.
    let src = "version: 1
nodes:
  zero: { type: t.const, params: { value: 0 } }
  loop:
    iterate: { times: 3 }
    state: { x: zero.out }
    nodes:
      feeds_unused: { type: t.add, inputs: { a: $x }, params: { k: 100 } }
      unused: { type: t.add, inputs: { a: feeds_unused.out } }
      inc: { type: t.const, params: { value: 7 } }
    next: { x: inc.out }
outputs: { x: loop.x }
";
    let (r, c) = run(src, None);
    assert_eq!(r.report.status, RunStatus::Ok);
    assert_eq!(num(&r, "x"), 7.0);
    assert_eq!(c.add.load(Ordering::SeqCst), 0, "an unread node ran");
    assert!(
        r.report.nodes.iter().all(|n| !n.id.contains("unused")),
        "{:?}",
        r.report.nodes.iter().map(|n| &n.id).collect::<Vec<_>>()
    );
    let shown = plan(src, &Arc::default()).unwrap().to_text();
    for n in ["feeds_unused", "unused"] {
        assert!(
            shown.contains(&format!("({n} is unused: ")),
            "{n} not marked: {shown}"
        );
    }
    assert!(!shown.contains("(inc is unused"), "{shown}");
}

#[test]
fn the_scope_is_cached_as_a_whole_and_inner_iterations_are_not() {
    let dir = tempfile::tempdir().unwrap();
    let (r1, c1) = run(COUNT, Some(dir.path()));
    assert_eq!(c1.add.load(Ordering::SeqCst), 4);
    assert_eq!(scope_status(&r1), NodeStatus::Computed);
    let inner: Vec<_> = r1
        .report
        .nodes
        .iter()
        .filter(|n| n.id == "loop/inc")
        .collect();
    assert_eq!(inner.len(), 4);
    assert!(inner.iter().all(|n| n.status == NodeStatus::Computed));
    // Second run: one hit for the scope, nothing inside runs.
    let (r2, c2) = run(COUNT, Some(dir.path()));
    assert_eq!(scope_status(&r2), NodeStatus::Cached);
    assert_eq!(c2.add.load(Ordering::SeqCst), 0);
    assert_eq!(nums(&r2, "h"), nums(&r1, "h"));
    // A value the body reads from outside changes: the scope recomputes.
    let (r3, c3) = run(
        &COUNT.replace(
            "step: { type: t.const, params: { value: 1 } }",
            "step: { type: t.const, params: { value: 2 } }",
        ),
        Some(dir.path()),
    );
    assert_eq!(scope_status(&r3), NodeStatus::Computed);
    assert_eq!(c3.add.load(Ordering::SeqCst), 4);
    assert_eq!(num(&r3, "x"), 8.0);
    // So does a param of an inner node, and the number of iterations.
    let (r4, _) = run(
        &COUNT.replace("b: step.out } }", "b: step.out }, params: { k: 1 } }"),
        Some(dir.path()),
    );
    assert_eq!(scope_status(&r4), NodeStatus::Computed);
    assert_eq!(num(&r4, "x"), 8.0);
    let (r5, _) = run(&COUNT.replace("k: 4", "k: 5"), Some(dir.path()));
    assert_eq!(scope_status(&r5), NodeStatus::Computed);
    assert_eq!(num(&r5, "x"), 5.0);
}

#[test]
fn inner_nodes_are_cached_one_by_one_only_when_asked() {
    let dir = tempfile::tempdir().unwrap();
    let asked = COUNT.replace(
        "iterate: { times: $k }",
        "iterate: { times: $k, cache_iterations: true }",
    );
    run(&asked, Some(dir.path()));
    // A change only the scope's key sees (an index name nothing reads): the scope
    // recomputes, its inner nodes hit.
    let unused_index = |s: &str| {
        s.replace(
            "    state: { x: zero.out }",
            "    as: unused\n    state: { x: zero.out }",
        )
    };
    let (r, c) = run(&unused_index(&asked), Some(dir.path()));
    assert_eq!(scope_status(&r), NodeStatus::Computed);
    assert_eq!(c.add.load(Ordering::SeqCst), 0, "inner nodes were hits");
    // Without asking, the same change recomputes every inner node.
    let dir = tempfile::tempdir().unwrap();
    run(COUNT, Some(dir.path()));
    let (r, c) = run(&unused_index(COUNT), Some(dir.path()));
    assert_eq!(scope_status(&r), NodeStatus::Computed);
    assert_eq!(c.add.load(Ordering::SeqCst), 4);
}

#[test]
fn a_degraded_inner_node_keeps_the_scope_out_of_the_cache() {
    let dir = tempfile::tempdir().unwrap();
    let src = "version: 1
nodes:
  zero: { type: t.const, params: { value: 0 } }
  loop:
    iterate: { times: 2 }
    state: { x: zero.out }
    nodes:
      inc: { type: t.add, inputs: { a: $x }, params: { k: 1 } }
      fb: { type: t.degrade, inputs: { x: inc.out } }
    next: { x: fb.out }
outputs: { x: loop.x }
";
    let (r1, _) = run(src, Some(dir.path()));
    assert_eq!(r1.report.status, RunStatus::Degraded);
    assert_eq!(num(&r1, "x"), 2.0);
    let (r2, c2) = run(src, Some(dir.path()));
    assert_eq!(scope_status(&r2), NodeStatus::Degraded);
    assert_eq!(c2.add.load(Ordering::SeqCst), 2, "recomputed, not a hit");
}

#[test]
fn objects_iterate_concurrently_inside_a_map() {
    // The barrier in the body passes only when two elements are inside an iteration at once.
    let src = "version: 1
nodes:
  items: { type: t.list }
  objects:
    map: items.out
    as: item
    nodes:
      loop:
        iterate: { times: 1 }
        state: { x: $item }
        nodes:
          wait: { type: t.barrier, inputs: { x: $x } }
          inc: { type: t.add, inputs: { a: wait.out }, params: { k: 1 } }
        next: { x: inc.out }
    outputs: { x: loop.x }
outputs: { xs: objects.x }
";
    let (r, _) = run(src, None);
    assert_eq!(r.report.status, RunStatus::Ok, "{:?}", r.report.nodes);
    assert_eq!(nums(&r, "xs"), vec![1.0, 11.0, 21.0]);
}

fn errors(src: &str) -> Vec<String> {
    let c = Arc::new(Counters::default());
    match plan(src, &c) {
        Ok(_) => panic!("expected errors for:\n{src}"),
        Err(e) => e.0.iter().map(|e| e.to_string()).collect(),
    }
}

#[test]
fn the_loop_carried_state_is_typed_like_a_port() {
    let src = COUNT.replace(
        "    next: { x: inc.out }",
        "      txt: { type: t.text, inputs: { x: inc.out } }\n    next: { x: txt.out }",
    );
    let e = errors(&src);
    assert!(
        e.iter().any(|m| m.contains("iter.yaml:12")
            && m.contains("node `loop`, port `x`")
            && m.contains("expects Scalar, but `txt.out` is Text")),
        "{e:?}"
    );
    // Inside the body the state has its type: a Text state cannot feed a Scalar port.
    let src = "version: 1
nodes:
  t0: { type: t.text }
  loop:
    iterate: { times: 1 }
    state: { s: t0.out }
    nodes:
      inc: { type: t.add, inputs: { a: $s } }
      txt: { type: t.text, inputs: { x: inc.out } }
    next: { s: txt.out }
";
    let e = errors(src);
    assert!(
        e.iter().any(|m| m.contains("node `loop/inc`, port `a`")
            && m.contains("expects Scalar, but `$s` is Text")),
        "{e:?}"
    );
}

#[test]
fn bad_iterate_scopes_are_clear_errors() {
    let cases: &[(&str, &str, &str)] = &[
        (
            "next: { x: inc.out }",
            "next: { }",
            "state `x` has no `next`",
        ),
        (
            "next: { x: inc.out }",
            "next: { x: zero.out }",
            "must name a node inside the iterate scope",
        ),
        (
            "next: { x: inc.out }",
            "next: { x: inc.out, y: inc.out }",
            "`next.y` names no state",
        ),
        (
            "iterate: { times: $k }",
            "iterate: { times: $nope }",
            "`$nope` names no graph param",
        ),
        (
            "iterate: { times: $k }",
            "iterate: { times: -1 }",
            "`times` must be an integer",
        ),
        (
            "iterate: { times: $k }",
            "iterate: { times: $k, keep: best_by(y) }",
            "`best_by(y)` names no state",
        ),
        (
            "iterate: { times: $k }",
            "iterate: { times: $k, keep: worst }",
            "`keep` is `last` or `best_by(STATE)`",
        ),
        (
            "iterate: { times: $k }",
            "iterate: { times: $k, stop: zero.out }",
            "`stop: zero.out` must name a node inside",
        ),
        (
            "iterate: { times: $k }",
            "iterate: { times: $k, bogus: 1 }",
            "unknown field `bogus`",
        ),
    ];
    for (from, to, want) in cases {
        let src = COUNT.replace(from, to);
        assert_ne!(src, COUNT);
        let e = errors(&src);
        assert!(
            e.iter()
                .any(|m| m.contains(want) && m.contains("iter.yaml")),
            "{to}: {e:?}"
        );
    }
    let e = errors(&COUNT.replace("    state: { x: zero.out }\n", ""));
    assert!(e.iter().any(|m| m.contains("needs `state`")), "{e:?}");
    let src = "version: 1
nodes:
  zero: { type: t.const }
  loop:
    iterate: { times: 2, stop: txt.out }
    state: { x: zero.out }
    nodes:
      inc: { type: t.add, inputs: { a: $x } }
      txt: { type: t.text }
    next: { x: inc.out }
";
    let e = errors(src);
    assert!(
        e.iter()
            .any(|m| m.contains("port `stop`") && m.contains("expects Scalar")),
        "{e:?}"
    );
}

#[test]
fn plans_show_the_scope_with_its_body() {
    let c = Arc::new(Counters::default());
    let p = plan(BEST, &c).unwrap();
    let dot = p.to_dot();
    assert!(dot.contains("subgraph \"cluster_loop\""), "{dot}");
    assert!(
        dot.contains("iterate loop x6, keep best_by(score)"),
        "{dot}"
    );
    assert!(
        dot.contains("\"loop/inc\"") && dot.contains("\"loop/score\""),
        "{dot}"
    );
    assert!(dot.contains("\"loop/$x\""), "{dot}");
    let text = p.to_text();
    assert!(
        text.contains("loop [iterate x6, keep best_by(score)]"),
        "{text}"
    );
    assert_eq!(p.task_count(), 4);
}
