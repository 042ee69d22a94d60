//! `aerodash report`: the paper's experiments, reproduced side by side from Aerodash's own runs, as
//! one Markdown report with figures (`DIR/README.md`, PNG, optionally SVG). The experiments, tables
//! and figures are the `report` crate's ([`report::write_report_with_progress`]); this command
//! turns its arguments into [`report::ReportOptions`], resolves the policy's config (its training
//! config unless `--config`, with `--set` on top) and prints a summary.

use crate::Global;
use anyhow::Result;
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `aerodash report`.
#[derive(Debug, clap::Args)]
pub struct ReportArgs {
    /// Policy directory (policy.safetensors + config.resolved.toml) or a policy.safetensors file.
    #[arg(long, value_name = "DIR")]
    pub policy: PathBuf,
    /// Training run directory trained without the curriculum (its metrics.csv) for Fig. 2–3.
    #[arg(long, value_name = "DIR_NOCURR")]
    pub ablation: Option<PathBuf>,
    /// Training run directory with the curriculum (its metrics.csv); default: the policy directory.
    #[arg(long, value_name = "DIR")]
    pub main_run: Option<PathBuf>,
    /// Output directory (README.md, figures, report.json, config.resolved.toml).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Tiny run for smoke tests (2 random tasks, 1 per robustness case, ±3 m).
    #[arg(long)]
    pub quick: bool,
    /// Random tasks of the generalisation section, drawn from `[eval.random]` (by default the full
    /// task: goal poses, moving starts) [default: 1000; 2 with --quick].
    #[arg(long, value_name = "N")]
    pub tasks: Option<usize>,
    /// Random tasks per robustness case flown by the policy (the first N of the random tasks)
    /// [default: 1000; 1 with --quick].
    #[arg(long, value_name = "N")]
    pub robust_tasks: Option<usize>,
    /// Random tasks per robustness case flown by the NMPC (the first N) [default: 200; 1 with
    /// --quick].
    #[arg(long, value_name = "N")]
    pub robust_nmpc_tasks: Option<usize>,
    /// Rollouts per policy in Fig. 3 (random starts to a hover at the origin) [default: 100; 3 with
    /// --quick].
    #[arg(long, value_name = "N")]
    pub rollouts: Option<usize>,
    /// Half-range per axis of the random starts around the goal [m] [default: 20; 3 with --quick].
    #[arg(long, value_name = "M")]
    pub range: Option<f64>,
    /// Seed of the random tasks and randomised vehicles.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Scenario file ({"scenarios": [{"id", "waypoints"}]}); default: the paper's shapes
    /// (data/scenarios/paper_shapes.json, built in).
    #[arg(long, value_name = "FILE")]
    pub scenarios: Option<PathBuf>,
    /// Also write every figure as SVG.
    #[arg(long)]
    pub svg: bool,
}

pub fn run(args: ReportArgs, global: &Global) -> Result<()> {
    let t0 = Instant::now();
    let opts = report::ReportOptions {
        policy: args.policy,
        ablation: args.ablation,
        main_run: args.main_run,
        out: args.out,
        quick: args.quick,
        tasks: args.tasks,
        robust_tasks: args.robust_tasks,
        robust_nmpc_tasks: args.robust_nmpc_tasks,
        rollouts: args.rollouts,
        range_m: args.range,
        seed: args.seed,
        scenarios: args.scenarios,
        svg: args.svg,
        config_file: global.config.clone(),
        sets: global.set.clone(),
        command_line: report::command_line(std::env::args().skip(1)),
    };
    opts.sizes()?;
    let cfg = opts.policy_config(&opts.policy)?;
    let summary = report::write_report_with_progress(&opts, &cfg, &mut |stage| {
        eprintln!("report: {stage} ({:.1} s)", t0.elapsed().as_secs_f64())
    })?;
    print!("{summary}");
    println!("wrote {} ({:.1} s)", summary.readme.display(), t0.elapsed().as_secs_f64());
    Ok(())
}
