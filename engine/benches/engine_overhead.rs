//! Engine overhead: what the scheduler, hashing and cache cost per node, apart from the work the
//! nodes themselves do.
//!
//! - `per_node/*`: a graph of 100 trivial nodes (a chain of 50 plus 50 independent ones) run
//!   cold (empty cache: keys, hashing, object and entry writes), warm (every node a verified
//!   hit) and uncached (`--no-cache`: pure scheduling). Divide the time by 100 for per-node cost;
//!   target < 1 ms.
//! - `iterate/*`: an `iterate` scope of 100 iterations whose body is one trivial node, or a
//!   chain of three (the shape of Stage 4's match → solve → score), run uncached. Divide by 100
//!   for the engine's cost per iteration (instantiating the body, passing the state, the
//!   scope's bookkeeping); target < 1 ms.
//! - `hash/*`: BLAKE3 over a tensor value's wire encoding, reported as bytes/s by criterion;
//!   target >= 1 GB/s on one core.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use ras_engine::cache::Cache;
use ras_engine::exec::{Executor, RunOptions};
use ras_engine::graph::{load_graph_str, Overrides};
use ras_engine::hash::hash_value;
use ras_engine::{
    Config, Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs, PortType,
    Registry, Value,
};

struct Inc(NodeManifest);

impl Node for Inc {
    fn manifest(&self) -> &NodeManifest {
        &self.0
    }
    fn run(&self, _ctx: &NodeContext<'_>, inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        let x = inputs
            .get_opt("x")
            .and_then(Value::as_scalar)
            .unwrap_or(0.0);
        Ok(NodeOutputs::new().with("out", Value::scalar(x + 1.0)))
    }
}

fn registry() -> Registry {
    let mut r = Registry::new();
    r.builtin(
        Inc(NodeManifest::new("bench.inc", "1", "x + 1")
            .optional_input("x", PortType::Scalar, "")
            .output("out", PortType::Scalar, "")),
        "bench",
    );
    r
}

fn graph_text() -> String {
    let mut s = String::from("version: 1\nnodes:\n  n0: { type: bench.inc }\n");
    for i in 1..50 {
        s.push_str(&format!(
            "  n{i}: {{ type: bench.inc, inputs: {{ x: n{}.out }} }}\n",
            i - 1
        ));
    }
    for i in 0..50 {
        s.push_str(&format!("  free{i}: {{ type: bench.inc }}\n"));
    }
    s
}

fn bench_per_node(c: &mut Criterion) {
    let reg = registry();
    let plan = load_graph_str(
        &graph_text(),
        Path::new("bench.yaml"),
        &reg,
        &Overrides::default(),
    )
    .unwrap();
    assert_eq!(plan.task_count(), 100);
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    let scratch = std::env::temp_dir().join("ras-bench-scratch");
    let exec_with = |cache: Option<Arc<Cache>>| {
        Executor::new(RunOptions {
            config: Config::default(),
            cache,
            progress: None,
            scratch: scratch.clone(),
        })
        .unwrap()
    };
    let mut g = c.benchmark_group("per_node");
    g.sample_size(20);
    g.bench_function("uncached_100_nodes", |b| {
        let exec = exec_with(None);
        b.iter(|| rt.block_on(exec.run(&plan, BTreeMap::new())).unwrap())
    });
    g.bench_function("cold_cache_100_nodes", |b| {
        b.iter_batched(
            || {
                let dir = tempfile::tempdir().unwrap();
                let cache = Arc::new(Cache::open(dir.path()).unwrap());
                (dir, exec_with(Some(cache)))
            },
            |(dir, exec)| {
                rt.block_on(exec.run(&plan, BTreeMap::new())).unwrap();
                dir
            },
            BatchSize::PerIteration,
        )
    });
    let dir = tempfile::tempdir().unwrap();
    let warm = exec_with(Some(Arc::new(Cache::open(dir.path()).unwrap())));
    rt.block_on(warm.run(&plan, BTreeMap::new())).unwrap();
    g.bench_function("warm_cache_100_nodes", |b| {
        b.iter(|| rt.block_on(warm.run(&plan, BTreeMap::new())).unwrap())
    });
    g.finish();
}

fn iterate_text(body: usize) -> String {
    let mut s = String::from(
        "version: 1\nnodes:\n  zero: { type: bench.inc }\n  loop:\n    iterate: { times: 100 }\n    state: { x: zero.out }\n    nodes:\n      b0: { type: bench.inc, inputs: { x: $x } }\n",
    );
    for i in 1..body {
        s.push_str(&format!(
            "      b{i}: {{ type: bench.inc, inputs: {{ x: b{}.out }} }}\n",
            i - 1
        ));
    }
    s.push_str(&format!(
        "    next: {{ x: b{}.out }}\noutputs: {{ x: loop.x }}\n",
        body - 1
    ));
    s
}

fn bench_iterate(c: &mut Criterion) {
    let reg = registry();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    let exec = Executor::new(RunOptions {
        config: Config::default(),
        cache: None,
        progress: None,
        scratch: std::env::temp_dir().join("ras-bench-scratch"),
    })
    .unwrap();
    let mut g = c.benchmark_group("iterate");
    g.sample_size(20);
    for body in [1usize, 3] {
        let plan = load_graph_str(
            &iterate_text(body),
            Path::new("bench.yaml"),
            &reg,
            &Overrides::default(),
        )
        .unwrap();
        let out = rt.block_on(exec.run(&plan, BTreeMap::new())).unwrap();
        // 1 for `zero`, then + body per iteration.
        assert_eq!(
            out.outputs["x"].as_scalar(),
            Some(1.0 + 100.0 * body as f64)
        );
        g.bench_function(format!("100_iterations_body_{body}"), |b| {
            b.iter(|| rt.block_on(exec.run(&plan, BTreeMap::new())).unwrap())
        });
    }
    g.finish();
}

fn bench_hash(c: &mut Criterion) {
    let mut g = c.benchmark_group("hash");
    g.sample_size(10);
    for mib in [1usize, 64, 256] {
        let mut v = Value::json(PortType::DepthMaps, serde_json::json!({"frames": 1}));
        v.push_blob(vec![7u8; mib << 20]);
        g.throughput(Throughput::Bytes((mib << 20) as u64));
        g.bench_function(format!("blake3_{mib}MiB"), |b| b.iter(|| hash_value(&v)));
    }
    g.finish();
}

criterion_group!(benches, bench_per_node, bench_iterate, bench_hash);
criterion_main!(benches);
