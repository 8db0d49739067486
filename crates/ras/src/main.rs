//! `ras`: the command-line edge of the engine. Errors become `anyhow` here and nowhere else.

mod backend_setup;
mod batch_manifest;
mod batch_slurm;
mod cmd_batch;
mod cmd_bench_record;
mod cmd_cache;
mod cmd_config;
mod cmd_demo;
mod cmd_eval;
mod cmd_graph;
mod cmd_models;
mod cmd_plugins;
mod cmd_run;
mod cmd_synth;
mod cmd_timing;
mod common;
mod exit;
mod output;
mod progress;
mod record;

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

const ABOUT: &str =
    "ReplicateAnyScene: turn a casual RGB video of a room into a compositional 3D scene.";

const LONG_ABOUT: &str = "\
ReplicateAnyScene: turn a casual RGB video of a room into a compositional 3D scene — one
textured mesh per object, each with a pose, a label and its relations.

HOW IT WORKS
  A pipeline is a GRAPH: a YAML file (graphs/*.yaml) of NODES connected through typed PORTS.
  Each node is an instance of a NODE TYPE (`ras plugins list` shows them all: built-in ones and
  those loaded from plugin libraries). A `map` scope runs a sub-graph once per object.
  The graph is validated completely before anything runs: unknown types, unknown or unconnected
  ports, type mismatches, cycles and bad params are reported with file, line, node and port.

  Every node output is CACHED by content: re-running an unchanged graph computes nothing,
  changing a param recomputes only what depends on it, and a node whose output did not change
  stops recomputation below it. A killed run resumes from what it had finished.

  Foundation models (VLM, SAM3, VGGT, SAM 3D, MASt3R) are BACKENDS chosen in a CONFIG file
  (`--config configs/real-models.yaml`): swapping a model never touches the graph.

EXAMPLES
  ras demo --out out/demo                    the full method on the synthetic benchmark scene
  ras synth --seed 3 --preset hard --out scenes/hard3
  ras graph check graphs/*.yaml              validate graphs
  ras graph show graphs/replicate.yaml --dot | dot -Tpng > pipeline.png
  ras run graphs/replicate.yaml --input video=room.mp4 --out out/ --set keyframes.k=30
  ras batch run videos.txt -o out/batch -j 2  many inputs through one cache (or: batch submit --slurm)
  ras cache stats                            what the cache holds";

#[derive(Parser)]
#[command(name = "ras", version, about = ABOUT, long_about = LONG_ABOUT)]
struct Cli {
    /// More log output (-v: debug, -vv: trace). RUST_LOG overrides.
    #[arg(short, long, global = true, action = clap::ArgAction::Count)]
    verbose: u8,
    #[command(subcommand)]
    cmd: Command,
}

/// Options shared by every command that builds a node registry.
#[derive(Args, Clone, Debug, Default)]
pub struct PluginArgs {
    /// Load an external node plugin (a shared library); repeatable. RAS_PLUGIN_PATH (a
    /// `:`-separated list of files or folders) and the config's `plugins:` add more.
    #[arg(long = "plugin", value_name = "LIB")]
    pub plugins: Vec<PathBuf>,
}

#[derive(Subcommand)]
enum Command {
    /// The main job: synthesise the small benchmark scene and reconstruct it (no weights needed).
    #[command(long_about = cmd_demo::LONG_ABOUT)]
    Demo(cmd_demo::DemoArgs),
    /// Generate a C3DR-Synth benchmark scene with full ground truth.
    #[command(long_about = cmd_synth::LONG_ABOUT)]
    Synth(cmd_synth::SynthArgs),
    /// Score a reconstruction against C3DR-Synth ground truth.
    #[command(long_about = cmd_eval::EVAL_ABOUT)]
    Eval(cmd_eval::EvalArgs),
    /// Full-vs-ablation tables on synthetic scenes.
    #[command(subcommand)]
    Bench(cmd_eval::BenchCmd),
    /// Run a pipeline graph.
    #[command(long_about = cmd_run::LONG_ABOUT)]
    Run(cmd_run::RunArgs),
    /// Validate or display graphs.
    #[command(subcommand)]
    Graph(cmd_graph::GraphCmd),
    /// Many inputs × graphs, locally or as a Slurm array job, through one shared cache.
    #[command(subcommand)]
    Batch(cmd_batch::BatchCmd),
    /// Inspect and maintain the content-addressed cache.
    #[command(subcommand)]
    Cache(cmd_cache::CacheCmd),
    /// Print a config as resolved (overlays applied, every backend knob with its value).
    #[command(subcommand)]
    Config(cmd_config::ConfigCmd),
    /// Check that the model backends of a config load.
    #[command(subcommand)]
    Models(cmd_models::ModelsCmd),
    /// List node types (built-in and from plugins) with their ports and params.
    #[command(subcommand)]
    Plugins(cmd_plugins::PluginsCmd),
}

fn init_tracing(verbose: u8) {
    use tracing_subscriber::EnvFilter;
    let default = match verbose {
        0 => "warn",
        1 => "info,ras=debug",
        _ => "trace",
    };
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new(default));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        // Colour codes only where a person reads them, not in logs and CI output.
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .init();
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    // Mesa's lavapipe complains on stderr without it; harmless, but it reads like an error.
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        // SAFETY: single-threaded at this point (no runtime or pool started yet).
        unsafe { std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir()) };
    }
    init_tracing(cli.verbose);
    let result = match cli.cmd {
        Command::Demo(a) => cmd_demo::run(a),
        Command::Synth(a) => cmd_synth::run(a),
        Command::Eval(a) => cmd_eval::run(a),
        Command::Bench(c) => cmd_eval::bench(c),
        Command::Run(a) => cmd_run::run(a),
        Command::Graph(c) => cmd_graph::run(c),
        Command::Batch(c) => cmd_batch::run_cmd(c),
        Command::Cache(c) => cmd_cache::run(c),
        Command::Plugins(c) => cmd_plugins::run(c),
        Command::Models(c) => cmd_models::run(c),
        Command::Config(c) => cmd_config::run(c),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {}", exit::render(&e));
            std::process::ExitCode::from(exit::code(&e))
        }
    }
}
