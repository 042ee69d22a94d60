//! `aerodash`: the one command-line tool of Aerodash.
//!
//! Every subcommand accepts `--config FILE` and `--set key.path=value` (see [`config`]), and
//! `--threads N` for the size of the rayon pool (0: one per core). Library crates return typed
//! errors; this binary turns them into messages with context and a non-zero exit.

mod bench;
mod cmd;
mod config;
mod onnx;

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};
use std::path::PathBuf;

/// Options shared by every subcommand.
#[derive(Debug, Clone, Args)]
pub struct Global {
    /// TOML configuration file (see configs/); defaults apply to everything it leaves out.
    #[arg(long, global = true, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Override one config key, e.g. `--set ppo.gamma=0.98` (repeatable, applied in order).
    #[arg(long = "set", global = true, value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Worker threads (0: one per core).
    #[arg(long, global = true, default_value_t = 0)]
    pub threads: usize,
}

impl Global {
    /// The resolved configuration tree.
    pub fn config(&self) -> Result<config::Config> {
        config::Config::load(self.config.as_deref(), &self.set)
    }
}

#[derive(Debug, Parser)]
#[command(name = "aerodash", version, about = "Minimum-time state-to-state quadrotor flight: simulator, PMM planner, PPO, NMPC baseline")]
struct Cli {
    #[command(flatten)]
    global: Global,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Replay open-loop commands (motor speeds or CTBR) from a CSV in the simulator.
    Sim(cmd::sim::SimArgs),
    /// Plan minimum-time point-mass trajectories (batch JSON or single waypoint list).
    Plan(cmd::plan::PlanArgs),
    /// Train a PPO policy on the environment the config names.
    Train(cmd::train::TrainArgs),
    /// Fly one flight with a controller (NMPC or policy) and print its figures.
    Fly(cmd::fly::FlyArgs),
    /// Evaluate a controller on many tasks (a tasks file or random ones).
    Eval(cmd::eval::EvalArgs),
    /// Measure throughput figures (sim, pmm, ppo, ...).
    Bench(bench::BenchArgs),
    /// Export a trained policy for flight software (ONNX, or the policy crate's safetensors file).
    Export(cmd::export::ExportArgs),
    /// Commands for observations from a CSV (policy directory, exported .onnx or deployment file).
    Act(cmd::act::ActArgs),
    /// The paper's experiments side by side (Table 2, Figs. 2–6, generalisation, robustness) as a Markdown report.
    Report(cmd::report::ReportArgs),
}

fn main() {
    let cli = Cli::parse();
    if let Err(err) = run(cli) {
        eprintln!("error: {err:#}");
        std::process::exit(1);
    }
}

fn run(cli: Cli) -> Result<()> {
    if cli.global.threads > 0 {
        rayon::ThreadPoolBuilder::new()
            .num_threads(cli.global.threads)
            .build_global()
            .context("cannot build the thread pool")?;
    }
    match cli.command {
        Command::Sim(a) => cmd::sim::run(a, &cli.global),
        Command::Plan(a) => cmd::plan::run(a, &cli.global),
        Command::Train(a) => cmd::train::run(a, &cli.global),
        Command::Fly(a) => cmd::fly::run(a, &cli.global),
        Command::Eval(a) => cmd::eval::run(a, &cli.global),
        Command::Bench(a) => bench::run(a, &cli.global),
        Command::Export(a) => cmd::export::run(a, &cli.global),
        Command::Act(a) => cmd::act::run(a, &cli.global),
        Command::Report(a) => cmd::report::run(a, &cli.global),
    }
}
