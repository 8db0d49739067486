//! What a node type implements, and what it sees while it runs.

use std::any::Any;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use ras_plugin_api::abi::NodeManifest;
use ras_plugin_api::{PortType, Value};

use crate::params::Params;

/// A node type. Implementations are stateless (or internally synchronised): the scheduler calls
/// `run` from many worker threads at once, for different objects.
pub trait Node: Send + Sync + 'static {
    /// Type name, ports, params and version; validation checks graphs against it and the
    /// version enters every cache key of the type.
    fn manifest(&self) -> &NodeManifest;

    /// One run on one set of inputs. Must be deterministic in its inputs, params and model
    /// files (that is what makes cached results valid), and must not keep state between runs.
    fn run(&self, ctx: &NodeContext<'_>, inputs: &NodeInputs) -> Result<NodeOutputs, NodeError>;

    /// Files whose contents determine the node's behaviour beyond its params (model weights).
    /// Their digests enter the cache key, so replacing a model file invalidates results.
    fn model_files(&self, _backend: Option<&serde_json::Value>, _base: &Path) -> Vec<PathBuf> {
        Vec::new()
    }
}

/// Why a node run failed. The engine adds the node id, object id and graph file when reporting.
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    /// An input value is not what the port promises (wrong variant, bad contents).
    #[error("input port `{port}`: {message}")]
    Input {
        /// The input port.
        port: String,
        /// What is wrong with its value.
        message: String,
    },
    /// A param value the node cannot use (validation checks kinds and ranges; this is for
    /// what only the node can judge).
    #[error("param `{param}`: {message}")]
    Param {
        /// The param.
        param: String,
        /// Why it cannot be used.
        message: String,
    },
    /// A model backend failed: a missing model file, a service that did not answer.
    #[error("backend `{backend}`{}: {message}", file.as_ref().map(|f| format!(" (file {})", f.display())).unwrap_or_default())]
    Backend {
        /// The backend's name (`onnx`, `openai`, ...).
        backend: String,
        /// The file involved, if any (a model that will not load).
        file: Option<PathBuf>,
        /// The backend's message.
        message: String,
    },
    /// Any other failure, in words.
    #[error("{0}")]
    Failed(String),
    /// The run was stopped from outside (see [`NodeContext::check_cancelled`]).
    #[error("cancelled")]
    Cancelled,
}

impl From<ras_plugin_api::PortError> for NodeError {
    fn from(e: ras_plugin_api::PortError) -> Self {
        NodeError::Input {
            port: e.port,
            message: e.message,
        }
    }
}

impl NodeError {
    /// [`NodeError::Input`] for `port`.
    pub fn input(port: &str, message: impl Into<String>) -> Self {
        NodeError::Input {
            port: port.to_string(),
            message: message.into(),
        }
    }

    /// [`NodeError::Failed`].
    pub fn failed(message: impl Into<String>) -> Self {
        NodeError::Failed(message.into())
    }

    /// [`NodeError::Backend`].
    pub fn backend(backend: &str, file: Option<PathBuf>, message: impl Into<String>) -> Self {
        NodeError::Backend {
            backend: backend.to_string(),
            file,
            message: message.into(),
        }
    }
}

/// The inputs of one run, by port name.
#[derive(Clone, Debug, Default)]
pub struct NodeInputs {
    /// Port name -> value; shared (`Arc`) because one output feeds many readers.
    pub values: BTreeMap<String, Arc<Value>>,
}

impl NodeInputs {
    /// A connected input; an [`NodeError::Input`] naming the port if it is not connected.
    pub fn get(&self, port: &str) -> Result<&Value, NodeError> {
        self.values
            .get(port)
            .map(|v| v.as_ref())
            .ok_or_else(|| NodeError::input(port, "not connected"))
    }

    /// An optional input: `None` when the graph leaves the port unconnected.
    pub fn get_opt(&self, port: &str) -> Option<&Value> {
        self.values.get(port).map(|v| v.as_ref())
    }

    /// The value of `port`, checked to have type `ty` (catches plugins that mislabel outputs).
    pub fn typed(&self, port: &str, ty: &PortType) -> Result<&Value, NodeError> {
        let v = self.get(port)?;
        if &v.ty != ty {
            return Err(NodeError::input(
                port,
                format!("expected {ty}, got {}", v.ty),
            ));
        }
        Ok(v)
    }
}

/// The outputs of one run, by port name.
#[derive(Clone, Debug, Default)]
pub struct NodeOutputs {
    /// Port name -> value; the executor checks every declared output is present and typed.
    pub values: BTreeMap<String, Value>,
    /// Set when the node fell back instead of computing its real result (for example a VLM
    /// query that failed and was answered with `none`). Degraded outputs are used by this run
    /// but never become cache hits, so the next run tries again; `run.json` says `degraded`.
    pub degraded: Option<String>,
}

impl NodeOutputs {
    /// No outputs yet (add them with [`NodeOutputs::with`] or [`NodeOutputs::set`]).
    pub fn new() -> Self {
        Self::default()
    }

    /// Builder form of [`NodeOutputs::set`].
    pub fn with(mut self, port: &str, v: Value) -> Self {
        self.values.insert(port.to_string(), v);
        self
    }

    /// Sets the value of output `port` (a second call replaces the first).
    pub fn set(&mut self, port: &str, v: Value) {
        self.values.insert(port.to_string(), v);
    }

    /// Marks these outputs as a fallback (see [`NodeOutputs::degraded`]).
    pub fn degrade(mut self, why: impl Into<String>) -> Self {
        self.degraded = Some(why.into());
        self
    }
}

/// What a running node may consult besides its inputs.
pub struct NodeContext<'a> {
    /// Node id as written in the graph (`objects/pose` inside a map).
    pub node_id: &'a str,
    /// The object id of the current fan-out element, if inside a `map`.
    pub object: Option<&'a str>,
    /// This node's validated params, defaults filled in.
    pub params: &'a Params,
    /// `backends.<section>` of the config, for nodes whose manifest names a backend section.
    pub backend: Option<&'a serde_json::Value>,
    /// Folder that relative paths in the config are resolved against.
    pub base_dir: &'a Path,
    /// A folder private to this run of this node, for scratch files.
    pub scratch: &'a Path,
    pub(crate) cancel: &'a AtomicBool,
    pub(crate) progress: Option<&'a (dyn Fn(u64, u64) + Sync)>,
    /// Where stage artefacts go (`ras run --record`), or `None`. Opaque to the engine: the
    /// node crates define what a recorder is and downcast it (see `ras_nodes::record`).
    pub(crate) recorder: Option<&'a Recorder>,
    /// Inside an `iterate` scope: which iterate this run computes (1 for the first iteration;
    /// 0 is the scope's initial state). `None` outside. Recorders use it as a time step.
    pub iteration: Option<usize>,
}

/// A run's recorder, as the engine carries it: any type, shared by every node run. The engine
/// never looks inside; a run with a recorder computes every node (a cache hit would run no
/// node, so it would record nothing), and a run without one builds and records nothing.
pub type Recorder = dyn Any + Send + Sync;

impl NodeContext<'_> {
    /// Long-running nodes call this between steps so Ctrl-C stops them promptly.
    pub fn check_cancelled(&self) -> Result<(), NodeError> {
        if self.cancel.load(Ordering::Relaxed) {
            Err(NodeError::Cancelled)
        } else {
            Ok(())
        }
    }

    /// Reports fine-grained progress (`done` of `total` steps) to the progress display.
    pub fn progress(&self, done: u64, total: u64) {
        if let Some(p) = self.progress {
            p(done, total);
        }
    }

    /// The run's recorder, if it has one (see [`Recorder`]).
    pub fn recorder(&self) -> Option<&Recorder> {
        self.recorder
    }

    /// Resolves a path from the config relative to the config file's folder.
    pub fn resolve(&self, p: &str) -> PathBuf {
        let path = Path::new(p);
        if path.is_absolute() {
            path.to_path_buf()
        } else {
            self.base_dir.join(path)
        }
    }

    /// A standalone context for calling a node directly (tests, benchmarks, other tools).
    pub fn standalone<R>(
        node_id: &str,
        params: &Params,
        f: impl FnOnce(&NodeContext<'_>) -> R,
    ) -> R {
        Self::standalone_recording(node_id, params, None, f)
    }

    /// [`NodeContext::standalone`] with a recorder (tests and benchmarks of recording).
    pub fn standalone_recording<R>(
        node_id: &str,
        params: &Params,
        recorder: Option<&Recorder>,
        f: impl FnOnce(&NodeContext<'_>) -> R,
    ) -> R {
        let cancel = AtomicBool::new(false);
        let scratch = std::env::temp_dir();
        let ctx = NodeContext {
            node_id,
            object: None,
            params,
            backend: None,
            base_dir: Path::new("."),
            scratch: &scratch,
            cancel: &cancel,
            progress: None,
            recorder,
            iteration: None,
        };
        f(&ctx)
    }
}
