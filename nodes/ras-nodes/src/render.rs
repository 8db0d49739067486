//! The process-wide renderer shared by alignment, previews and metrics.
//!
//! Creating a wgpu device costs hundreds of milliseconds and GPU memory, so one renderer
//! serves every node; it is internally synchronised, and GPU nodes are bounded by the `gpu`
//! resource class anyway.

pub mod views;

use std::collections::VecDeque;
use std::sync::{Arc, Mutex, OnceLock};

use ras_engine::{NodeError, Value};
use ras_render::{MeshHandle, Renderer};

use crate::data::{Asset, PortData};

/// The process-wide renderer, created on first use; later calls get the same one, or the same error.
pub fn renderer() -> Result<Arc<Renderer>, NodeError> {
    static R: OnceLock<Result<Arc<Renderer>, String>> = OnceLock::new();
    R.get_or_init(|| Renderer::new().map(Arc::new).map_err(|e| e.to_string()))
        .clone()
        .map_err(|e| {
            NodeError::failed(format!(
                "no renderer: {e} (install mesa-vulkan-drivers for CPU rendering)"
            ))
        })
}

/// How many uploaded assets [`upload_asset`] keeps: enough for every object aligning at once.
const UPLOADS_KEPT: usize = 16;

/// The GPU mesh of an `Asset` value, uploaded once per content. `render.views` runs once per
/// iteration on the same asset; decoding the mesh and uploading it again each time was a good
/// part of what the Stage 4 node graph cost over the coarse node, which uploads once. Keyed by
/// the value's bytes (BLAKE3), never by where it came from, so a hit is the same mesh.
pub fn upload_asset(r: &Renderer, v: &Value, port: &str) -> Result<MeshHandle, NodeError> {
    static UPLOADS: Mutex<VecDeque<([u8; 32], MeshHandle)>> = Mutex::new(VecDeque::new());
    let key = ras_engine::hash::hash_value(v).0;
    if let Some((_, h)) = UPLOADS
        .lock()
        .expect("upload cache lock")
        .iter()
        .find(|(k, _)| *k == key)
    {
        return Ok(h.clone());
    }
    let asset = Asset::from_value(v, port)?;
    let handle = r
        .upload(&asset.mesh)
        .map_err(|e| NodeError::failed(format!("upload: {e}")))?;
    let mut kept = UPLOADS.lock().expect("upload cache lock");
    if kept.len() >= UPLOADS_KEPT {
        kept.pop_front();
    }
    kept.push_back((key, handle.clone()));
    Ok(handle)
}
