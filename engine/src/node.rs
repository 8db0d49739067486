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
    fn manifest(&self) -> &NodeManifest;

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
    #[error("input port `{port}`: {message}")]
    Input { port: String, message: String },
    #[error("param `{param}`: {message}")]
    Param { param: String, message: String },
    #[error("backend `{backend}`{}: {message}", file.as_ref().map(|f| format!(" (file {})", f.display())).unwrap_or_default())]
    Backend {
        backend: String,
        file: Option<PathBuf>,
        message: String,
    },
    #[error("{0}")]
    Failed(String),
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
    pub fn input(port: &str, message: impl Into<String>) -> Self {
        NodeError::Input {
            port: port.to_string(),
            message: message.into(),
        }
    }

    pub fn failed(message: impl Into<String>) -> Self {
        NodeError::Failed(message.into())
    }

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
    pub values: BTreeMap<String, Arc<Value>>,
}

impl NodeInputs {
    pub fn get(&self, port: &str) -> Result<&Value, NodeError> {
        self.values
            .get(port)
            .map(|v| v.as_ref())
            .ok_or_else(|| NodeError::input(port, "not connected"))
    }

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
    pub values: BTreeMap<String, Value>,
    /// Set when the node fell back instead of computing its real result (for example a VLM
    /// query that failed and was answered with `none`). Degraded outputs are used by this run
    /// but never become cache hits, so the next run tries again; `run.json` says `degraded`.
    pub degraded: Option<String>,
}

impl NodeOutputs {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn with(mut self, port: &str, v: Value) -> Self {
        self.values.insert(port.to_string(), v);
        self
    }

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
