//! Helpers shared by commands: building the registry, loading config and graphs.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};

use anyhow::Result;
use ras_backends::BackendRegistry;
use ras_engine::graph::{load_graph, Overrides};
use ras_engine::params::parse_cli_value;
use ras_engine::plugin_host::{load_plugin, plugins_from_env};
use ras_engine::{Config, Plan, Registry};

use crate::PluginArgs;

/// Every backend this binary has: the real ones of `ras-backends` and the simulated ones of
/// `ras-sim` (the only place the simulation is wired in).
pub fn backends() -> Arc<BackendRegistry> {
    static B: OnceLock<Arc<BackendRegistry>> = OnceLock::new();
    B.get_or_init(|| Arc::new(ras_sim::registry_with_simulation()))
        .clone()
}

/// Built-in node types plus every plugin named on the command line, in the config or in
/// RAS_PLUGIN_PATH.
pub fn registry(plugins: &PluginArgs, config: &Config) -> Result<Registry> {
    let mut reg = ras_nodes::builtin_registry_with(backends());
    let mut libs: Vec<PathBuf> = plugins.plugins.clone();
    libs.extend(config.plugins.iter().map(|p| {
        if p.is_absolute() {
            p.clone()
        } else {
            config.base_dir.join(p)
        }
    }));
    libs.extend(plugins_from_env());
    for lib in libs {
        load_plugin(&lib, &mut reg)?;
    }
    Ok(reg)
}

pub fn config(path: Option<&Path>) -> Result<Config> {
    match path {
        Some(p) => Ok(Config::load(p)?),
        None => Ok(Config::default()),
    }
}

/// `--set k=v` pairs, after the config's `set:` (the command line wins).
pub fn overrides(config: &Config, sets: &[String]) -> Result<Overrides> {
    let mut map: BTreeMap<String, serde_json::Value> = config.set.clone();
    for s in sets {
        let (k, v) = s.split_once('=').ok_or_else(|| {
            crate::exit::usage(format!(
                "--set `{s}`: expected KEY=VALUE (for example keyframes.k=30)"
            ))
        })?;
        map.insert(k.trim().to_string(), parse_cli_value(v.trim()));
    }
    Ok(Overrides(map))
}

pub fn graph(path: &Path, reg: &Registry, ov: &Overrides) -> Result<Plan> {
    load_graph(path, reg, ov).map_err(|e| anyhow::anyhow!("graph is invalid:\n{e}"))
}

/// The name a graph goes by in batch ids, tables and `ras cache stats --by-graph`: its file stem.
pub fn graph_label(graph: &Path) -> String {
    graph
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("graph")
        .to_string()
}
