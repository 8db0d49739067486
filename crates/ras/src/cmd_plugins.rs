use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::Subcommand;
use ras_engine::registry::Origin;

use crate::{common, PluginArgs};

#[derive(Subcommand)]
pub enum PluginsCmd {
    /// Every node type with its origin, ports (name: type) and params (name: kind = default).
    List {
        #[arg(long)]
        config: Option<PathBuf>,
        /// Print the manifests as JSON instead.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        plugins: PluginArgs,
    },
}

pub fn run(cmd: PluginsCmd) -> Result<ExitCode> {
    let PluginsCmd::List {
        config,
        json,
        plugins,
    } = cmd;
    let cfg = common::config(config.as_deref())?;
    let reg = common::registry(&plugins, &cfg)?;
    if json {
        let all: Vec<_> = reg.iter().map(|(_, r)| r.manifest().clone()).collect();
        println!("{}", serde_json::to_string_pretty(&all)?);
        return Ok(ExitCode::SUCCESS);
    }
    for (name, r) in reg.iter() {
        let m = r.manifest();
        let origin = match &r.origin {
            Origin::Builtin => "built-in".to_string(),
            Origin::Plugin { path, plugin } => format!("plugin {plugin} ({})", path.display()),
        };
        println!(
            "{name}  v{}  [{origin}]  resource={}{}",
            m.version,
            wire_name(&m.resource),
            if m.cacheable { "" } else { "  uncached" }
        );
        if !m.doc.is_empty() {
            println!("    {}", m.doc);
        }
        if let Some(b) = &m.backend {
            println!("    backend: backends.{b}");
        }
        for p in &m.inputs {
            println!(
                "    in   {}: {}{}",
                p.name,
                p.ty,
                if p.required { "" } else { " (optional)" }
            );
        }
        for p in &m.outputs {
            println!("    out  {}: {}", p.name, p.ty);
        }
        for p in &m.params {
            let kind = serde_json::to_value(&p.kind)
                .ok()
                .and_then(|v| v.get("kind").and_then(|k| k.as_str()).map(String::from))
                .unwrap_or_default();
            let default = p
                .default
                .as_ref()
                .map(|d| format!(" = {d}"))
                .unwrap_or_else(|| " (required)".into());
            println!("    param {}: {kind}{default}  {}", p.name, p.doc);
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// A unit enum as configs and `run.json` spell it (`gpu`, not `Gpu`).
pub(crate) fn wire_name<T: serde::Serialize>(v: &T) -> String {
    match serde_json::to_value(v) {
        Ok(serde_json::Value::String(s)) => s,
        _ => "?".into(),
    }
}
