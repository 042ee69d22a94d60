//! `aerodash train`: PPO on the environment the config names (`train.env`).
//!
//! `aerodash train [--config F] [--set k=v]... [--out runs/NAME]` starts a run;
//! `aerodash train --resume RUN_DIR` continues one from its checkpoint with the configuration stored
//! in it (no other flag needed). Ctrl-C stops after the current iteration, with a checkpoint.
use crate::config::Config;
use crate::Global;
use anyhow::{bail, Context, Result};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// Arguments of `aerodash train`.
#[derive(Debug, clap::Args)]
pub struct TrainArgs {
    /// Run directory to create (default: runs/<env>-<unix seconds>).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Continue the run in DIR from its checkpoint (uses the configuration stored there).
    #[arg(long, value_name = "RUN_DIR", conflicts_with = "out")]
    pub resume: Option<PathBuf>,
    /// No progress bar or progress lines.
    #[arg(long)]
    pub quiet: bool,
}

/// The environment `cfg.train.env` names, with `cfg.ppo.num_envs` copies.
pub fn build_env(cfg: &Config) -> Result<Box<dyn ppo::VecEnv>> {
    match cfg.train.env.as_str() {
        "pointmass" => Ok(Box::new(
            ppo::envs::PointMassEnv::new(cfg.ppo.pointmass.clone(), cfg.ppo.num_envs, cfg.ppo.seed)
                .context("building the point-mass environment")?,
        )),
        "quadrotor" => {
            // The environments' random streams derive from both seeds, so `--set ppo.seed=N`
            // alone gives an independent run.
            let mut task_cfg = cfg.task.clone();
            task_cfg.seed = task_cfg.seed ^ cfg.ppo.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15);
            let limits = pmm::Limits::from_config(&cfg.pmm);
            limits.validate().context("[pmm] limits of the PMM reference")?;
            Ok(Box::new(
                task::QuadEnv::new(cfg.ppo.num_envs, &task_cfg, &cfg.sim, limits)
                    .context("building the quadrotor environment")?,
            ))
        }
        other => bail!("train.env: unknown environment `{other}` (known: pointmass, quadrotor)"),
    }
}

pub fn run(args: TrainArgs, global: &Global) -> Result<()> {
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        // A second handler registration (e.g. in tests) is harmless to ignore.
        let _ = ctrlc::set_handler(move || {
            if !stop.swap(true, Ordering::SeqCst) {
                eprintln!("\nCtrl-C: stopping after this iteration (a checkpoint will be written)");
            }
        });
    }
    let mut trainer = if let Some(dir) = &args.resume {
        if global.config.is_some() || !global.set.is_empty() {
            bail!("--resume uses the configuration stored in the run's checkpoint; drop --config/--set");
        }
        let text = ppo::Trainer::checkpoint_config(dir)
            .with_context(|| format!("cannot read the checkpoint in {}", dir.display()))?;
        let table: toml::Table = text.parse().context("the checkpoint's stored config is not valid TOML")?;
        let cfg = Config::from_table(table).context("the checkpoint's stored config")?;
        let env = build_env(&cfg)?;
        let t = ppo::Trainer::resume(dir, env).with_context(|| format!("cannot resume {}", dir.display()))?;
        eprintln!("resuming {} at iteration {} ({} env steps)", dir.display(), t.iteration(), t.env_steps());
        t
    } else {
        let cfg = global.config()?;
        let out = args.out.clone().unwrap_or_else(|| {
            let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0);
            PathBuf::from(format!("runs/{}-{secs}", cfg.train.env))
        });
        let env = build_env(&cfg)?;
        let t = ppo::Trainer::new(cfg.ppo.clone(), cfg.nn.clone(), env, &out, &cfg.to_toml()?)
            .with_context(|| format!("cannot start a run in {}", out.display()))?;
        eprintln!("training `{}` into {}", cfg.train.env, out.display());
        t
    };
    trainer.set_quiet(args.quiet);
    trainer.set_stop_flag(stop);
    let s = trainer.run().context("training failed")?;
    let ret = s.last.as_ref().and_then(|r| r.get("ep_return_mean")).unwrap_or(f64::NAN);
    println!(
        "{} after {} iterations, {} env steps; last mean episode return {:.4}; run dir {}",
        if s.stopped { "stopped" } else { "finished" },
        s.iterations,
        s.env_steps,
        ret,
        trainer.run_dir().display()
    );
    Ok(())
}
