//! `iterate` scopes: a body run once per iteration, in order, each time with the previous
//! iteration's state (paper Stage 4's render → match → lift → solve → score loop).
//!
//! Caching: the scope's result is one cache entry, keyed by the body's structure and every
//! inner task's static key (type, version, build, params, backend section and the digests of
//! its files: a matcher's model weights enter here), the initial state and every value the body
//! reads from outside. Inner nodes are not cached one by one (their inputs change every
//! iteration, so entries would only fill the cache) unless `cache_iterations: true`. A degraded
//! inner node makes the scope's result degraded: used, not cached.

use std::collections::{BTreeMap, HashMap, HashSet};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

use ras_plugin_api::Value;

use super::Env;
use super::{
    instantiate, load_entry, source_of, static_parts, EnvFlags, Failure, Inner, NodeResult,
    Resolved, Source,
};
use crate::cache::{ActionEntry, Cache};
use crate::graph::{Keep, PlanKind, PlanNode, Ref, Scope};
use crate::hash::{hash_bytes, KeyBuilder};
use crate::report::{NodeRecord, NodeStatus};
use crate::CACHE_SCHEMA_VERSION;

pub(super) struct IterSpec {
    pub path: String,
    pub node: PlanNode,
    pub object: Option<String>,
}

/// The record type name of an iterate scope in `run.json`.
const RECORD_TYPE: &str = "iterate";

pub(super) async fn run_iterate(
    inner: Arc<Inner>,
    spec: IterSpec,
    sources: Vec<(String, Source)>,
    env: Arc<Env>,
    inputs: Arc<HashMap<String, Resolved>>,
) -> NodeResult {
    let PlanKind::Iterate {
        times,
        keep,
        stop,
        index_name,
        state,
        next,
        scope,
        cache_iterations,
    } = &spec.node.kind
    else {
        unreachable!("run_iterate runs iterate scopes");
    };
    let record = |status: NodeStatus, seconds: f64, saved: Option<f64>, error: Option<String>| {
        inner.record(NodeRecord {
            id: spec.path.clone(),
            object: spec.object.clone(),
            type_name: RECORD_TYPE.into(),
            status,
            seconds,
            saved_seconds: saved,
            error,
        });
    };
    let fail = |message: String| {
        Arc::new(Failure {
            node: spec.path.clone(),
            object: spec.object.clone(),
            message,
        })
    };
    let mut initial: BTreeMap<String, Resolved> = BTreeMap::new();
    for (name, src) in sources {
        match src.get().await {
            Ok(r) => {
                initial.insert(name, r);
            }
            Err(upstream) => {
                record(
                    NodeStatus::Skipped,
                    0.0,
                    None,
                    Some(format!("upstream `{}` failed", upstream.node)),
                );
                return Err(upstream);
            }
        }
    }
    // Only what the next state and `stop` read runs (and enters the key).
    let scope = &scope.live_iterate_body(next, stop.as_ref());
    let start = Instant::now();
    // The key: structure and static keys of the body, initial state, everything read from
    // outside the body (awaited here; the body would wait for it anyway).
    let cache = if env.flags.no_cache {
        None
    } else {
        inner.cache.clone()
    };
    let key = if cache.is_some() {
        let mut key = KeyBuilder::new();
        key.field("schema", &CACHE_SCHEMA_VERSION.to_le_bytes())
            .field(
                "iterate",
                spec.path.rsplit('/').next().unwrap_or("").as_bytes(),
            );
        iterate_key(&inner, &spec.node, scope, &mut key);
        for (name, r) in &initial {
            key.field("state", name.as_bytes())
                .field("hash", &r.hash().0);
        }
        let mut ext = Vec::new();
        external_refs(scope, 0, &mut ext, &mut HashSet::new());
        for r in &ext {
            match source_of(r, &env, &inputs).get().await {
                Ok(v) => {
                    key.field("reads", format!("{r:?}").as_bytes())
                        .field("hash", &v.hash().0);
                }
                Err(upstream) => {
                    record(
                        NodeStatus::Skipped,
                        0.0,
                        None,
                        Some(format!("upstream `{}` failed", upstream.node)),
                    );
                    return Err(upstream);
                }
            }
        }
        Some(key.finish())
    } else {
        None
    };
    if let (Some(c), Some(k), None) = (&cache, &key, &inner.recorder) {
        if let Some((hit, saved)) = load_entry(c, k, &spec.node.outputs, &spec.path) {
            tracing::debug!("cache hit {} for iterate `{}`", k.short(), spec.path);
            record(
                NodeStatus::Cached,
                start.elapsed().as_secs_f64(),
                Some(saved),
                None,
            );
            return Ok(Arc::new(hit));
        }
    }
    let span = tracing::info_span!("iterate", node = %spec.path, object = spec.object.as_deref().unwrap_or("-"));
    let degraded = Arc::new(AtomicBool::new(false));
    let flags = EnvFlags {
        no_cache: env.flags.no_cache || !*cache_iterations,
        degraded: Some(degraded.clone()),
        iteration: None,
    };
    let mut history: Vec<BTreeMap<String, Resolved>> = vec![initial];
    for i in 0..*times {
        if inner.cancel.load(Ordering::Relaxed) {
            record(
                NodeStatus::Failed,
                start.elapsed().as_secs_f64(),
                None,
                Some("cancelled".into()),
            );
            return Err(fail("cancelled".into()));
        }
        let current = history.last().expect("the initial state is there");
        let mut elements: Vec<(String, Resolved)> = state
            .iter()
            .map(|(name, _)| (name.clone(), current[name].clone()))
            .collect();
        if let Some(ix) = index_name {
            elements.push((ix.clone(), Resolved::new(Value::scalar(i as f64))));
        }
        let child = instantiate(
            &inner,
            scope,
            Some(env.clone()),
            elements,
            spec.object.clone(),
            EnvFlags {
                iteration: Some(i + 1),
                ..flags.clone()
            },
            &inputs,
        );
        let all = futures::future::join_all(child.nodes.values().cloned()).await;
        if let Some(Err(f)) = all.into_iter().find(|r| r.is_err()) {
            let _e = span.enter();
            tracing::warn!("iteration {i} failed at `{}`: {}", f.node, f.message);
            record(
                NodeStatus::Failed,
                start.elapsed().as_secs_f64(),
                None,
                Some(format!("iteration {i} failed at `{}`", f.node)),
            );
            return Err(f);
        }
        if let Some(r) = stop {
            let v = source_of(r, &child, &inputs).get().await?;
            if v.value.as_scalar().is_some_and(|x| x != 0.0) {
                let _e = span.enter();
                tracing::debug!("stopped after {i} iterations");
                break;
            }
        }
        let mut state_next = BTreeMap::new();
        for (name, r) in next {
            state_next.insert(name.clone(), source_of(r, &child, &inputs).get().await?);
        }
        history.push(state_next);
    }
    let best = match keep {
        Keep::Last => history.len() - 1,
        Keep::BestBy(name) => {
            let score = |h: &BTreeMap<String, Resolved>| {
                h[name].value.as_scalar().unwrap_or(f64::NEG_INFINITY)
            };
            // Earliest on ties: the initial state wins unless an iteration is strictly better.
            (0..history.len())
                .max_by(|&a, &b| {
                    score(&history[a])
                        .total_cmp(&score(&history[b]))
                        .then(b.cmp(&a))
                })
                .unwrap_or(0)
        }
    };
    let mut out: BTreeMap<String, Resolved> = BTreeMap::new();
    for (name, ty) in state {
        out.insert(name.clone(), history[best][name].clone());
        let items = history.iter().map(|h| (*h[name].value).clone()).collect();
        out.insert(
            format!("{name}_history"),
            Resolved::new(Value::list(ty.clone(), items)),
        );
    }
    let seconds = start.elapsed().as_secs_f64();
    let is_degraded = degraded.load(Ordering::Relaxed);
    if is_degraded {
        env.flags.mark_degraded();
    } else if let (Some(c), Some(k)) = (&cache, &key) {
        store(c, k, &spec.path, &out, seconds);
    }
    record(
        if is_degraded {
            NodeStatus::Degraded
        } else {
            NodeStatus::Computed
        },
        seconds,
        None,
        is_degraded.then(|| "an inner node degraded; the result is not cached".to_string()),
    );
    Ok(Arc::new(out))
}

/// Stores the scope's outputs, objects first, then the action entry.
fn store(
    cache: &Cache,
    key: &crate::hash::Digest,
    path: &str,
    out: &BTreeMap<String, Resolved>,
    seconds: f64,
) {
    let mut entry = ActionEntry {
        node_type: RECORD_TYPE.into(),
        node_path: path.to_string(),
        outputs: BTreeMap::new(),
        seconds,
        created_unix: Cache::now_unix(),
    };
    for (port, r) in out {
        let bytes = r.value.encode();
        let hash = hash_bytes(&bytes);
        // Downstream keys read this hash: it is known now.
        let _ = r.hash.set(hash);
        if let Err(e) = cache.put_encoded(&hash, &bytes) {
            tracing::warn!("could not store output `{port}` of `{path}` in the cache: {e}");
            return;
        }
        entry.outputs.insert(port.clone(), hash.to_hex());
    }
    if let Err(e) = cache.put_action(key, &entry) {
        tracing::warn!("could not record `{path}` in the cache: {e}");
    }
}

/// The structure of a scope node and the static key of every task inside it, recursively.
fn scope_key(inner: &Inner, node: &PlanNode, key: &mut KeyBuilder) {
    if let PlanKind::Iterate {
        next, stop, scope, ..
    } = &node.kind
    {
        return iterate_key(
            inner,
            node,
            &scope.live_iterate_body(next, stop.as_ref()),
            key,
        );
    }
    node_header(node, key);
    match &node.kind {
        PlanKind::Task {
            type_name,
            reg,
            params,
            cache,
        } => {
            static_parts(inner, type_name, reg, params).0.write(key);
            key.field("cache", &[*cache as u8]);
        }
        PlanKind::Map {
            as_name,
            scope,
            gather,
            ..
        } => {
            key.field("map", as_name.as_bytes());
            for (p, r) in gather {
                key.field("gather", format!("{p}={r:?}").as_bytes());
            }
            body_key(inner, scope, key);
        }
        PlanKind::Iterate { .. } => unreachable!("iterate nodes are keyed above"),
    }
}

/// An iterate node's header (its path, initial-state wiring and loop settings) and the key of
/// its live body.
fn iterate_key(inner: &Inner, node: &PlanNode, live: &Scope, key: &mut KeyBuilder) {
    let PlanKind::Iterate {
        times,
        keep,
        stop,
        index_name,
        state,
        next,
        cache_iterations,
        ..
    } = &node.kind
    else {
        return scope_key(inner, node, key);
    };
    node_header(node, key);
    key.field("times", &(*times as u64).to_le_bytes())
        .field("keep", keep.to_string().as_bytes())
        .field("stop", format!("{stop:?}").as_bytes())
        .field("index", format!("{index_name:?}").as_bytes())
        .field("cache_iterations", &[*cache_iterations as u8]);
    for (s, t) in state {
        key.field("state", format!("{s}:{t}").as_bytes());
    }
    for (s, r) in next {
        key.field("next", format!("{s}={r:?}").as_bytes());
    }
    body_key(inner, live, key);
}

fn node_header(node: &PlanNode, key: &mut KeyBuilder) {
    key.field("node", node.path.as_bytes());
    for (p, r) in &node.inputs {
        key.field("in", format!("{p}={r:?}").as_bytes());
    }
}

fn body_key(inner: &Inner, scope: &Scope, key: &mut KeyBuilder) {
    for n in &scope.nodes {
        scope_key(inner, n, key);
    }
}

/// References inside `scope` (at `level` below the iterate body) to values outside the body,
/// rewritten relative to the iterate node's own scope.
fn external_refs(scope: &Scope, level: usize, out: &mut Vec<Ref>, seen: &mut HashSet<Ref>) {
    for n in &scope.nodes {
        for (_, r) in &n.inputs {
            let outer = match r {
                Ref::GraphInput(_) => Some(r.clone()),
                Ref::Element { up, name } if *up > level => Some(Ref::Element {
                    up: up - level - 1,
                    name: name.clone(),
                }),
                Ref::Node { up, node, port } if *up > level => Some(Ref::Node {
                    up: up - level - 1,
                    node: node.clone(),
                    port: port.clone(),
                }),
                _ => None,
            };
            if let Some(o) = outer {
                if seen.insert(o.clone()) {
                    out.push(o);
                }
            }
        }
        if let Some(body) = n.kind.body() {
            external_refs(body, level + 1, out, seen);
        }
    }
}
