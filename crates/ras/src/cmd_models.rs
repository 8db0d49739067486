use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::Subcommand;

use crate::common;

#[derive(Subcommand)]
pub enum ModelsCmd {
    /// Load every backend a config names, as the pipeline would: ONNX models are opened on
    /// their execution provider (each line ends with where it runs: `on cpu`, `on cuda:0`) and
    /// their tensor names checked against the contract; servers are sent a small request.
    /// Exit code 1 if any backend fails.
    ///
    /// Example: ras models check --config configs/real-models.yaml
    ///
    /// A GPU needs ONNX Runtime's GPU build: point ORT_DYLIB_PATH at the onnxruntime-gpu
    /// wheel's capi/libonnxruntime.so.* and set `providers: [cuda, cpu]` on the backend (or
    /// RAS_ORT_PROVIDERS=cuda,cpu).
    Check {
        /// Backends config; relative model paths resolve against its folder.
        #[arg(long)]
        config: PathBuf,
    },
}

pub fn run(cmd: ModelsCmd) -> Result<ExitCode> {
    let ModelsCmd::Check { config } = cmd;
    let cfg = common::config(Some(&config))?;
    let mut failed = 0;
    for c in check_all(&common::backends(), &cfg) {
        println!(
            "{} {:<9} {:<14} {}",
            if c.ok { "ok  " } else { "FAIL" },
            c.section,
            c.backend,
            c.message
        );
        failed += usize::from(!c.ok);
    }
    Ok(if failed == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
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
/// tensor names checked; servers contacted), without running a pipeline. Simulated backends
/// are described, not built: they need a scene's ground truth, which a run supplies.
pub fn check_all(
    reg: &ras_backends::BackendRegistry,
    config: &ras_engine::Config,
) -> Vec<BackendCheck> {
    let base = config.base_dir.as_path();
    let mut out = Vec::new();
    for role in ras_backends::Role::ALL {
        let section = role.section();
        let Some(cfg) = config.backend(section) else {
            continue;
        };
        let (backend, result) = match reg.entry_for(role, cfg) {
            Err(e) => (
                cfg.get("backend")
                    .and_then(|b| b.as_str())
                    .unwrap_or("?")
                    .to_string(),
                Err(e.to_string()),
            ),
            Ok(entry) if entry.simulated => (
                entry.name.clone(),
                Ok(format!(
                    "simulated backend ({}): runs on C3DR-Synth scenes only (reads their ground truth)",
                    entry.about
                )),
            ),
            Ok(entry) => (
                entry.name.clone(),
                reg.probe(role, cfg, base).map_err(|e| e.to_string()),
            ),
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
