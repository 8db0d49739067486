//! Reading a prediction folder written by `ras run` (`export.scene` + engine outputs).
//!
//! Parsing is deliberately tolerant of *extra* fields (the exporter adds provenance, alignment
//! history, ...) but strict about what the metrics need: every object must have a readable mesh
//! and a finite pose. A missing `run.json` or `categories` output is not an error: older runs
//! and other methods' outputs lack them, and only the timing / discovery columns depend on them.

use std::path::{Path, PathBuf};

use nalgebra::{Matrix4, Point3};
use ras_scene::scene_json::{Pose, SceneJson};
use ras_scene::{Mesh, Sim3};
use serde::Deserialize;

use crate::error::EvalError;

/// The scene-graph edge and wall types of `scene.json`, shared with the exporter.
pub use ras_scene::{Relation, Wall};

/// A predicted object: canonical mesh and its canonical -> room pose.
#[derive(Clone, Debug)]
pub struct PredObject {
    /// Object id in `scene.json` (the ids relations name).
    pub id: u64,
    /// Label the pipeline gave it.
    pub label: String,
    /// Canonical mesh from `objects/*.glb`.
    pub mesh: Mesh,
    /// Canonical → room frame.
    pub pose: Sim3,
}

impl PredObject {
    /// The mesh placed in the room frame.
    pub fn posed_mesh(&self) -> Mesh {
        let mut m = self.mesh.clone();
        m.transform(&self.pose);
        m
    }
}

/// One record of `run.json` (`ras.run/1`), the fields timing needs.
#[derive(Clone, Debug, Deserialize)]
pub struct RunNode {
    /// Node type (`type` in `run.json`), e.g. `asset.generate`.
    #[serde(rename = "type")]
    pub type_name: String,
    /// `computed`, `cached`, `degraded`, `failed` or `skipped`.
    #[serde(default)]
    pub status: String,
    /// Wall seconds this run spent on the node (a cache hit's lookup time).
    #[serde(default)]
    pub seconds: f64,
    /// For a cached node: the compute seconds the cache saved (its original run's time).
    #[serde(default)]
    pub saved_seconds: Option<f64>,
}

/// `run.json` as far as evaluation reads it.
#[derive(Clone, Debug, Deserialize)]
pub struct RunFile {
    /// Path of the graph file the run executed.
    #[serde(default)]
    pub graph: String,
    /// `ok`, `degraded`, `failed` or `interrupted`.
    #[serde(default)]
    pub status: String,
    /// Wall seconds of the whole run.
    pub seconds: f64,
    /// One record per node run (every `map` item counts).
    #[serde(default)]
    pub nodes: Vec<RunNode>,
}

/// The discovery registry (`categories` graph output), when the run exported it.
#[derive(Clone, Debug, PartialEq)]
pub struct CategoryList {
    /// Discovered category names, in registry order.
    pub labels: Vec<String>,
    /// VLM queries the discovery stage made, when recorded.
    pub queries: Option<u64>,
    /// Where the list came from (file path or "caller").
    pub source: String,
}

/// Everything read from a prediction folder.
#[derive(Clone, Debug)]
pub struct Prediction {
    /// The prediction folder.
    pub dir: PathBuf,
    /// Every object of `scene.json`, with its mesh.
    pub objects: Vec<PredObject>,
    /// The scene graph's edges (support, attachment, embedding).
    pub relations: Vec<Relation>,
    /// Room walls of `scene.json` (for the wall-penetration check).
    pub walls: Vec<Wall>,
    /// `run.json`, when present (timing columns).
    pub run: Option<RunFile>,
    /// The discovery registry, when exported or given by the caller (discovery columns).
    pub categories: Option<CategoryList>,
}

fn read(path: &Path) -> Result<Vec<u8>, EvalError> {
    std::fs::read(path).map_err(EvalError::io(path))
}

fn pose_to_sim3(p: &Pose, path: &Path, id: usize) -> Result<Sim3, EvalError> {
    p.to_checked_sim3()
        .map_err(|why| EvalError::format(path, format!("object {id}: {why}")))
}

/// Reads the first GLB of `path` into one mesh, applying node transforms when nodes reference
/// meshes (the exporter writes an identity node, other tools may not).
pub fn read_mesh(path: &Path) -> Result<Mesh, EvalError> {
    let bytes = read(path)?;
    let g = ras_scene::gltf::read_glb(&bytes).map_err(|e| EvalError::Gltf {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    let mut parts: Vec<Mesh> = Vec::new();
    for i in 0..g.nodes.len() {
        let Some(mi) = g.nodes[i].mesh else { continue };
        let Some((_, m)) = g.meshes.get(mi) else {
            continue;
        };
        let mut m = m.clone();
        let world = g.world_matrix(i);
        if world != Matrix4::identity() {
            apply_matrix(&mut m, &world);
        }
        parts.push(m);
    }
    if parts.is_empty() {
        parts = g.meshes.into_iter().map(|(_, m)| m).collect();
    }
    // One part keeps its texture (the visual metrics need it); `append` would drop it.
    let out = if parts.len() == 1 {
        parts.pop().unwrap_or_default()
    } else {
        let mut out = Mesh::default();
        parts.iter().for_each(|m| out.append(m));
        out
    };
    validate_mesh(&out, path)?;
    Ok(out)
}

/// Rejects meshes the geometry code would index out of bounds or poison with NaNs.
pub(crate) fn validate_mesh(m: &Mesh, path: &Path) -> Result<(), EvalError> {
    if m.indices.is_empty() {
        return Err(EvalError::format(path, "mesh has no triangles"));
    }
    let n = m.positions.len();
    if m.indices.iter().flatten().any(|&i| i as usize >= n) {
        return Err(EvalError::format(path, "triangle index out of range"));
    }
    if m.positions.iter().flatten().any(|v| !v.is_finite()) {
        return Err(EvalError::format(path, "non-finite vertex position"));
    }
    Ok(())
}

fn apply_matrix(m: &mut Mesh, t: &Matrix4<f64>) {
    for p in &mut m.positions {
        let q = t.transform_point(&Point3::new(p[0] as f64, p[1] as f64, p[2] as f64));
        *p = [q.x as f32, q.y as f32, q.z as f32];
    }
    // Normals are not used by the metrics (samples carry face normals), so they are dropped
    // rather than transformed with the inverse transpose.
    m.normals.clear();
}

/// Labels and query count from a `categories` output: either JSON (a list of labels, or an
/// object with `labels`/`categories`) or the engine's `.rasv` wire format, whose metadata JSON
/// holds `{"labels": [...], "queries": n}`.
pub fn parse_categories(bytes: &[u8], path: &Path) -> Result<CategoryList, EvalError> {
    let meta: serde_json::Value = if bytes.starts_with(b"RASV") {
        rasv_meta(bytes).ok_or_else(|| EvalError::format(path, "truncated RASV value"))?
    } else {
        serde_json::from_slice(bytes).map_err(|source| EvalError::Json {
            path: path.to_path_buf(),
            source,
        })?
    };
    let list = match &meta {
        serde_json::Value::Array(a) => Some(a),
        serde_json::Value::Object(o) => o
            .get("labels")
            .or_else(|| o.get("categories"))
            .and_then(|v| v.as_array()),
        _ => None,
    }
    .ok_or_else(|| EvalError::format(path, "expected a list of labels"))?;
    let mut labels = Vec::new();
    for v in list {
        let s = match v {
            serde_json::Value::String(s) => Some(s.clone()),
            serde_json::Value::Object(o) => o
                .get("label")
                .or_else(|| o.get("name"))
                .and_then(|s| s.as_str())
                .map(str::to_string),
            _ => None,
        };
        labels.push(s.ok_or_else(|| EvalError::format(path, "a category is not a string"))?);
    }
    let queries = meta.get("queries").and_then(|q| q.as_u64());
    Ok(CategoryList {
        labels,
        queries,
        source: path.display().to_string(),
    })
}

/// Metadata JSON of a `.rasv` value: `"RASV" u32 version, u32 type_len, type, u64 meta_len,
/// meta` (little-endian). Read by hand so evaluation does not depend on the engine crate.
fn rasv_meta(b: &[u8]) -> Option<serde_json::Value> {
    let u32_at = |o: usize| -> Option<usize> {
        Some(u32::from_le_bytes(b.get(o..o + 4)?.try_into().ok()?) as usize)
    };
    let ty_len = u32_at(8)?;
    let meta_at = 12usize.checked_add(ty_len)?;
    let meta_len = u64::from_le_bytes(b.get(meta_at..meta_at + 8)?.try_into().ok()?);
    let start = meta_at + 8;
    let end = start.checked_add(usize::try_from(meta_len).ok()?)?;
    serde_json::from_slice(b.get(start..end)?).ok()
}

/// Rejects a prediction that lists an object id twice: ids key the sample streams, the
/// relations and the report's matches, so a repeated id would make all three ambiguous.
pub fn check_unique_ids(pred: &Prediction) -> Result<(), EvalError> {
    let mut seen = std::collections::HashSet::new();
    for o in &pred.objects {
        if !seen.insert(o.id) {
            return Err(EvalError::format(
                &pred.dir.join("scene.json"),
                format!(
                    "object id {} appears more than once (label '{}'); ids must be unique",
                    o.id, o.label
                ),
            ));
        }
    }
    Ok(())
}

/// Loads `scene.json`, the object meshes, and (when present) `run.json` and `categories.*`.
pub fn load_prediction(dir: &Path) -> Result<Prediction, EvalError> {
    let spath = dir.join("scene.json");
    let scene: SceneJson =
        serde_json::from_slice(&read(&spath)?).map_err(|source| EvalError::Json {
            path: spath.clone(),
            source,
        })?;
    if !scene.schema_ok() {
        return Err(EvalError::format(
            &spath,
            format!("expected schema ras.scene/1, found {}", scene.schema),
        ));
    }
    let mut objects = Vec::with_capacity(scene.objects.len());
    let mut seen = std::collections::HashSet::new();
    for o in &scene.objects {
        if !seen.insert(o.id) {
            return Err(EvalError::format(
                &spath,
                format!(
                    "object id {} appears more than once; ids must be unique",
                    o.id
                ),
            ));
        }
        // The file is relative to the prediction folder; refuse escapes so a hostile scene.json
        // cannot make evaluation read arbitrary files.
        let rel = Path::new(&o.file);
        if rel.is_absolute()
            || rel
                .components()
                .any(|c| c == std::path::Component::ParentDir)
        {
            return Err(EvalError::format(
                &spath,
                format!("object {}: file must be relative to the folder", o.id),
            ));
        }
        objects.push(PredObject {
            id: o.id as u64,
            label: o.label.clone(),
            mesh: read_mesh(&dir.join(rel))?,
            pose: pose_to_sim3(&o.pose, &spath, o.id)?,
        });
    }
    let rpath = dir.join("run.json");
    let run = if rpath.is_file() {
        Some(
            serde_json::from_slice(&read(&rpath)?).map_err(|source| EvalError::Json {
                path: rpath.clone(),
                source,
            })?,
        )
    } else {
        None
    };
    let mut categories = None;
    for name in ["categories.json", "categories.rasv"] {
        let p = dir.join(name);
        if p.is_file() {
            categories = Some(parse_categories(&read(&p)?, &p)?);
            break;
        }
    }
    Ok(Prediction {
        dir: dir.to_path_buf(),
        objects,
        relations: scene.relations,
        walls: scene.walls,
        run,
        categories,
    })
}
