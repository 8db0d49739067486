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
    for c in ras_nodes::backends::check_all(&cfg) {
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
