//! `aerodash`: the one command-line tool of Aerodash.
//!
//! Every subcommand accepts `--config FILE` and `--set key.path=value` (see `setup::Config`), and
//! `--threads N` for the size of the rayon pool (0: one per core). Library crates return typed
//! errors; this binary turns them into messages with context and a non-zero exit.

mod bench;
mod cmd;
mod progress;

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
    pub fn config(&self) -> Result<setup::Config> {
        Ok(setup::Config::load(self.config.as_deref(), &self.set)?)
    }
}

#[derive(Debug, Parser)]
#[command(
    name = "aerodash",
    version,
    about = "Minimum-time state-to-state quadrotor flight: simulator, PMM planner, PPO, NMPC baseline"
)]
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
    /// Teach a policy network the re-planning NMPC's commands (DAgger), from a policy directory.
    Imitate(cmd::imitate::ImitateArgs),
    /// Fly one flight with a controller (NMPC or policy) and print its figures.
    Fly(cmd::fly::FlyArgs),
    /// Evaluate a controller on many tasks (a tasks file or random ones).
    Eval(cmd::eval::EvalArgs),
    /// A run's learning curve: every snapshot flown on one fixed set of random tasks.
    Curve(cmd::curve::CurveArgs),
    /// Where a policy holds the vehicle when it starts hovering at the goal (its rest point).
    Inspect(cmd::inspect::InspectArgs),
    /// Measure throughput figures (sim, pmm, ppo, ...).
    Bench(bench::BenchArgs),
    /// Export a trained policy for flight software (ONNX, or the policy crate's safetensors file).
    Export(cmd::export::ExportArgs),
    /// Commands for observations from a CSV (policy directory, exported .onnx or deployment file).
    Act(cmd::act::ActArgs),
    /// The paper's experiments side by side (Table 2, Figs. 2–6, generalisation, robustness) as a Markdown report.
    Report(cmd::report::ReportArgs),
}

/// Every `--set` value on the command line, in order, before and after the subcommand name.
/// clap keeps only one level's list of a global multi-value option (clap-rs/clap#1570): with
/// `aerodash --set a=1 train --set b=2` it reports only `b=2`, and `a=1` would be lost silently.
/// Scans the raw arguments (`--set V` and `--set=V`, up to a bare `--`).
fn all_set_values(args: &[String]) -> Vec<String> {
    let mut out = Vec::new();
    let mut i = 1;
    while i < args.len() {
        let a = &args[i];
        if a == "--" {
            break;
        }
        if a == "--set" {
            if let Some(v) = args.get(i + 1) {
                out.push(v.clone());
            }
            i += 2;
            continue;
        }
        if let Some(v) = a.strip_prefix("--set=") {
            out.push(v.to_string());
        }
        i += 1;
    }
    out
}

/// Rust starts programs with SIGPIPE ignored, so a `println!` into a closed pipe (`aerodash eval
/// ... | head -1`) fails with EPIPE and panics. A command-line tool should end quietly there, as
/// `cat` does: this restores the default action (the process ends on SIGPIPE).
#[cfg(unix)]
fn restore_default_sigpipe() {
    // SAFETY: called first thing in `main`, before any other thread exists; `signal` with
    // SIG_DFL installs no handler code.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

fn main() {
    #[cfg(unix)]
    restore_default_sigpipe();
    let mut cli = Cli::parse();
    // Arguments that are not UTF-8 were already refused by clap for `--set` (a String).
    let raw: Vec<String> = std::env::args_os().map(|a| a.to_string_lossy().into_owned()).collect();
    let sets = all_set_values(&raw);
    if sets.len() > cli.global.set.len() {
        cli.global.set = sets;
    }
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
        Command::Imitate(a) => cmd::imitate::run(a, &cli.global),
        Command::Eval(a) => cmd::eval::run(a, &cli.global),
        Command::Curve(a) => cmd::curve::run(a, &cli.global),
        Command::Inspect(a) => cmd::inspect::run(a, &cli.global),
        Command::Bench(a) => bench::run(a, &cli.global),
        Command::Export(a) => cmd::export::run(a, &cli.global),
        Command::Act(a) => cmd::act::run(a, &cli.global),
        Command::Report(a) => cmd::report::run(a, &cli.global),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn argv(s: &str) -> Vec<String> {
        s.split_whitespace().map(String::from).collect()
    }

    #[test]
    fn set_values_before_and_after_the_subcommand_are_all_kept_in_order() {
        let a = argv("aerodash --set a=1 --threads 2 train --config c.toml --set=b=2 --set c=3 -- --set d=4");
        assert_eq!(all_set_values(&a), vec!["a=1", "b=2", "c=3"]);
        // What clap alone reports for the same line (the reason for the scan).
        let cli = Cli::try_parse_from(argv("aerodash --set a=1 train --set b=2")).unwrap();
        assert_eq!(cli.global.set, vec!["b=2"]);
    }
}
