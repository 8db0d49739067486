//! Backends of a run, settled before any node runs: the ground truth of simulated backends
//! (from the config, or from a synthetic-scene input, said out loud), then the config checked
//! against the backend registry and the graph's needs.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::Result;
use ras_backends::{BackendRegistry, Role};
use ras_engine::graph::{PlanKind, Scope};
use ras_engine::{Config, Plan, PortType, Value};

/// What the run must tell its user and record about its backends.
pub struct Setup {
    /// Lines for stderr and the end of the run summary.
    pub notes: Vec<String>,
    /// `provenance.backends`: each section as configured, with file fields given by name and
    /// content digest instead of location.
    pub provenance: serde_json::Value,
}

/// For every node of the plan that names a backend section: the section and who needs it.
pub fn needed_sections(plan: &Plan) -> Vec<(String, String)> {
    fn collect(s: &Scope, prefix: &str, out: &mut Vec<(String, String)>) {
        for n in &s.nodes {
            match &n.kind {
                PlanKind::Task { type_name, reg, .. } => {
                    if let Some(section) = &reg.manifest().backend {
                        out.push((
                            section.clone(),
                            format!("node `{prefix}{}` ({type_name})", n.id),
                        ));
                    }
                }
                PlanKind::Map { scope, .. } | PlanKind::Iterate { scope, .. } => {
                    collect(scope, &format!("{prefix}{}/", n.id), out)
                }
            }
        }
    }
    let mut out = Vec::new();
    collect(&plan.root, "", &mut out);
    out
}

/// Fills `ground_truth` of simulated sections that lack one from the one graph input that is a
/// C3DR-Synth scene (never silently: the returned notes say so), then validates the config.
pub fn prepare(
    cfg: &mut Config,
    plan: &Plan,
    inputs: &BTreeMap<String, Value>,
    backends: &std::sync::Arc<BackendRegistry>,
) -> Result<Setup> {
    let needed = needed_sections(plan);
    let scenes: Vec<(String, PathBuf)> = inputs
        .iter()
        .filter(|(_, v)| v.ty == PortType::Path)
        .filter_map(|(n, v)| Some((n.clone(), ras_engine::exec::path_of(v)?)))
        .filter(|(_, p)| ras_sim::is_scene(p))
        .collect();
    let mut notes = Vec::new();
    let mut filled = Vec::new();
    for (section, value) in cfg.backends.iter_mut() {
        let Some(role) = Role::from_section(section) else {
            continue;
        };
        let Ok(entry) = backends.entry_for(role, value) else {
            continue;
        };
        if !entry.simulated || value.get("ground_truth").is_some() {
            continue;
        }
        // Sections no node of this graph uses are filled too (a partial graph, e.g. one
        // that stops before the assets, still validates the whole config) but not announced.
        let used = needed.iter().any(|(s, _)| s == section);
        if let [(name, scene)] = scenes.as_slice() {
            if let Some(m) = value.as_object_mut() {
                m.insert(
                    "ground_truth".into(),
                    serde_json::Value::String(scene.display().to_string()),
                );
                if used {
                    filled.push((section.clone(), name.clone(), scene.clone()));
                }
            }
        }
    }
    if !filled.is_empty() {
        let sections: Vec<&str> = filled.iter().map(|(s, _, _)| s.as_str()).collect();
        let (_, name, scene) = &filled[0];
        notes.push(format!(
            "simulated backends ({}) read the ground truth of {} (taken from --input {name}; set `ground_truth:` in their config sections to choose it)",
            sections.join(", "),
            scene.display()
        ));
    }
    let catalog = std::sync::Arc::new(ras_nodes::backends::Catalog(backends.clone()));
    cfg.validate(catalog, &needed)?;
    let simulated: Vec<String> = cfg
        .backends
        .iter()
        .filter(|(s, v)| {
            Role::from_section(s)
                .and_then(|r| backends.entry_for(r, v).ok())
                .is_some_and(|e| e.simulated)
                && needed.iter().any(|(n, _)| n == *s)
        })
        .map(|(s, _)| s.clone())
        .collect();
    if !simulated.is_empty() && filled.is_empty() {
        notes.push(format!(
            "simulated backends ({}): results come from a synthetic scene's ground truth, not from models",
            simulated.join(", ")
        ));
    }
    let mut provenance = provenance(cfg, backends);
    for (section, name, _) in &filled {
        provenance[section.as_str()]["ground_truth_from"] =
            serde_json::Value::String(format!("--input {name}"));
    }
    Ok(Setup { notes, provenance })
}

/// The backends as configured, each file-valued field replaced by `{ file, blake3 }` (its
/// name and content digest): provenance says what was used, not where it lay.
fn provenance(cfg: &Config, backends: &BackendRegistry) -> serde_json::Value {
    let mut out = serde_json::Map::new();
    for (section, value) in &cfg.backends {
        let mut v = value.clone();
        if let Some(role) = Role::from_section(section) {
            let files = backends.files(role, value, &cfg.base_dir);
            if let Some(m) = v.as_object_mut() {
                for (field, path) in files {
                    m.insert(field, file_record(&path));
                }
                if let Ok(e) = backends.entry_for(role, value) {
                    if e.simulated {
                        m.insert("simulated".into(), serde_json::Value::Bool(true));
                    }
                }
            }
        }
        out.insert(section.clone(), v);
    }
    serde_json::Value::Object(out)
}

fn file_record(path: &Path) -> serde_json::Value {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default();
    match ras_engine::hash::hash_path(path) {
        Ok(d) => serde_json::json!({ "file": name, "blake3": d.to_hex() }),
        Err(e) => serde_json::json!({ "file": name, "error": e.to_string() }),
    }
}
