//! Constructing the configured backend of a node from its `backends.<section>` config.

use std::sync::Arc;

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

/// The VLM of `backends.vlm`.
pub fn vlm(
    cfg: Option<&serde_json::Value>,
    scene_dir: &Option<String>,
) -> Result<Arc<dyn Vlm>, NodeError> {
    match backend_name(cfg).as_str() {
        "sim" => {
            let c: SimVlmConfig = parse("vlm", cfg)?;
            let dir = sim::require_scene_dir(scene_dir, "vlm")?;
            let scene = sim::scene(&dir)?;
            Ok(Arc::new(SimVlm::new(scene, c).map_err(|e| {
                NodeError::backend("vlm", None, e.to_string())
            })?))
        }
        other => Err(NodeError::backend(
            "vlm",
            None,
            format!("unknown vlm backend `{other}` (available: sim)"),
        )),
    }
}
