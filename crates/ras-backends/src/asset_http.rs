//! `sam3d-http`: SAM 3D Objects behind a small HTTP service (`scripts/sam3d_service.py`).
//!
//! SAM 3D Objects has no ONNX path; it runs in Python beside its weights. The contract (ours,
//! versioned by the path):
//!
//! `POST {url}/v1/generate` with JSON
//! ```json
//! { "image_png_b64": "...",            // RGB8 PNG of the conditioning view
//!   "mask_png_b64": "...",             // 8-bit PNG, 255 = object
//!   "pointmap": { "width": W, "height": H, "data_b64": "..." } }   // optional: f32 LE x,y,z per
//!                                                                 // pixel, OpenCV camera frame
//! ```
//! answers `200` with
//! ```json
//! { "glb_b64": "...",                  // the asset, canonical frame (y up, +z front)
//!   "layout": { "rotation_xyzw": [x,y,z,w], "translation": [x,y,z], "scale": s } }
//! ```
//! `GET {url}/v1/health` answers `{"ok": true, "adapter": "..."}`; `ras models check` uses it
//! to tell a running service from a configured-but-absent one before a pipeline needs it.
//!
//! The layout maps the asset's canonical frame into the OpenCV camera frame of the view
//! (x right, y down, z forward), in the units of the point map. The service converts to and
//! from SAM 3D's PyTorch3D camera convention; errors come back as non-200 with
//! `{"error": "..."}`.

use std::time::Duration;

use base64::Engine;
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use ras_scene::{Image, Mask, Mesh, Sim3};
use serde::{Deserialize, Serialize};

use crate::{image_util, AssetGenerator, BackendError, GeneratedAsset};

/// Config of `sam3d-http` (`backends.asset` with `backend: sam3d-http`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Sam3dHttpConfig {
    /// Service root, e.g. `http://127.0.0.1:8765`.
    pub url: String,
    /// Generation takes tens of seconds per object on a GPU.
    pub timeout_s: f64,
}

impl Default for Sam3dHttpConfig {
    fn default() -> Self {
        Sam3dHttpConfig {
            url: "http://127.0.0.1:8765".into(),
            timeout_s: 600.0,
        }
    }
}

/// Client of the SAM 3D Objects service (protocol in the module docs).
pub struct Sam3dHttp {
    cfg: Sam3dHttpConfig,
    agent: ureq::Agent,
}

const NAME: &str = "sam3d-http";

#[derive(Deserialize)]
struct Layout {
    rotation_xyzw: [f64; 4],
    translation: [f64; 3],
    scale: f64,
}

#[derive(Deserialize)]
struct Reply {
    glb_b64: String,
    layout: Layout,
}

impl Sam3dHttp {
    /// A client for `cfg.url`; nothing is contacted until the first request.
    pub fn new(cfg: Sam3dHttpConfig) -> Sam3dHttp {
        let agent: ureq::Agent = ureq::Agent::config_builder()
            .timeout_global(Some(Duration::from_secs_f64(cfg.timeout_s)))
            .http_status_as_error(false)
            .build()
            .into();
        Sam3dHttp { cfg, agent }
    }

    fn url(&self) -> String {
        format!("{}/v1/generate", self.cfg.url.trim_end_matches('/'))
    }

    /// Asks the service whether it is up (short timeout); returns the adapter it runs.
    pub fn health(&self) -> Result<String, BackendError> {
        let url = format!("{}/v1/health", self.cfg.url.trim_end_matches('/'));
        let err = |message: String| BackendError::Http {
            backend: NAME.into(),
            url: url.clone(),
            message,
        };
        let agent: ureq::Agent = ureq::Agent::config_builder()
            .timeout_global(Some(Duration::from_secs(10)))
            .http_status_as_error(false)
            .build()
            .into();
        let resp = agent.get(&url).call().map_err(|e| {
            err(format!(
                "{e} (start it with: python3 scripts/sam3d_service.py --port PORT --adapter sam3d_objects_adapter:generate)"
            ))
        })?;
        let status = resp.status().as_u16();
        let text = resp
            .into_body()
            .read_to_string()
            .map_err(|e| err(e.to_string()))?;
        if status != 200 {
            return Err(err(format!(
                "HTTP {status}: {text} (is this the sam3d_service.py service?)"
            )));
        }
        let v: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| err(format!("bad reply: {e}")))?;
        if v.get("ok").and_then(|o| o.as_bool()) != Some(true) {
            return Err(err(format!("service is not ready: {text}")));
        }
        Ok(v.get("adapter")
            .and_then(|a| a.as_str())
            .unwrap_or("unknown adapter")
            .to_string())
    }

    fn err(&self, message: String) -> BackendError {
        BackendError::Http {
            backend: NAME.into(),
            url: self.url(),
            message,
        }
    }
}

/// All meshes of a GLB, with their node transforms applied, as one mesh.
fn merged_mesh(bytes: &[u8]) -> Result<Mesh, String> {
    let scene = ras_scene::gltf::read_glb(bytes).map_err(|e| e.to_string())?;
    let mut out = Mesh::default();
    let mut used = false;
    for (i, node) in scene.nodes.iter().enumerate() {
        let Some(m) = node.mesh else { continue };
        let (_, mesh) = scene.meshes.get(m).ok_or("node names a missing mesh")?;
        let world = scene.world_matrix(i);
        let mut mesh = mesh.clone();
        for p in &mut mesh.positions {
            let v = world * nalgebra::Vector4::new(p[0] as f64, p[1] as f64, p[2] as f64, 1.0);
            *p = [v.x as f32, v.y as f32, v.z as f32];
        }
        mesh.normals.clear();
        out.append(&mesh);
        used = true;
    }
    if !used {
        if let Some((_, m)) = scene.meshes.first() {
            return Ok(m.clone());
        }
        return Err("the GLB holds no mesh".into());
    }
    Ok(out)
}

impl AssetGenerator for Sam3dHttp {
    fn name(&self) -> &str {
        NAME
    }

    fn generate(
        &self,
        image: &Image,
        mask: &Mask,
        points: Option<&[[f32; 3]]>,
    ) -> Result<GeneratedAsset, BackendError> {
        let b64 = base64::engine::general_purpose::STANDARD;
        let png = image_util::encode_png(image).map_err(|e| self.err(e))?;
        let mask_png =
            image_util::encode_png(&image_util::mask_to_image(mask)).map_err(|e| self.err(e))?;
        let mut body = serde_json::json!({ "image_png_b64": b64.encode(png), "mask_png_b64": b64.encode(mask_png) });
        if let Some(pts) = points {
            let mut raw = Vec::with_capacity(pts.len() * 12);
            for p in pts {
                for c in p {
                    raw.extend_from_slice(&c.to_le_bytes());
                }
            }
            body["pointmap"] = serde_json::json!({ "width": image.width, "height": image.height, "data_b64": b64.encode(raw) });
        }
        let resp = self
            .agent
            .post(&self.url())
            .header("Content-Type", "application/json")
            .send_json(&body)
            .map_err(|e| {
                self.err(format!(
                    "{e} (is scripts/sam3d_service.py running at {}?)",
                    self.cfg.url
                ))
            })?;
        let status = resp.status().as_u16();
        let text = resp
            .into_body()
            .with_config()
            .limit(512 * 1024 * 1024)
            .read_to_string()
            .map_err(|e| self.err(e.to_string()))?;
        if status != 200 {
            let msg = serde_json::from_str::<serde_json::Value>(&text)
                .ok()
                .and_then(|v| v.get("error").and_then(|e| e.as_str()).map(String::from))
                .unwrap_or(text);
            return Err(self.err(format!("HTTP {status}: {msg}")));
        }
        let reply: Reply =
            serde_json::from_str(&text).map_err(|e| self.err(format!("bad reply: {e}")))?;
        let glb = b64
            .decode(reply.glb_b64.as_bytes())
            .map_err(|e| self.err(format!("bad glb_b64: {e}")))?;
        let mesh = merged_mesh(&glb).map_err(|e| self.err(format!("bad GLB: {e}")))?;
        let q = reply.layout.rotation_xyzw;
        let rotation = UnitQuaternion::from_quaternion(Quaternion::new(q[3], q[0], q[1], q[2]));
        if !(reply.layout.scale.is_finite() && reply.layout.scale > 0.0) {
            return Err(self.err(format!(
                "layout scale {} is not positive",
                reply.layout.scale
            )));
        }
        Ok(GeneratedAsset {
            mesh,
            object_to_camera: Sim3::new(
                reply.layout.scale,
                rotation,
                Vector3::from(reply.layout.translation),
            ),
        })
    }
}
