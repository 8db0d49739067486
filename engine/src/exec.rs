//! The scheduler.
//!
//! Every node of a scope becomes a tokio task that awaits the tasks it reads from; the actual
//! work runs off the async threads — CPU nodes on a bounded rayon pool, GPU and network nodes on
//! blocking threads — each class gated by a semaphore sized from the config. Independent branches
//! therefore run concurrently without any explicit wave planning, and a `map` fans out by
//! instantiating its body once per element, a bounded number of elements at a time.
//!
//! Failure semantics: a failed node marks everything downstream `skipped`. Inside a `map`, one
//! element's failure drops that element from the gathered lists (`objects.on_failure: continue`,
//! the default) or fails the map (`abort`). Nothing that completed is lost: each node's outputs
//! are in the cache before its dependants start, so a rerun after any failure or kill resumes.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::Instant;

use futures::future::{BoxFuture, FutureExt, Shared};
use ras_plugin_api::abi::ResourceClass;
use ras_plugin_api::{PortType, Value};
use tokio::sync::Semaphore;

use crate::cache::{ActionEntry, Cache};
use crate::config::{Config, OnFailure};
use crate::graph::{Plan, PlanKind, Ref, Scope};
use crate::hash::{hash_bytes, hash_path, hash_value, Digest, KeyBuilder};
use crate::node::{NodeContext, NodeInputs, NodeOutputs};
use crate::params::Params;
use crate::registry::Registered;
use crate::report::{NodeRecord, NodeStatus, RunReport, RunStatus};

mod iterate;
mod key;
use iterate::{run_iterate, IterSpec};
pub use key::{cache_key, StaticParts};

/// A value together with its content hash, computed once, on first use, and reused by every
/// consumer's key. Lazily: inside an iteration body nothing is cached, so the renders and
/// views passed from node to node every iteration are never encoded or hashed unless a key
/// outside the body reads them.
#[derive(Clone, Debug)]
pub struct Resolved {
    /// The value, shared by every reader.
    pub value: Arc<Value>,
    hash: Arc<OnceLock<Digest>>,
}

impl Resolved {
    /// A freshly computed value; its hash is computed only if a cache key asks for it.
    pub fn new(value: Value) -> Resolved {
        Resolved {
            value: Arc::new(value),
            hash: Arc::default(),
        }
    }

    /// A value whose hash is already known (it was just encoded for the cache, or read from it).
    pub fn with_hash(value: Value, hash: Digest) -> Resolved {
        Resolved {
            value: Arc::new(value),
            hash: Arc::new(OnceLock::from(hash)),
        }
    }

    /// The content hash: the hash of the value's wire bytes.
    pub fn hash(&self) -> Digest {
        *self.hash.get_or_init(|| hash_value(&self.value))
    }

    /// A graph input. A `Path` is known to the cache by its content digest alone: its location
    /// is how a node finds the bytes, not what they are, so the same video or scene at another
    /// path (another machine's mount, a copied folder) gives the same keys everywhere below.
    pub fn graph_input(value: Value) -> Resolved {
        match (&value.ty, path_digest(&value)) {
            (PortType::Path, Some(digest)) => {
                let hash = KeyBuilder::new()
                    .field("path-content", digest.to_hex().as_bytes())
                    .finish();
                Resolved::with_hash(value, hash)
            }
            _ => Resolved::new(value),
        }
    }
}

/// Why a node produced nothing.
#[derive(Clone, Debug)]
pub struct Failure {
    /// Path of the node that failed (itself, or the first failure upstream of it).
    pub node: String,
    /// The map element's object id, inside a `map`.
    pub object: Option<String>,
    /// The error as the node reported it.
    pub message: String,
}

type Outputs = Arc<BTreeMap<String, Resolved>>;
type NodeResult = Result<Outputs, Arc<Failure>>;
type SharedNode = Shared<BoxFuture<'static, NodeResult>>;
/// What one element of a `map` gathers, or why it could not.
type ElementResult = Result<BTreeMap<String, Resolved>, Arc<Failure>>;

/// The futures of one scope instance (the root, one element of a map, one iteration).
struct Env {
    parent: Option<Arc<Env>>,
    nodes: HashMap<String, SharedNode>,
    /// What `$name` finds here: a map's element, an iteration's state and index.
    elements: Vec<(String, Resolved)>,
    object: Option<String>,
    flags: EnvFlags,
}

/// What a scope instance hands down to everything inside it.
#[derive(Clone, Default)]
struct EnvFlags {
    /// Inside an `iterate` body (unless `cache_iterations`): inner nodes are not cached one by
    /// one; the scope's result is.
    no_cache: bool,
    /// Set by any node inside that degrades, so the enclosing `iterate` does not cache a
    /// result built on a fallback.
    degraded: Option<Arc<AtomicBool>>,
    /// The iterate being computed (1-based) inside an `iterate` body, for recorders.
    iteration: Option<usize>,
}

impl EnvFlags {
    fn mark_degraded(&self) {
        if let Some(d) = &self.degraded {
            d.store(true, Ordering::Relaxed);
        }
    }
}

impl Env {
    fn up(self: &Arc<Env>, n: usize) -> Arc<Env> {
        let mut e = self.clone();
        for _ in 0..n {
            e = e
                .parent
                .clone()
                .expect("validated references stay inside the scope chain");
        }
        e
    }
}

/// Where an input comes from at run time.
#[derive(Clone)]
enum Source {
    Ready(Resolved),
    Node(SharedNode, String),
}

impl Source {
    async fn get(self) -> Result<Resolved, Arc<Failure>> {
        match self {
            Source::Ready(r) => Ok(r),
            Source::Node(f, port) => {
                let outs = f.await?;
                Ok(outs.get(&port).cloned().expect("validated ports exist"))
            }
        }
    }
}

/// How a run reports its progress. Every method has an empty default.
pub trait RunProgress: Send + Sync {
    /// `n` more tasks became known (a `map:` scope adds its tasks as it expands).
    fn tasks_added(&self, _n: u64) {}
    /// A task starts computing (a cache hit does not start).
    fn task_started(&self, _node: &str, _object: Option<&str>) {}
    /// A task ended: computed, cached, degraded, failed or skipped.
    fn task_finished(&self) {}
    /// The run ended.
    fn finished(&self) {}
}

/// Options of one run.
pub struct RunOptions {
    /// The run's config: resource bounds, backend sections, object policy.
    pub config: Config,
    /// `None` disables the cache (`--no-cache`): everything computes, nothing is stored.
    pub cache: Option<Arc<Cache>>,
    /// Where the run reports its progress (`None`: nowhere). The engine only reports; the
    /// binary draws (a progress bar), so that no library writes to the terminal.
    pub progress: Option<Arc<dyn RunProgress>>,
    /// Parent of per-node scratch folders.
    pub scratch: PathBuf,
}

/// Runs plans. One executor can run many plans (a batch) and share its pools.
pub struct Executor {
    inner: Arc<Inner>,
}

struct Inner {
    config: Config,
    cache: Option<Arc<Cache>>,
    scratch: PathBuf,
    cpu_pool: rayon::ThreadPool,
    cpu: Arc<Semaphore>,
    gpu: Arc<Semaphore>,
    net: Arc<Semaphore>,
    cancel: Arc<AtomicBool>,
    records: Mutex<Vec<NodeRecord>>,
    model_digests: Mutex<HashMap<PathBuf, Digest>>,
    progress: Option<Arc<dyn RunProgress>>,
    recorder: Option<Arc<crate::node::Recorder>>,
}

/// The outcome of a run: graph outputs that were produced, and the report.
pub struct RunResult {
    /// Graph output name -> value, for the outputs that were produced (a failed one is absent).
    pub outputs: BTreeMap<String, Arc<Value>>,
    /// What every node run did (`run.json`).
    pub report: RunReport,
}

impl Executor {
    /// Builds the CPU pool and the cpu/gpu/net semaphores from `opts.config.resources` (each
    /// at least 1). Fails only if the thread pool cannot be created.
    pub fn new(opts: RunOptions) -> Result<Executor, std::io::Error> {
        let r = &opts.config.resources;
        let cpu_pool = rayon::ThreadPoolBuilder::new()
            .num_threads(r.cpu.max(1))
            .thread_name(|i| format!("ras-cpu-{i}"))
            .build()
            .map_err(std::io::Error::other)?;
        Ok(Executor {
            inner: Arc::new(Inner {
                cpu: Arc::new(Semaphore::new(r.cpu.max(1))),
                gpu: Arc::new(Semaphore::new(r.gpu.max(1))),
                net: Arc::new(Semaphore::new(r.net.max(1))),
                config: opts.config,
                cache: opts.cache,
                scratch: opts.scratch,
                cpu_pool,
                cancel: Arc::new(AtomicBool::new(false)),
                records: Mutex::new(Vec::new()),
                model_digests: Mutex::new(HashMap::new()),
                progress: opts.progress,
                recorder: None,
            }),
        })
    }

    /// Gives every node run `recorder` (see [`crate::node::Recorder`]). A recording run reads
    /// no cache entries, so that every node runs and records what it did; it still stores its
    /// results, which equal the cached ones.
    pub fn with_recorder(mut self, recorder: Arc<crate::node::Recorder>) -> Executor {
        Arc::get_mut(&mut self.inner)
            .expect("the recorder is set before the executor runs")
            .recorder = Some(recorder);
        self
    }

    /// A flag that stops the run: no new node starts, and nodes that poll
    /// [`NodeContext::check_cancelled`] stop early. Completed work stays cached.
    pub fn cancel_flag(&self) -> Arc<AtomicBool> {
        self.inner.cancel.clone()
    }

    /// Records so far (for writing a partial report after an interrupt).
    pub fn records(&self) -> Vec<NodeRecord> {
        self.inner.records.lock().expect("records lock").clone()
    }

    /// Runs a validated plan with its graph inputs bound: every node whose inputs are ready
    /// starts (bounded by its resource class), cache hits skip computation, and a failure
    /// skips what reads it. Returns an error only for inputs that do not match the plan;
    /// node failures are in the report.
    pub async fn run(
        &self,
        plan: &Plan,
        inputs: BTreeMap<String, Value>,
    ) -> Result<RunResult, RunError> {
        let start = Instant::now();
        self.inner.records.lock().expect("records lock").clear();
        for (name, ty) in &plan.inputs {
            let Some(v) = inputs.get(name) else {
                return Err(RunError::MissingInput {
                    name: name.clone(),
                    ty: ty.clone(),
                });
            };
            if &v.ty != ty {
                return Err(RunError::InputType {
                    name: name.clone(),
                    expected: ty.clone(),
                    found: v.ty.clone(),
                });
            }
        }
        let graph_inputs: Arc<HashMap<String, Resolved>> = Arc::new(
            inputs
                .into_iter()
                .map(|(k, v)| (k, Resolved::graph_input(v)))
                .collect(),
        );
        let env = instantiate(
            &self.inner,
            &plan.root,
            None,
            Vec::new(),
            None,
            EnvFlags::default(),
            &graph_inputs,
        );
        let results = futures::future::join_all(env.nodes.values().cloned()).await;
        let mut outputs = BTreeMap::new();
        for o in &plan.outputs {
            let src = source_of(&o.source, &env, &graph_inputs);
            if let Ok(r) = src.get().await {
                outputs.insert(o.name.clone(), r.value);
            }
        }
        if let Some(p) = &self.inner.progress {
            p.finished();
        }
        let interrupted = self.inner.cancel.load(Ordering::Relaxed);
        let records = self.records();
        let failed = results.iter().any(|r| r.is_err())
            || records.iter().any(|r| r.status == NodeStatus::Failed);
        let status = if interrupted {
            RunStatus::Interrupted
        } else if failed {
            RunStatus::Failed
        } else if records.iter().any(|r| r.status == NodeStatus::Degraded) {
            RunStatus::Degraded
        } else {
            RunStatus::Ok
        };
        let report = RunReport {
            schema: "ras.run/1".into(),
            graph: plan.file.display().to_string(),
            graph_hash: plan.graph_hash.to_hex(),
            status,
            seconds: start.elapsed().as_secs_f64(),
            nodes: records,
        };
        Ok(RunResult { outputs, report })
    }
}

/// Why a run could not start: its graph inputs do not match the plan (nothing has run).
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// A graph input the plan declares was not bound.
    #[error("graph input `{name}` ({ty}) was not given (pass --input {name}=PATH)")]
    MissingInput {
        /// The graph input.
        name: String,
        /// Its declared type.
        ty: PortType,
    },
    /// A graph input was bound to a value of another type.
    #[error("graph input `{name}` expects {expected}, got {found}")]
    InputType {
        /// The graph input.
        name: String,
        /// Its declared type.
        expected: PortType,
        /// The type of the value given.
        found: PortType,
    },
}

fn source_of(r: &Ref, env: &Arc<Env>, inputs: &HashMap<String, Resolved>) -> Source {
    match r {
        Ref::GraphInput(n) => Source::Ready(
            inputs
                .get(n)
                .cloned()
                .expect("inputs checked before the run"),
        ),
        Ref::Element { up, name } => Source::Ready(
            env.up(*up)
                .elements
                .iter()
                .find(|(n, _)| n == name)
                .map(|(_, v)| v.clone())
                .expect("validated elements exist in their scope"),
        ),
        Ref::Node { up, node, port } => {
            let e = env.up(*up);
            Source::Node(
                e.nodes.get(node).cloned().expect("validated node exists"),
                port.clone(),
            )
        }
    }
}

/// Creates (and spawns) the tasks of one scope instance.
fn instantiate(
    inner: &Arc<Inner>,
    scope: &Scope,
    parent: Option<Arc<Env>>,
    elements: Vec<(String, Resolved)>,
    object: Option<String>,
    flags: EnvFlags,
    inputs: &Arc<HashMap<String, Resolved>>,
) -> Arc<Env> {
    // Nodes are in topological order, so every same-scope dependency already has a task when a
    // node's task is created; `partial` is a snapshot of this scope at that moment.
    let mut partial = Arc::new(Env {
        parent,
        nodes: HashMap::new(),
        elements,
        object: object.clone(),
        flags,
    });
    for node in &scope.nodes {
        let sources: Vec<(String, Source)> = node
            .inputs
            .iter()
            .map(|(p, r)| (p.clone(), source_of(r, &partial, inputs)))
            .collect();
        let fut: BoxFuture<'static, NodeResult> = match &node.kind {
            PlanKind::Task {
                reg,
                params,
                cache,
                type_name,
            } => {
                if let Some(p) = &inner.progress {
                    p.tasks_added(1);
                }
                let task = TaskSpec {
                    path: node.path.clone(),
                    type_name: type_name.clone(),
                    reg: reg.clone(),
                    params: params.clone(),
                    cache: *cache && !partial.flags.no_cache,
                    object: object.clone(),
                    outputs: node.outputs.clone(),
                    flags: partial.flags.clone(),
                };
                let inner = inner.clone();
                tokio::spawn(run_task(inner, task, sources))
                    .map(flatten_join)
                    .boxed()
            }
            PlanKind::Map {
                scope: body,
                gather,
                concurrency,
                as_name,
                ..
            } => {
                let spec = MapSpec {
                    path: node.path.clone(),
                    as_name: as_name.clone(),
                    body: body.clone(),
                    gather: gather.clone(),
                    concurrency: concurrency
                        .unwrap_or(inner.config.objects.concurrency)
                        .max(1),
                    outputs: node.outputs.clone(),
                    object: object.clone(),
                };
                let inner = inner.clone();
                let env = partial.clone();
                let inputs = inputs.clone();
                tokio::spawn(run_map(inner, spec, sources, env, inputs))
                    .map(flatten_join)
                    .boxed()
            }
            PlanKind::Iterate { .. } => {
                let spec = IterSpec {
                    path: node.path.clone(),
                    node: node.clone(),
                    object: object.clone(),
                };
                let inner = inner.clone();
                let env = partial.clone();
                let inputs = inputs.clone();
                tokio::spawn(run_iterate(inner, spec, sources, env, inputs))
                    .map(flatten_join)
                    .boxed()
            }
        };
        let shared = fut.shared();
        let mut next = Env {
            parent: partial.parent.clone(),
            nodes: partial.nodes.clone(),
            elements: partial.elements.clone(),
            object: partial.object.clone(),
            flags: partial.flags.clone(),
        };
        next.nodes.insert(node.id.clone(), shared);
        partial = Arc::new(next);
    }
    partial
}

fn flatten_join(r: Result<NodeResult, tokio::task::JoinError>) -> NodeResult {
    r.unwrap_or_else(|e| {
        Err(Arc::new(Failure {
            node: "?".into(),
            object: None,
            message: format!("task panicked: {e}"),
        }))
    })
}

struct TaskSpec {
    path: String,
    type_name: String,
    reg: Registered,
    params: Params,
    cache: bool,
    object: Option<String>,
    outputs: BTreeMap<String, PortType>,
    flags: EnvFlags,
}

impl Inner {
    fn record(&self, rec: NodeRecord) {
        if let Some(p) = &self.progress {
            p.task_finished();
        }
        self.records.lock().expect("records lock").push(rec);
    }

    fn model_digest(&self, p: &Path) -> Digest {
        if let Some(d) = self.model_digests.lock().expect("digest lock").get(p) {
            return *d;
        }
        let d = hash_path(p)
            .unwrap_or_else(|_| hash_bytes(format!("missing:{}", p.display()).as_bytes()));
        self.model_digests
            .lock()
            .expect("digest lock")
            .insert(p.to_path_buf(), d);
        d
    }

    fn semaphore(&self, class: ResourceClass) -> Arc<Semaphore> {
        match class {
            ResourceClass::Cpu => self.cpu.clone(),
            ResourceClass::Gpu => self.gpu.clone(),
            ResourceClass::Net => self.net.clone(),
        }
    }
}

/// Runs one task: waits for its inputs, returns a verified cache hit if there is one, else
/// computes the node on its resource class's pool and stores what it returns.
async fn run_task(inner: Arc<Inner>, task: TaskSpec, sources: Vec<(String, Source)>) -> NodeResult {
    let values = task_inputs(&inner, &task, sources).await?;
    let start = Instant::now();
    let cache = if task.cache {
        inner.cache.clone()
    } else {
        None
    };
    let (parts, backend) = static_parts(&inner, &task.type_name, &task.reg, &task.params);
    // The inputs' hashes only matter to a key that is looked up: an uncached node (inside an
    // iteration body) hashes nothing.
    let input_hashes: BTreeMap<String, Digest> = if cache.is_some() {
        values.iter().map(|(p, r)| (p.clone(), r.hash())).collect()
    } else {
        BTreeMap::new()
    };
    let key = cache_key(&parts, &input_hashes);
    let span = tracing::info_span!("node", node = %task.path, object = task.object.as_deref().unwrap_or("-"), ty = %task.type_name);
    // With a recorder set, no entry is read: a hit runs no node, which would record nothing.
    if let (Some(c), None) = (&cache, &inner.recorder) {
        if let Some(hit) = load_hit(c, &key, &task) {
            let _e = span.enter();
            tracing::debug!("cache hit {}", key.short());
            let seconds = start.elapsed().as_secs_f64();
            task.record(&inner, NodeStatus::Cached, seconds, Some(hit.1), None);
            return Ok(Arc::new(hit.0));
        }
    }
    if inner.cancel.load(Ordering::Relaxed) {
        return Err(task.failure("cancelled before start".into()));
    }
    // The permit is held until the outputs are stored, as the node's own work.
    let (result, seconds, _permit) = compute(&inner, &task, &values, backend, &span).await;
    let out = match result {
        Ok(o) => o,
        Err(message) => {
            let _e = span.enter();
            tracing::error!("failed: {message}");
            task.record(
                &inner,
                NodeStatus::Failed,
                seconds,
                None,
                Some(message.clone()),
            );
            return Err(task.failure(message));
        }
    };
    Ok(Arc::new(store_outputs(
        &inner,
        &task,
        cache.as_ref(),
        &key,
        out,
        seconds,
        &span,
    )))
}

impl TaskSpec {
    fn failure(&self, message: String) -> Arc<Failure> {
        Arc::new(Failure {
            node: self.path.clone(),
            object: self.object.clone(),
            message,
        })
    }

    /// Adds this task's record to the run report.
    fn record(
        &self,
        inner: &Inner,
        status: NodeStatus,
        seconds: f64,
        saved_seconds: Option<f64>,
        error: Option<String>,
    ) {
        inner.record(NodeRecord {
            id: self.path.clone(),
            object: self.object.clone(),
            type_name: self.type_name.clone(),
            status,
            seconds,
            saved_seconds,
            error,
        });
    }
}

/// Waits for every input; an upstream failure skips this task (recorded as such) and is
/// passed on.
async fn task_inputs(
    inner: &Inner,
    task: &TaskSpec,
    sources: Vec<(String, Source)>,
) -> Result<BTreeMap<String, Resolved>, Arc<Failure>> {
    let mut values: BTreeMap<String, Resolved> = BTreeMap::new();
    for (port, src) in sources {
        match src.get().await {
            Ok(r) => {
                values.insert(port, r);
            }
            Err(upstream) => {
                let why = format!("upstream `{}` failed", upstream.node);
                task.record(inner, NodeStatus::Skipped, 0.0, None, Some(why));
                return Err(upstream);
            }
        }
    }
    Ok(values)
}

/// Runs the node under its resource class's semaphore (CPU work on the rayon pool, GPU and
/// network work on blocking threads), catching panics; returns its checked outputs or the
/// failure message, the compute time, and the semaphore permit.
async fn compute(
    inner: &Arc<Inner>,
    task: &TaskSpec,
    values: &BTreeMap<String, Resolved>,
    backend: Option<serde_json::Value>,
    span: &tracing::Span,
) -> (
    Result<NodeOutputs, String>,
    f64,
    tokio::sync::OwnedSemaphorePermit,
) {
    let manifest = task.reg.manifest();
    let sem = inner.semaphore(manifest.resource);
    let permit = sem
        .acquire_owned()
        .await
        .expect("semaphores are never closed");
    if let Some(p) = &inner.progress {
        p.task_started(&task.path, task.object.as_deref());
    }
    let compute_start = Instant::now();
    let inputs = NodeInputs {
        values: values
            .iter()
            .map(|(k, v)| (k.clone(), v.value.clone()))
            .collect(),
    };
    let (tx, rx) = tokio::sync::oneshot::channel();
    {
        let inner2 = inner.clone();
        let node = task.reg.node.clone();
        let params = task.params.clone();
        let path = task.path.clone();
        let object = task.object.clone();
        let span = span.clone();
        let iteration = task.flags.iteration;
        let work = move || {
            let _e = span.enter();
            let scratch = inner2.scratch.join(path.replace('/', "_"));
            let base_dir = inner2.config.base_dir.clone();
            let ctx = NodeContext {
                node_id: &path,
                object: object.as_deref(),
                params: &params,
                backend: backend.as_ref(),
                base_dir: &base_dir,
                scratch: &scratch,
                cancel: &inner2.cancel,
                progress: None,
                recorder: inner2.recorder.as_deref(),
                iteration,
            };
            let r =
                std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| node.run(&ctx, &inputs)));
            let _ = tx.send(r.map_err(|p| {
                p.downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| p.downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "panic".into())
            }));
        };
        match manifest.resource {
            ResourceClass::Cpu => inner.cpu_pool.spawn(work),
            ResourceClass::Gpu | ResourceClass::Net => {
                tokio::task::spawn_blocking(work);
            }
        }
    }
    let outcome = rx.await.unwrap_or_else(|_| Err("worker vanished".into()));
    let seconds = compute_start.elapsed().as_secs_f64();
    let result = match outcome {
        Ok(Ok(out)) => check_outputs(&task.outputs, out),
        Ok(Err(e)) => Err(e.to_string()),
        Err(panic) => Err(format!("panicked: {panic}")),
    };
    (result, seconds, permit)
}

/// Stores a computed node's outputs (objects first, the action entry last) and records it;
/// a degraded result is used but not cached.
fn store_outputs(
    inner: &Inner,
    task: &TaskSpec,
    cache: Option<&Arc<Cache>>,
    key: &Digest,
    mut out: NodeOutputs,
    seconds: f64,
    span: &tracing::Span,
) -> BTreeMap<String, Resolved> {
    let mut resolved = BTreeMap::new();
    let mut entry = ActionEntry {
        node_type: task.type_name.clone(),
        node_path: task.path.clone(),
        outputs: BTreeMap::new(),
        seconds,
        created_unix: Cache::now_unix(),
    };
    let degraded = out.degraded.take();
    if let Some(why) = &degraded {
        let _e = span.enter();
        tracing::warn!("degraded (not cached as a good result): {why}");
        task.flags.mark_degraded();
    }
    let mut stored_all = true;
    for (port, v) in out.values {
        let Some(c) = cache else {
            resolved.insert(port, Resolved::new(v));
            continue;
        };
        let bytes = v.encode();
        let hash = hash_bytes(&bytes);
        if let Err(e) = c.put_encoded(&hash, &bytes) {
            stored_all = false;
            tracing::warn!(
                "could not store output `{port}` of `{}` in the cache: {e}",
                task.path
            );
        }
        entry.outputs.insert(port.clone(), hash.to_hex());
        resolved.insert(port, Resolved::with_hash(v, hash));
    }
    // The action goes in last: an entry exists only once every object it names does. A
    // degraded result gets no entry, so the next run computes it again; nor does a result whose
    // objects could not all be stored (a full disk), which would only be a miss later.
    if let (Some(c), None, true) = (cache, &degraded, stored_all) {
        if let Err(e) = c.put_action(key, &entry) {
            tracing::warn!("could not record `{}` in the cache: {e}", task.path);
        }
    }
    let status = if degraded.is_some() {
        NodeStatus::Degraded
    } else {
        NodeStatus::Computed
    };
    task.record(inner, status, seconds, None, degraded);
    resolved
}

/// Gathers the cache key's static part of a task ([`key::StaticParts`]): the backend section
/// enters without its path-valued fields; the files they name (model weights, a simulator's
/// scene) enter by content, for every node that uses the section, whatever the node itself
/// declares. Returns the node's backend section too.
fn static_parts(
    inner: &Inner,
    type_name: &str,
    reg: &Registered,
    params: &Params,
) -> (StaticParts, Option<serde_json::Value>) {
    let manifest = reg.manifest();
    let backend = manifest
        .backend
        .as_ref()
        .and_then(|b| inner.config.backend(b))
        .cloned();
    let (backend_key, backend_files) = match (&manifest.backend, &backend) {
        (Some(section), Some(cfg)) => inner.config.backend_key(section, cfg),
        _ => (backend.clone().unwrap_or_default(), Vec::new()),
    };
    let parts = StaticParts {
        type_name: type_name.to_string(),
        version: manifest.version.clone(),
        build_id: reg.build_id.clone(),
        params_json: params.canonical_json(),
        backend_json: serde_json::to_string(&backend_key).unwrap_or_default(),
        backend_files: backend_files
            .iter()
            .map(|(field, path)| (field.clone(), inner.model_digest(path)))
            .collect(),
        models: reg
            .node
            .model_files(backend.as_ref(), &inner.config.base_dir)
            .iter()
            .map(|f| inner.model_digest(f))
            .collect(),
    };
    (parts, backend)
}

/// A complete, verified cache hit, or `None` (a corrupt or missing object is a miss).
fn load_hit(
    cache: &Cache,
    key: &Digest,
    task: &TaskSpec,
) -> Option<(BTreeMap<String, Resolved>, f64)> {
    load_entry(cache, key, &task.outputs, &task.path)
}

fn load_entry(
    cache: &Cache,
    key: &Digest,
    outputs: &BTreeMap<String, PortType>,
    path: &str,
) -> Option<(BTreeMap<String, Resolved>, f64)> {
    let entry = cache.get_action(key)?;
    let mut out = BTreeMap::new();
    for (port, ty) in outputs {
        let hash = Digest::from_hex(entry.outputs.get(port)?)?;
        match cache.get_value(&hash) {
            Ok(Some(v)) if &v.ty == ty => {
                out.insert(port.clone(), Resolved::with_hash(v, hash));
            }
            Ok(_) => return None,
            Err(e) => {
                tracing::warn!("{e}; recomputing `{path}`");
                return None;
            }
        }
    }
    Some((out, entry.seconds))
}

/// Every declared output present, with its declared type, and nothing else.
fn check_outputs(
    declared: &BTreeMap<String, PortType>,
    out: NodeOutputs,
) -> Result<NodeOutputs, String> {
    for (port, ty) in declared {
        match out.values.get(port) {
            None => return Err(format!("output port `{port}` was not produced")),
            Some(v) if &v.ty != ty => {
                return Err(format!(
                    "output port `{port}` is declared {ty} but the node produced {}",
                    v.ty
                ))
            }
            _ => {}
        }
    }
    if let Some(extra) = out.values.keys().find(|k| !declared.contains_key(*k)) {
        return Err(format!("produced undeclared output port `{extra}`"));
    }
    Ok(out)
}

struct MapSpec {
    path: String,
    as_name: String,
    body: Scope,
    gather: Vec<(String, Ref)>,
    concurrency: usize,
    outputs: BTreeMap<String, PortType>,
    object: Option<String>,
}

/// The object id of an element: its `id` field if it has one, else its index.
fn object_id(v: &Value, index: usize, parent: Option<&str>) -> String {
    let own = match v.meta.get("id") {
        Some(serde_json::Value::String(s)) => s.clone(),
        Some(serde_json::Value::Number(n)) => n.to_string(),
        _ => index.to_string(),
    };
    match parent {
        Some(p) => format!("{p}/{own}"),
        None => own,
    }
}

async fn run_map(
    inner: Arc<Inner>,
    spec: MapSpec,
    sources: Vec<(String, Source)>,
    env: Arc<Env>,
    inputs: Arc<HashMap<String, Resolved>>,
) -> NodeResult {
    let (_, src) = sources.into_iter().next().expect("a map reads its list");
    let list = src.get().await?;
    let items: Vec<Value> = list.value.items.clone();
    let spec = Arc::new(spec);
    use futures::stream::StreamExt;
    let results: Vec<(usize, ElementResult)> = futures::stream::iter(items.into_iter().enumerate())
        .map(|(i, item)| {
            let inner = inner.clone();
            let spec = spec.clone();
            let env = env.clone();
            let inputs = inputs.clone();
            async move {
                let object = object_id(&item, i, spec.object.as_deref());
                let flags = env.flags.clone();
                let child = instantiate(
                    &inner,
                    &spec.body,
                    Some(env),
                    vec![(spec.as_name.clone(), Resolved::new(item))],
                    Some(object),
                    flags,
                    &inputs,
                );
                // Wait for the whole body, not just the gathered nodes, so concurrency bounds
                // real work and a side branch's failure is reported.
                let all = futures::future::join_all(child.nodes.values().cloned()).await;
                if let Some(Err(f)) = all.into_iter().find(|r| r.is_err()) {
                    return (i, Err(f));
                }
                let mut out = BTreeMap::new();
                for (port, r) in &spec.gather {
                    match source_of(r, &child, &inputs).get().await {
                        Ok(v) => {
                            out.insert(port.clone(), v);
                        }
                        Err(f) => return (i, Err(f)),
                    }
                }
                (i, Ok(out))
            }
        })
        .buffered(spec.concurrency)
        .collect()
        .await;
    let mut gathered: BTreeMap<String, Vec<Value>> = spec
        .outputs
        .keys()
        .map(|k| (k.clone(), Vec::new()))
        .collect();
    for (i, r) in results {
        match r {
            Ok(out) => {
                for (port, v) in out {
                    gathered
                        .get_mut(&port)
                        .expect("gather ports declared")
                        .push((*v.value).clone());
                }
            }
            Err(f) => {
                tracing::warn!(
                    "{} element {i} failed at `{}`: {}",
                    spec.path,
                    f.node,
                    f.message
                );
                if inner.config.objects.on_failure == OnFailure::Abort {
                    return Err(Arc::new(Failure {
                        node: spec.path.clone(),
                        object: f.object.clone(),
                        message: format!("element {i} failed: {}", f.message),
                    }));
                }
            }
        }
    }
    let mut out = BTreeMap::new();
    for (port, ty) in &spec.outputs {
        let elem = ty.element().cloned().expect("map outputs are lists");
        let items = gathered.remove(port).unwrap_or_default();
        out.insert(port.clone(), Resolved::new(Value::list(elem, items)));
    }
    Ok(Arc::new(out))
}

/// Binds a `Path` graph input: the value carries a digest of the file or folder contents (so
/// editing the input in place invalidates everything computed from it) and its absolute path,
/// which nodes read. Only the digest enters cache keys ([`Resolved::graph_input`]), so moving
/// the input changes nothing.
pub fn path_input(path: &Path) -> Result<Value, std::io::Error> {
    let digest = hash_path(path)?;
    let abs = std::fs::canonicalize(path)?;
    Ok(Value::json(
        PortType::Path,
        serde_json::json!({ "path": abs.display().to_string(), "digest": digest.to_hex() }),
    ))
}

/// The content digest a `Path` value was bound with.
pub fn path_digest(v: &Value) -> Option<Digest> {
    v.meta
        .get("digest")
        .and_then(|d| d.as_str())
        .and_then(Digest::from_hex)
}

/// The content-independent part of a `Path` value is its location; nodes read it here.
pub fn path_of(v: &Value) -> Option<PathBuf> {
    v.meta
        .get("path")
        .and_then(|p| p.as_str())
        .map(PathBuf::from)
}
