use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::Subcommand;
use ras_engine::graph::{load_graph, Overrides};

use crate::{common, PluginArgs};

#[derive(Subcommand)]
pub enum GraphCmd {
    /// Validate graphs against the registered node types; prints every error with file:line,
    /// node and port. Exit code 1 if any graph is invalid.
    Check {
        #[arg(required = true)]
        graphs: Vec<PathBuf>,
        #[arg(long)]
        config: Option<PathBuf>,
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
        #[command(flatten)]
        plugins: PluginArgs,
    },
    /// Print a graph's validated plan: as text (default) or Graphviz DOT (`--dot`).
    Show {
        graph: PathBuf,
        #[arg(long)]
        dot: bool,
        #[arg(long)]
        config: Option<PathBuf>,
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
        #[command(flatten)]
        plugins: PluginArgs,
    },
    /// What graph B changes from graph A, node by node (an ablation against the full method):
    /// `+` added, `-` removed, `~` replaced or changed, with every changed type, param and input.
    Diff {
        a: PathBuf,
        b: PathBuf,
        #[arg(long)]
        config: Option<PathBuf>,
        #[command(flatten)]
        plugins: PluginArgs,
    },
    /// Print the JSON Schema of graph files (what `docs/graph.schema.json` holds).
    ///
    /// The schema describes the shape of a graph file: its keys, which are required, and what
    /// each holds, with the format's own descriptions. Editors use it to complete and check
    /// graphs as you type: with the YAML language server (VS Code's YAML extension, and others),
    /// a first line `# yaml-language-server: $schema=PATH/TO/graph.schema.json` in a graph file
    /// selects it. It checks shape only; node types, ports, types, references and params are
    /// checked by `ras graph check`, which knows the registered nodes.
    ///
    /// Example: `ras graph schema > docs/graph.schema.json` (after changing the graph format).
    Schema,
}

pub fn run(cmd: GraphCmd) -> Result<ExitCode> {
    match cmd {
        GraphCmd::Check {
            graphs,
            config,
            sets,
            plugins,
        } => {
            let cfg = common::config(config.as_deref())?;
            let reg = common::registry(&plugins, &cfg)?;
            let ov = common::overrides(&cfg, &sets)?;
            let mut bad = 0;
            for g in &graphs {
                match load_graph(g, &reg, &ov) {
                    Ok(plan) => println!(
                        "ok   {} ({} nodes, hash {})",
                        g.display(),
                        plan.task_count(),
                        plan.graph_hash.short()
                    ),
                    Err(errs) => {
                        bad += 1;
                        println!("FAIL {}", g.display());
                        for e in &errs.0 {
                            println!("  {e}");
                        }
                    }
                }
            }
            Ok(if bad == 0 {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(1)
            })
        }
        GraphCmd::Show {
            graph,
            dot,
            config,
            sets,
            plugins,
        } => {
            let cfg = common::config(config.as_deref())?;
            let reg = common::registry(&plugins, &cfg)?;
            let ov: Overrides = common::overrides(&cfg, &sets)?;
            let plan = common::graph(&graph, &reg, &ov)?;
            print!("{}", if dot { plan.to_dot() } else { plan.to_text() });
            Ok(ExitCode::SUCCESS)
        }
        GraphCmd::Diff {
            a,
            b,
            config,
            plugins,
        } => {
            let cfg = common::config(config.as_deref())?;
            let reg = common::registry(&plugins, &cfg)?;
            let ov: Overrides = common::overrides(&cfg, &[])?;
            let (pa, pb) = (common::graph(&a, &reg, &ov)?, common::graph(&b, &reg, &ov)?);
            let lines = pa.diff(&pb);
            println!(
                "{} -> {}: {} change(s)",
                a.display(),
                b.display(),
                lines.iter().filter(|l| !l.starts_with(' ')).count()
            );
            for l in &lines {
                println!("{l}");
            }
            Ok(ExitCode::SUCCESS)
        }
        GraphCmd::Schema => {
            let schema = ras_engine::graph::json_schema();
            println!(
                "{}",
                serde_json::to_string_pretty(&schema).expect("a schema serialises")
            );
            Ok(ExitCode::SUCCESS)
        }
    }
}
