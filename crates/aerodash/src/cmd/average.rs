//! `aerodash average --out DIR POLICY...` (or `--run RUN --from-steps A --to-steps B`): one policy
//! whose weights are the element-wise mean of several snapshots of a run (stochastic weight
//! averaging, [`nn::GaussianPolicy::average`]).
//!
//! Why: late in a run, neighbouring snapshots 2 M steps apart hover at different constant offsets
//! from the goal (0.03–0.16 m), which decides whether the 0.2 m settle test passes; picking "the
//! best" snapshot by its evaluation is a selection on the evaluation tasks. The average of the
//! snapshots of a window is one policy chosen before it is evaluated (policies/s2s-ppo/README.md has
//! the measurements).
//!
//! Writes `DIR/policy.safetensors`, `DIR/config.resolved.toml` (the training config of the last
//! input, as `--policy` would find it) and `DIR/average.json` (the inputs, in order).

use super::common::{load_weights, training_config_of};
use crate::Global;
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};

/// Arguments of `aerodash average`.
#[derive(Debug, clap::Args)]
pub struct AverageArgs {
    /// Policies to average: policy directories, policy.safetensors files or a run's snapshots.
    #[arg(value_name = "POLICY")]
    pub policies: Vec<PathBuf>,
    /// Instead of listing them: every snapshot in RUN/snapshots/ with `--from-steps ≤ env steps ≤
    /// --to-steps`.
    #[arg(long, value_name = "RUN", conflicts_with = "policies")]
    pub run: Option<PathBuf>,
    /// First environment step of the `--run` window (inclusive).
    #[arg(long, value_name = "STEPS", requires = "run", default_value_t = 0)]
    pub from_steps: u64,
    /// Last environment step of the `--run` window (inclusive).
    #[arg(long, value_name = "STEPS", requires = "run", default_value_t = u64::MAX)]
    pub to_steps: u64,
    /// Output policy directory (created).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

/// Environment steps in a snapshot's name (`policy_<steps>.safetensors`), if it is one.
pub fn snapshot_steps(path: &Path) -> Option<u64> {
    let name = path.file_name()?.to_str()?;
    name.strip_prefix("policy_")?.strip_suffix(".safetensors")?.parse().ok()
}

/// The snapshots of `run` within [from, to] env steps, in step order.
fn run_window(run: &Path, from: u64, to: u64) -> Result<Vec<PathBuf>> {
    let dir = run.join("snapshots");
    let mut found: Vec<(u64, PathBuf)> = std::fs::read_dir(&dir)
        .with_context(|| format!("--run {}: cannot list {}", run.display(), dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter_map(|p| snapshot_steps(&p).map(|s| (s, p)))
        .filter(|(s, _)| (from..=to).contains(s))
        .collect();
    found.sort();
    if found.is_empty() {
        bail!(
            "--run {}: no snapshot in {} within --from-steps {from} .. --to-steps {to}",
            run.display(),
            dir.display()
        );
    }
    Ok(found.into_iter().map(|(_, p)| p).collect())
}

pub fn run(args: AverageArgs, _global: &Global) -> Result<()> {
    let inputs = match &args.run {
        Some(run) => {
            if args.from_steps > args.to_steps {
                bail!("--from-steps {} is after --to-steps {}", args.from_steps, args.to_steps);
            }
            run_window(run, args.from_steps, args.to_steps)?
        }
        None if args.policies.is_empty() => bail!("give the policies to average, or --run RUN"),
        None => args.policies.clone(),
    };
    let mut policies = Vec::with_capacity(inputs.len());
    let mut configs = Vec::with_capacity(inputs.len());
    for p in &inputs {
        policies.push(load_weights(p)?);
        configs.push(training_config_of(p));
    }
    let config = configs.last().cloned().flatten().with_context(|| {
        format!("{}: no config.resolved.toml beside it (nor one directory up); the averaged policy needs its training config", inputs.last().unwrap().display())
    })?;
    let text = std::fs::read_to_string(&config).with_context(|| format!("cannot read {}", config.display()))?;
    let differ = configs.iter().flatten().any(|c| std::fs::read_to_string(c).map(|t| t != text).unwrap_or(true));
    let averaged = nn::GaussianPolicy::average(&policies)?;
    std::fs::create_dir_all(&args.out).with_context(|| format!("cannot create {}", args.out.display()))?;
    averaged.save(&args.out.join("policy.safetensors"))?;
    std::fs::write(args.out.join("config.resolved.toml"), &text)
        .with_context(|| format!("cannot write into {}", args.out.display()))?;
    let record = serde_json::json!({
        "method": "element-wise mean of actor weights, log_std and observation normaliser (SWA)",
        "config_from": config.display().to_string(),
        "inputs": inputs.iter().map(|p| serde_json::json!({
            "path": p.display().to_string(),
            "env_steps": snapshot_steps(p),
        })).collect::<Vec<_>>(),
    });
    std::fs::write(args.out.join("average.json"), serde_json::to_string_pretty(&record)? + "\n")?;
    eprintln!("averaged {} policies into {} (config from {})", inputs.len(), args.out.display(), config.display());
    if differ {
        eprintln!("note: the inputs' training configs differ; config.resolved.toml is the last one's");
    }
    Ok(())
}
