//! Run configuration: which model backend each node family uses, resource limits, fan-out policy.
//!
//! A config file is how a user swaps a foundation model without touching a graph:
//!
//! ```yaml
//! backends:                       # one section per backend family named in node manifests
//!   geometry: { backend: vggt-onnx, model: models/vggt-1b.onnx }
//!   vlm:      { backend: openai, base_url: http://127.0.0.1:8000/v1, model: Qwen/Qwen3-VL-8B-Instruct }
//! resources: { cpu: 2, gpu: 1, net: 4 }   # concurrent node runs per resource class
//! objects:   { concurrency: 4, on_failure: continue }   # per-object fan-out policy
//! plugins:   [ plugins/libmy_nodes.so ]  # external node libraries
//! set:       { "objects.pose.iterations": 3 }           # param overrides, as with --set
//! ```
//!
//! Relative paths inside a config resolve against the config file's folder.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    #[serde(default)]
    pub backends: BTreeMap<String, serde_json::Value>,
    #[serde(default)]
    pub resources: Resources,
    #[serde(default)]
    pub objects: ObjectPolicy,
    #[serde(default)]
    pub plugins: Vec<PathBuf>,
    #[serde(default)]
    pub set: BTreeMap<String, serde_json::Value>,
    /// The folder relative paths resolve against (the config file's folder; not read from YAML).
    #[serde(skip)]
    pub base_dir: PathBuf,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            backends: BTreeMap::new(),
            resources: Resources::default(),
            objects: ObjectPolicy::default(),
            plugins: Vec::new(),
            set: BTreeMap::new(),
            base_dir: PathBuf::from("."),
        }
    }
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Resources {
    /// Concurrent CPU node runs; also the worker pool size. Default: available cores.
    #[serde(default = "cores")]
    pub cpu: usize,
    /// Concurrent GPU/renderer node runs.
    #[serde(default = "one")]
    pub gpu: usize,
    /// Concurrent network/service calls.
    #[serde(default = "four")]
    pub net: usize,
}

impl Default for Resources {
    fn default() -> Self {
        Resources {
            cpu: cores(),
            gpu: 1,
            net: 4,
        }
    }
}

fn cores() -> usize {
    std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(2)
}
fn one() -> usize {
    1
}
fn four() -> usize {
    4
}

/// What a `map` does per element.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectPolicy {
    /// Elements processed at once by one `map` (a graph may override with `concurrency:`).
    #[serde(default = "four")]
    pub concurrency: usize,
    #[serde(default)]
    pub on_failure: OnFailure,
}

impl Default for ObjectPolicy {
    fn default() -> Self {
        ObjectPolicy {
            concurrency: 4,
            on_failure: OnFailure::Continue,
        }
    }
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OnFailure {
    /// Report the failed object and gather the others (the default: one bad object should not
    /// cost a whole scene).
    #[default]
    Continue,
    /// Fail the whole run.
    Abort,
}

#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read config {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("config {path}: {message}")]
    Parse { path: PathBuf, message: String },
}

impl Config {
    pub fn load(path: &Path) -> Result<Config, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.into(),
            source,
        })?;
        let mut c: Config = serde_yaml_ng::from_str(&text).map_err(|e| ConfigError::Parse {
            path: path.into(),
            message: e.to_string(),
        })?;
        c.base_dir = path
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_else(|| PathBuf::from("."));
        if c.base_dir.as_os_str().is_empty() {
            c.base_dir = PathBuf::from(".");
        }
        Ok(c)
    }

    /// The backend section a node names, if configured.
    pub fn backend(&self, section: &str) -> Option<&serde_json::Value> {
        self.backends.get(section)
    }
}
