//! Constructing the configured backend of a node from its `backends.<section>` config.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

use ras_backends::vlm_openai::{OpenAiVlm, OpenAiVlmConfig};
use ras_backends::vlm_sim_server::{SimFaults, SimVlmServer};
use ras_backends::Vlm;
use ras_engine::NodeError;

use crate::sim;
use crate::sim::vlm::{SimVlm, SimVlmConfig};

pub fn backend_name(cfg: Option<&serde_json::Value>) -> String {
    cfg.and_then(|c| c.get("backend"))
        .and_then(|b| b.as_str())
        .unwrap_or("sim")
        .to_string()
}

pub fn parse<T: serde::de::DeserializeOwned + Default>(
    section: &str,
    cfg: Option<&serde_json::Value>,
) -> Result<T, NodeError> {
    match cfg {
        Some(v) => serde_json::from_value(v.clone())
            .map_err(|e| NodeError::backend(section, None, format!("bad config: {e}"))),
        None => Ok(T::default()),
    }
}

/// The VLM of `backends.vlm`:
/// - `openai`: an OpenAI-compatible server (vLLM, SGLang, llama.cpp, Ollama) — the real path;
/// - `sim`: the simulated VLM served on a local port over the same protocol, and queried by the
///   same `openai` client, so the default pipeline exercises the real client end to end;
/// - `sim-inprocess`: the simulated VLM called directly (no HTTP), for debugging.
pub fn vlm(
    cfg: Option<&serde_json::Value>,
    scene_dir: &Option<String>,
) -> Result<Arc<dyn Vlm>, NodeError> {
    let bad = |e: ras_backends::BackendError| NodeError::backend("vlm", None, e.to_string());
    match backend_name(cfg).as_str() {
        "openai" => {
            let mut c = cfg.cloned().unwrap_or_default();
            if let Some(m) = c.as_object_mut() {
                m.remove("backend");
            }
            let oc: OpenAiVlmConfig = serde_json::from_value(c)
                .map_err(|e| NodeError::backend("vlm", None, format!("bad openai config: {e}")))?;
            Ok(Arc::new(OpenAiVlm::new(oc).map_err(bad)?))
        }
        name @ ("sim" | "sim-inprocess") => {
            let mut c = cfg.cloned().unwrap_or_else(|| serde_json::json!({}));
            let client: Option<serde_json::Value> =
                c.as_object_mut().and_then(|m| m.remove("client"));
            let sc: SimVlmConfig = serde_json::from_value(c)
                .map_err(|e| NodeError::backend("vlm", None, format!("bad sim config: {e}")))?;
            let dir = sim::require_scene_dir(scene_dir, "vlm")?;
            let key = format!("{dir}\n{}", serde_json::to_string(&cfg).unwrap_or_default());
            let sim_vlm = {
                static SIMS: OnceLock<Mutex<HashMap<String, Arc<SimVlm>>>> = OnceLock::new();
                let mut map = SIMS
                    .get_or_init(Default::default)
                    .lock()
                    .expect("sim vlm cache");
                match map.get(&key) {
                    Some(s) => s.clone(),
                    None => {
                        let s = Arc::new(SimVlm::new(sim::scene(&dir)?, sc).map_err(bad)?);
                        map.insert(key.clone(), s.clone());
                        s
                    }
                }
            };
            if name == "sim-inprocess" {
                return Ok(sim_vlm);
            }
            // One server per scene and config for the life of the process.
            static SERVERS: OnceLock<Mutex<HashMap<String, SimVlmServer>>> = OnceLock::new();
            let mut servers = SERVERS
                .get_or_init(Default::default)
                .lock()
                .expect("sim server cache");
            if !servers.contains_key(&key) {
                let server = SimVlmServer::start(sim_vlm, "sim-vlm", SimFaults::default())
                    .map_err(|e| {
                        NodeError::backend(
                            "vlm",
                            None,
                            format!("cannot start the simulated VLM server: {e}"),
                        )
                    })?;
                servers.insert(key.clone(), server);
            }
            let base_url = servers[&key].base_url();
            let mut oc: OpenAiVlmConfig = match client {
                Some(c) => serde_json::from_value(c).map_err(|e| {
                    NodeError::backend("vlm", None, format!("bad sim client config: {e}"))
                })?,
                None => OpenAiVlmConfig {
                    timeout_s: 30.0,
                    ..OpenAiVlmConfig::default()
                },
            };
            oc.base_url = base_url;
            oc.model = "sim-vlm".into();
            Ok(Arc::new(OpenAiVlm::new(oc).map_err(bad)?))
        }
        other => Err(NodeError::backend(
            "vlm",
            None,
            format!("unknown vlm backend `{other}` (available: openai, sim, sim-inprocess)"),
        )),
    }
}

/// A real backend's config: the section without `backend`, with relative `model`/`dir` paths
/// resolved against the config file's folder.
pub fn real_config<T: serde::de::DeserializeOwned>(
    section: &str,
    cfg: Option<&serde_json::Value>,
    base: &std::path::Path,
) -> Result<T, NodeError> {
    let mut c = cfg.cloned().unwrap_or_else(|| serde_json::json!({}));
    if let Some(m) = c.as_object_mut() {
        m.remove("backend");
        for key in ["model", "dir"] {
            if let Some(serde_json::Value::String(p)) = m.get(key) {
                let path = std::path::Path::new(p);
                if path.is_relative() {
                    m.insert(
                        key.to_string(),
                        serde_json::Value::String(base.join(path).display().to_string()),
                    );
                }
            }
        }
    }
    serde_json::from_value(c)
        .map_err(|e| NodeError::backend(section, None, format!("bad config: {e}")))
}

/// Model files named by a backend section (`model:` file, `dir:` folder), for cache keys.
pub fn model_paths(
    cfg: Option<&serde_json::Value>,
    base: &std::path::Path,
) -> Vec<std::path::PathBuf> {
    let Some(m) = cfg.and_then(|c| c.as_object()) else {
        return Vec::new();
    };
    ["model", "dir"]
        .iter()
        .filter_map(|k| m.get(*k).and_then(|v| v.as_str()))
        .map(|p| {
            let path = std::path::Path::new(p);
            if path.is_relative() {
                base.join(path)
            } else {
                path.to_path_buf()
            }
        })
        .collect()
}

/// The matcher of `backends.match` when it is a real one (`classical`, `mast3r-onnx`);
/// `Ok(None)` for `sim`. Unconfigured means `classical`.
pub fn matcher(
    cfg: Option<&serde_json::Value>,
    base: &std::path::Path,
) -> Result<Option<Arc<dyn ras_backends::Matcher>>, NodeError> {
    use ras_backends::mast3r_onnx::{Mast3rOnnx, Mast3rOnnxConfig};
    use ras_backends::matcher_classical::{ClassicalMatcher, ClassicalMatcherConfig};
    // With no `backends.match` section the weight-free classical matcher is used: it is the one
    // matcher that works on any input without a model file or ground truth.
    let name = if cfg.is_none() {
        "classical".to_string()
    } else {
        backend_name(cfg)
    };
    match name.as_str() {
        "sim" => Ok(None),
        "classical" => {
            let c: ClassicalMatcherConfig = real_config("match", cfg, base)?;
            Ok(Some(Arc::new(ClassicalMatcher::new(c))))
        }
        "mast3r-onnx" => {
            let c: Mast3rOnnxConfig = real_config("match", cfg, base)?;
            // One session per process and config: every object's alignment node asks for the
            // matcher, and reloading MASt3R (a 1-3 GB file, its GPU memory and CUDA kernel
            // selection) per object cost more than its matching; sessions serialise their runs.
            static LOADED: OnceLock<Mutex<HashMap<String, Arc<Mast3rOnnx>>>> = OnceLock::new();
            let key = serde_json::to_string(&c).unwrap_or_default();
            let mut loaded = LOADED
                .get_or_init(Default::default)
                .lock()
                .unwrap_or_else(|e| e.into_inner());
            if let Some(m) = loaded.get(&key) {
                return Ok(Some(m.clone()));
            }
            let m = Arc::new(
                Mast3rOnnx::new(c).map_err(|e| NodeError::backend("match", None, e.to_string()))?,
            );
            loaded.insert(key, m.clone());
            Ok(Some(m))
        }
        other => Err(NodeError::backend(
            "match",
            None,
            format!("unknown matcher backend `{other}` (available: sim, classical, mast3r-onnx)"),
        )),
    }
}

/// The outcome of loading one configured backend (`ras models check`).
#[derive(Debug, Clone)]
pub struct BackendCheck {
    pub section: String,
    pub backend: String,
    pub ok: bool,
    pub message: String,
}

/// Loads every configured backend the way the nodes would (model files opened and their
/// tensor names checked; servers contacted), without running a pipeline.
pub fn check_all(config: &ras_engine::Config) -> Vec<BackendCheck> {
    use ras_backends::sam3_onnx::{Sam3Onnx, Sam3OnnxConfig};
    use ras_backends::vggt_onnx::{VggtOnnx, VggtOnnxConfig};
    let base = config.base_dir.as_path();
    let mut out = Vec::new();
    for section in ["geometry", "segment", "match", "asset", "vlm"] {
        let cfg = config.backend(section);
        let backend = if section == "match" && cfg.is_none() {
            "classical".to_string()
        } else {
            backend_name(cfg)
        };
        let result: Result<String, String> = match (section, backend.as_str()) {
            (_, "sim") | ("vlm", "sim-inprocess") => Ok("simulated backend: runs on C3DR-Synth scene inputs only (reads their ground truth)".into()),
            ("geometry", "vggt-onnx") => real_config::<VggtOnnxConfig>(section, cfg, base).map_err(|e| e.to_string()).and_then(|c| VggtOnnx::new(c).map(|m| m.summary()).map_err(|e| e.to_string())),
            ("segment", "sam3-onnx") => real_config::<Sam3OnnxConfig>(section, cfg, base).map_err(|e| e.to_string()).and_then(|c| Sam3Onnx::new(c).map(|m| m.summary()).map_err(|e| e.to_string())),
            ("asset", "sam3d-http") => real_config::<ras_backends::asset_http::Sam3dHttpConfig>(section, cfg, base).map_err(|e| e.to_string()).and_then(|c| ras_backends::asset_http::Sam3dHttp::new(c.clone()).health().map(|a| format!("service at {} is up (adapter {a})", c.url)).map_err(|e| e.to_string())),
            ("match", "mast3r-onnx") => real_config::<ras_backends::mast3r_onnx::Mast3rOnnxConfig>(section, cfg, base).map_err(|e| e.to_string()).and_then(|c| ras_backends::mast3r_onnx::Mast3rOnnx::new(c).map(|m| m.summary()).map_err(|e| e.to_string())),
            ("match", _) => matcher(cfg, base).map(|_| "matcher ready".to_string()).map_err(|e| e.to_string()),
            ("vlm", "openai") => vlm(cfg, &None).map_err(|e| e.to_string()).and_then(|v| {
                let img = ras_scene::Image::new(64, 48, 3);
                v.discover(&img, &[]).map(|objs| format!("server answered a discovery prompt ({} objects in a blank image)", objs.len())).map_err(|e| e.to_string())
            }),
            (s, b) => Err(format!("backend `{b}` is not available for `{s}`")),
        };
        let (ok, message) = match result {
            Ok(m) => (true, m),
            Err(m) => (false, m),
        };
        out.push(BackendCheck {
            section: section.into(),
            backend,
            ok,
            message,
        });
    }
    out
}
