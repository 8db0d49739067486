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
//!
//! **Overlays.** `extends: other.yaml` (relative to the file) loads that config first and lays
//! this one over it: mappings merge key by key, anything else is replaced, and a
//! `backends.<section>` naming another `backend` replaces the whole section (the other
//! backend's fields would not fit). Errors name the file that wrote the offending key.
//!
//! **Validation before any node runs.** [`Config::validate`] checks every `backends.<section>`
//! against a [`BackendCatalog`] (the backend registry): unknown backend names, unknown fields
//! and out-of-range knobs are errors naming file:line, section and field; a section some node
//! of the graph needs is required (there is no default backend).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::graph::SourceMap;

/// What the engine needs to know about backends without knowing any: which config sections
/// are valid, and which files a configured backend reads. Implemented by the backend registry.
pub trait BackendCatalog: Send + Sync {
    /// The files the backend configured by `config` (a whole `backends.<section>`) reads, by
    /// config field, resolved against `base`. Their content digests, not the paths, enter the
    /// cache key of every node that uses the section.
    fn files(
        &self,
        section: &str,
        config: &serde_json::Value,
        base: &Path,
    ) -> Vec<(String, PathBuf)>;

    /// Checks a section completely; `None` when the catalog knows no backend of that section
    /// (a plugin's own section, accepted as written). The error names the field if it can.
    fn check(
        &self,
        section: &str,
        config: &serde_json::Value,
    ) -> Option<Result<(), (Option<String>, String)>>;
}

/// The catalog a config was validated against (none for configs built in code).
#[derive(Clone, Default)]
pub struct CatalogRef(pub Option<Arc<dyn BackendCatalog>>);

impl std::fmt::Debug for CatalogRef {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(if self.0.is_some() {
            "CatalogRef(..)"
        } else {
            "CatalogRef(None)"
        })
    }
}

/// The files a config was read from, most derived first, with their key positions.
#[derive(Clone, Debug, Default)]
pub struct Sources(pub Vec<(PathBuf, SourceMap)>);

/// A run configuration (`--config FILE`, possibly `extends:` layers): which backend serves each
/// model role, how much runs at once, which plugins load, and graph param overrides. Nothing in
/// it enters a cache key except through what it selects (backend config, overrides).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// Backend section (`vlm`, `segment`, `match`, ...) -> `{ backend: NAME, ... }`, checked by
    /// the backend registry, not here.
    #[serde(default)]
    pub backends: BTreeMap<String, serde_json::Value>,
    /// Concurrency bounds per resource class.
    #[serde(default)]
    pub resources: Resources,
    /// How `map` scopes fan out over objects and what a failed object does.
    #[serde(default)]
    pub objects: ObjectPolicy,
    /// Plugin libraries to load (relative paths resolve against the config file's folder).
    #[serde(default)]
    pub plugins: Vec<PathBuf>,
    /// Param overrides, as `--set` takes them (`name` or `node.param`).
    #[serde(default)]
    pub set: BTreeMap<String, serde_json::Value>,
    /// The folder relative paths resolve against (the config file's folder; not read from YAML).
    #[serde(skip)]
    pub base_dir: PathBuf,
    /// The catalog [`Config::validate`] checked this config against (not read from YAML).
    #[serde(skip)]
    pub catalog: CatalogRef,
    /// Where each key came from, so errors name `file:line` (not read from YAML).
    #[serde(skip)]
    pub sources: Sources,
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
            catalog: CatalogRef::default(),
            sources: Sources::default(),
        }
    }
}

/// How many node runs of each resource class may run at once (the executor's semaphores).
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
    /// What a failed element does to its map (default: [`OnFailure::Continue`]).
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

/// What a `map` does when one element's body fails.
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

/// Why a config could not be loaded; every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file (or one it extends) could not be read.
    #[error("cannot read config {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The YAML does not parse.
    #[error("config {path}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The parser's message.
        message: String,
    },
    /// A key of the config is wrong: `file:line: where: what`.
    #[error("{}:{line}: {place}: {message}", file.display())]
    Invalid {
        /// The layer that set the key.
        file: PathBuf,
        /// 1-based line of the key in that file.
        line: usize,
        /// The key's dotted path (`resources.gpu`).
        place: String,
        /// What is wrong with it.
        message: String,
    },
}

/// Overlays deeper than this are refused (and so is a cycle).
const MAX_EXTENDS: usize = 8;

/// `over` laid over `base` (see the module docs).
fn merge(base: &mut serde_json::Value, over: serde_json::Value, path: &[&str]) {
    use serde_json::Value;
    match (base, over) {
        (Value::Object(b), Value::Object(o)) => {
            // A backend section naming another backend replaces the base's section.
            let replaces = path.len() == 2
                && path[0] == "backends"
                && o.get("backend").is_some()
                && o.get("backend") != b.get("backend");
            if replaces {
                *b = o;
                return;
            }
            for (k, v) in o {
                let mut p = path.to_vec();
                p.push(&k);
                match b.get_mut(&k) {
                    Some(slot) => merge(slot, v, &p),
                    None => {
                        b.insert(k.clone(), v);
                    }
                }
            }
        }
        (b, o) => *b = o,
    }
}

/// One file's YAML as JSON, and the files it extends (most derived first).
fn load_layers(
    path: &Path,
    chain: &mut Vec<PathBuf>,
) -> Result<(serde_json::Value, Vec<(PathBuf, SourceMap)>), ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
        path: path.into(),
        source,
    })?;
    let yaml: serde_yaml_ng::Value =
        serde_yaml_ng::from_str(&text).map_err(|e| ConfigError::Parse {
            path: path.into(),
            message: e.to_string(),
        })?;
    let mut json = match serde_json::to_value(yaml).map_err(|e| ConfigError::Parse {
        path: path.into(),
        message: e.to_string(),
    })? {
        serde_json::Value::Null => serde_json::json!({}),
        v @ serde_json::Value::Object(_) => v,
        _ => {
            return Err(ConfigError::Parse {
                path: path.into(),
                message: "a config is a mapping (backends:, resources:, objects:, plugins:, set:)"
                    .into(),
            })
        }
    };
    let map = SourceMap::scan(&text);
    let mut layers = vec![(path.to_path_buf(), map)];
    let Some(ext) = json.as_object_mut().and_then(|m| m.remove("extends")) else {
        return Ok((json, layers));
    };
    let line = layers[0].1.line_of(&["extends"]).unwrap_or(1);
    let invalid = |message: String| ConfigError::Invalid {
        file: path.into(),
        line,
        place: "extends".into(),
        message,
    };
    let Some(ext) = ext.as_str() else {
        return Err(invalid("must be the path of another config file".into()));
    };
    let base_path = path.parent().unwrap_or(Path::new(".")).join(ext);
    let canon = std::fs::canonicalize(&base_path)
        .map_err(|e| invalid(format!("cannot read {}: {e}", base_path.display())))?;
    if chain.contains(&canon) {
        return Err(invalid(format!(
            "{} extends itself (through {})",
            base_path.display(),
            chain
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(" -> ")
        )));
    }
    if chain.len() >= MAX_EXTENDS {
        return Err(invalid(format!(
            "more than {MAX_EXTENDS} levels of `extends`"
        )));
    }
    chain.push(canon);
    let (mut base, base_layers) = load_layers(&base_path, chain)?;
    merge(&mut base, json, &[]);
    layers.extend(base_layers);
    Ok((base, layers))
}

impl Config {
    /// Reads a config and the layers it `extends`, merged (the most derived wins key by key),
    /// into typed fields; an unknown or mistyped key is an error naming its file and line.
    /// Relative paths later resolve against this file's folder (`base_dir`). Backend sections
    /// are checked separately by [`Config::validate`], against a catalog.
    pub fn load(path: &Path) -> Result<Config, ConfigError> {
        let mut chain = std::fs::canonicalize(path).into_iter().collect();
        let (json, layers) = load_layers(path, &mut chain)?;
        let sources = Sources(layers);
        let mut c: Config = match serde_json::from_value(json.clone()) {
            Ok(c) => c,
            Err(e) => {
                // Name the top-level key at fault (every key has a default, so each is tried
                // alone), and the file and line that wrote it.
                let msg = e.to_string();
                let key = json.as_object().and_then(|m| {
                    m.iter().find_map(|(k, v)| {
                        let one = serde_json::json!({ k.clone(): v.clone() });
                        serde_json::from_value::<Config>(one)
                            .is_err()
                            .then(|| k.clone())
                    })
                });
                let (file, line) = match &key {
                    Some(k) => sources.locate(&[k.as_str()]),
                    None => (path.to_path_buf(), 1),
                };
                return Err(ConfigError::Invalid {
                    file,
                    line,
                    place: key
                        .map(|k| format!("`{k}`"))
                        .unwrap_or_else(|| "config".into()),
                    message: msg,
                });
            }
        };
        c.sources = sources;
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

    /// Validates the config against `catalog` (kept for cache keys) before anything runs.
    /// `needed` lists, for every node of the graph that names a backend section, the section
    /// and a description of the node (`node `segment` (segment.track)`).
    pub fn validate(
        &mut self,
        catalog: Arc<dyn BackendCatalog>,
        needed: &[(String, String)],
    ) -> Result<(), ConfigError> {
        for (section, who) in needed {
            if !self.backends.contains_key(section) {
                let (file, line) = self.sources.locate(&["backends"]);
                return Err(ConfigError::Invalid {
                    file: if self.sources.0.is_empty() {
                        PathBuf::from("(no --config given)")
                    } else {
                        file
                    },
                    line,
                    place: format!("backends.{section}"),
                    message: format!(
                        "missing: {who} needs a `backends.{section}` section saying which backend to use (there is no default; configs/synthetic.yaml has the simulated ones, configs/real-models.yaml the real models)"
                    ),
                });
            }
        }
        for (section, cfg) in &self.backends {
            let place = |field: &Option<String>| match field {
                Some(f) => format!("section `backends.{section}`, field `{f}`"),
                None => format!("section `backends.{section}`"),
            };
            match catalog.check(section, cfg) {
                Some(Ok(())) => {}
                Some(Err((field, message))) => {
                    let mut path = vec!["backends", section.as_str()];
                    if let Some(f) = &field {
                        path.push(f);
                    }
                    let (file, line) = self.sources.locate(&path);
                    return Err(ConfigError::Invalid {
                        file,
                        line,
                        place: place(&field),
                        message,
                    });
                }
                None if needed.iter().any(|(s, _)| s == section) => {}
                None => {
                    let (file, line) = self.sources.locate(&["backends", section]);
                    return Err(ConfigError::Invalid {
                        file,
                        line,
                        place: place(&None),
                        message: "no backend and no node of this graph has this section (geometry, segment, match, asset, vlm, or a plugin node's own)".into(),
                    });
                }
            }
        }
        self.catalog = CatalogRef(Some(catalog));
        Ok(())
    }

    /// What of a backend section enters a cache key: the section without its path-valued
    /// fields, and those fields' files (whose digests the caller adds). Without a catalog,
    /// the section as written.
    pub fn backend_key(
        &self,
        section: &str,
        cfg: &serde_json::Value,
    ) -> (serde_json::Value, Vec<(String, PathBuf)>) {
        let Some(catalog) = &self.catalog.0 else {
            return (cfg.clone(), Vec::new());
        };
        let files = catalog.files(section, cfg, &self.base_dir);
        let mut key = cfg.clone();
        if let Some(m) = key.as_object_mut() {
            for (field, _) in &files {
                m.remove(field);
            }
        }
        (key, files)
    }
}

impl Sources {
    /// The file and line that wrote key `path` (the most derived file that has it, else the
    /// nearest ancestor key's), for error messages.
    pub fn locate(&self, path: &[&str]) -> (PathBuf, usize) {
        for n in (1..=path.len()).rev() {
            for (file, map) in &self.0 {
                if let Some(line) = map.line_exact(&path[..n]) {
                    return (file.clone(), line);
                }
            }
        }
        match self.0.first() {
            Some((file, _)) => (file.clone(), 1),
            None => (PathBuf::from("(no --config given)"), 0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    struct OnlyRates;
    impl BackendCatalog for OnlyRates {
        fn files(&self, _: &str, cfg: &serde_json::Value, base: &Path) -> Vec<(String, PathBuf)> {
            cfg.get("ground_truth")
                .and_then(|g| g.as_str())
                .map(|g| vec![("ground_truth".to_string(), base.join(g))])
                .unwrap_or_default()
        }
        fn check(
            &self,
            section: &str,
            cfg: &serde_json::Value,
        ) -> Option<Result<(), (Option<String>, String)>> {
            (section == "vlm" || section == "match").then(|| {
                match cfg.get("miss_rate").and_then(|r| r.as_f64()) {
                    Some(r) if r > 1.0 => Err((Some("miss_rate".into()), "out of range".into())),
                    _ => Ok(()),
                }
            })
        }
    }

    fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    #[test]
    fn overlays_merge_and_errors_name_the_file_that_wrote_the_key() {
        let t = tempfile::tempdir().unwrap();
        write(
            t.path(),
            "base.yaml",
            "backends:\n  vlm: { backend: sim, miss_rate: 0.1, seed: 3 }\n  match: { backend: sim, noise_px: 1 }\nobjects: { concurrency: 2 }\n",
        );
        let over = write(
            t.path(),
            "over.yaml",
            "extends: base.yaml\nbackends:\n  vlm: { miss_rate: 7.5 }\n  match: { backend: classical }\n",
        );
        let mut c = Config::load(&over).unwrap();
        assert_eq!(c.backends["vlm"]["seed"], 3);
        assert_eq!(c.backends["vlm"]["miss_rate"], 7.5);
        assert_eq!(
            c.backends["match"],
            serde_json::json!({ "backend": "classical" })
        );
        assert_eq!(c.objects.concurrency, 2);
        let e = c
            .validate(Arc::new(OnlyRates), &[("vlm".into(), "node `d`".into())])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("over.yaml:3: section `backends.vlm`, field `miss_rate`"),
            "{e}"
        );
    }

    #[test]
    fn a_needed_section_is_required_and_unknown_keys_are_refused() {
        let t = tempfile::tempdir().unwrap();
        let p = write(t.path(), "c.yaml", "backends:\n  vlm: { backend: sim }\n");
        let mut c = Config::load(&p).unwrap();
        let e = c
            .validate(
                Arc::new(OnlyRates),
                &[("segment".into(), "node `s` (segment.track)".into())],
            )
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("c.yaml:1: backends.segment: missing: node `s`"),
            "{e}"
        );
        let p = write(
            t.path(),
            "d.yaml",
            "objects: { concurrency: 2 }\nresource: {}\n",
        );
        let e = Config::load(&p).unwrap_err().to_string();
        assert!(e.contains("d.yaml:2: `resource`"), "{e}");
        let p = write(t.path(), "e.yaml", "extends: e.yaml\n");
        let e = Config::load(&p).unwrap_err().to_string();
        assert!(e.contains("extends itself"), "{e}");
    }

    #[test]
    fn path_fields_leave_the_key_for_their_files() {
        let t = tempfile::tempdir().unwrap();
        let p = write(
            t.path(),
            "c.yaml",
            "backends:\n  vlm: { backend: sim, ground_truth: scene, miss_rate: 0.2 }\n",
        );
        let mut c = Config::load(&p).unwrap();
        c.validate(Arc::new(OnlyRates), &[]).unwrap();
        let (key, files) = c.backend_key("vlm", &c.backends["vlm"].clone());
        assert_eq!(
            key,
            serde_json::json!({ "backend": "sim", "miss_rate": 0.2 })
        );
        assert_eq!(
            files,
            vec![("ground_truth".to_string(), t.path().join("scene"))]
        );
    }
}
