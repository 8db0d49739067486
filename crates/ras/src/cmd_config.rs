use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::Subcommand;
use ras_backends::Role;

use crate::common;

#[derive(Subcommand)]
pub enum ConfigCmd {
    /// Print the config as a run would use it: `extends:` overlays applied, and every knob of
    /// each configured backend with its value (the backend's default where the file sets none).
    ///
    /// Example: ras config show configs/synthetic-classical-matcher.yaml
    Show {
        /// The config file.
        config: PathBuf,
        /// Only what the files say (overlays applied), without backend defaults.
        #[arg(long)]
        no_defaults: bool,
    },
}

pub fn run(cmd: ConfigCmd) -> Result<ExitCode> {
    let ConfigCmd::Show {
        config,
        no_defaults,
    } = cmd;
    let mut cfg = common::config(Some(&config))?;
    let backends = common::backends();
    if !no_defaults {
        for (section, value) in cfg.backends.iter_mut() {
            let Some(entry) =
                Role::from_section(section).and_then(|r| backends.entry_for(r, value).ok())
            else {
                continue;
            };
            let mut full = serde_json::Map::new();
            full.insert("backend".into(), serde_json::json!(entry.name));
            // What this section resolves to (a preset it names included), else the defaults.
            let resolved = entry
                .resolved(value)
                .unwrap_or_else(|| entry.defaults.clone());
            if let Some(d) = resolved.as_object() {
                for (k, v) in d {
                    // An unset file field has no meaningful default to show.
                    let unset_path = entry.path_fields.contains(k) && v.as_str() == Some("");
                    if !unset_path && !v.is_null() {
                        full.insert(k.clone(), v.clone());
                    }
                }
            }
            if let Some(m) = value.as_object() {
                for (k, v) in m {
                    full.insert(k.clone(), v.clone());
                }
            }
            *value = serde_json::Value::Object(full);
        }
    }
    print!("{}", serde_yaml_ng::to_string(&cfg)?);
    Ok(ExitCode::SUCCESS)
}
