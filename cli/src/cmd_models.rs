use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::Subcommand;

use crate::common;

#[derive(Subcommand)]
pub enum ModelsCmd {
    /// Load every backend a config names, as the pipeline would: ONNX models are opened and
    /// their tensor names checked against the contract, servers are sent a small request.
    /// Exit code 1 if any backend fails.
    Check {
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
