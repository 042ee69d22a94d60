//! `aerodash act --policy DIR|FILE --obs obs.csv --out act.csv`: commands for given world-frame
//! observations and goal headings, through the runtime the `--policy` path selects
//! (`deploy::runtime`), so runtimes can be compared row by row. Every runtime gets the same inputs
//! and turns the observation into the goal frame itself (the `nn` forward pass through
//! `task::obs::to_goal_frame`).

use super::common::load_policy;
use crate::Global;
use anyhow::{Context, Result};
use deploy::Runtime;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Arguments of `aerodash act`.
#[derive(Debug, clap::Args)]
pub struct ActArgs {
    /// Policy directory, policy.safetensors, exported deployment .safetensors, or exported .onnx.
    #[arg(long, value_name = "DIR|FILE")]
    pub policy: PathBuf,
    /// Observations CSV: per row the 23 world-frame observation values and the goal heading
    /// `goal_yaw_rad` [rad] (a header line, optional, must name the `goal_yaw_rad` column).
    #[arg(long, value_name = "FILE")]
    pub obs: PathBuf,
    /// Actions CSV to write (`-`: standard output).
    #[arg(long, value_name = "FILE", default_value = "-")]
    pub out: PathBuf,
}

/// Runs `aerodash act`.
pub fn run(args: ActArgs, global: &Global) -> Result<()> {
    let runtime = deploy::runtime::runtime_for(&args.policy)?;
    let deploy::runtime::Observations { obs_world, goal_yaw_rad, rows } = deploy::runtime::read_obs_csv(&args.obs)?;
    let actions = match runtime {
        Runtime::Nn => {
            let lp = load_policy(global, &args.policy)?;
            deploy::reference_actions(&lp.bundle.policy, &lp.bundle.spec.action_map, &obs_world, &goal_yaw_rad, rows)
        }
        Runtime::Tract => deploy::tract_actions(&args.policy, &obs_world, &goal_yaw_rad, rows)?,
        Runtime::PolicyCrate => {
            let bytes =
                std::fs::read(&args.policy).with_context(|| format!("cannot read {}", args.policy.display()))?;
            deploy::crate_actions(&bytes, &obs_world, &goal_yaw_rad, rows)
                .with_context(|| format!("{}", args.policy.display()))?
        }
    };
    let text = deploy::runtime::actions_csv(&actions);
    if args.out == Path::new("-") {
        std::io::stdout().lock().write_all(text.as_bytes()).context("cannot write to standard output")?;
    } else {
        std::fs::write(&args.out, text).with_context(|| format!("cannot write {}", args.out.display()))?;
    }
    eprintln!("act: {rows} observations through {}", runtime.name());
    Ok(())
}
