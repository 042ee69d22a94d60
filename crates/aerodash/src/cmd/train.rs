//! `aerodash train`: PPO on the environment the config names (`train.env`).
//!
//! `aerodash train [--config F] [--set k=v]... [--out runs/NAME]` starts a run;
//! `aerodash train --resume RUN_DIR` continues one from its checkpoint with the configuration stored
//! in it (no other flag needed); `--resume RUN_DIR --set k=v ...` continues it with that
//! configuration amended (e.g. a new `ppo.total_env_steps` or `ppo.log_std_min`): the amended tree
//! replaces `config.resolved.toml` and each `--set` is logged in `RUN_DIR/amendments.log` with the
//! iteration it took effect at. The network, `ppo.num_envs` and `train.env` cannot change.
//! Ctrl-C stops after the current iteration, with a checkpoint.
use crate::Global;
use anyhow::{bail, Context, Result};
use setup::Config;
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
    /// Stop (with a checkpoint; `--resume` continues) once the run has N environment steps. The
    /// learning-rate schedule still runs to `ppo.total_env_steps`, so the result is the first N steps
    /// of the full run: e.g. a curriculum ablation trained for exactly as many steps as the main run.
    #[arg(long, value_name = "N")]
    pub until_steps: Option<u64>,
    /// No progress bar or progress lines.
    #[arg(long)]
    pub quiet: bool,
    /// Only redraw RUN_DIR/curves.png from RUN_DIR/metrics.csv (no training), e.g. after a change
    /// to the plots or for a copied run.
    #[arg(long, value_name = "RUN_DIR", conflicts_with_all = ["out", "resume", "until_steps"])]
    pub replot: Option<PathBuf>,
}

/// What a checkpoint's tensors and environment state are shaped by, which `--set` on `--resume`
/// may not change: the environment, the network and the number of environments.
fn refuse_shape_changes(stored: &Config, new: &Config) -> Result<()> {
    if stored.train.env != new.train.env {
        bail!("--set on --resume: train.env cannot change ({} → {})", stored.train.env, new.train.env);
    }
    if stored.ppo.num_envs != new.ppo.num_envs {
        bail!("--set on --resume: ppo.num_envs cannot change ({} → {})", stored.ppo.num_envs, new.ppo.num_envs);
    }
    let nn = |c: &Config| toml::to_string(&c.nn).unwrap_or_default();
    if nn(stored) != nn(new) {
        bail!("--set on --resume: the network ([nn]) cannot change");
    }
    Ok(())
}

/// Appends the amendment to `RUN_DIR/amendments.log` (one line per `--set`, with the iteration and
/// environment step it takes effect at), so the run's history stays readable next to metrics.csv.
fn record_amendment(dir: &std::path::Path, iteration: u64, env_steps: u64, sets: &[String]) -> Result<()> {
    use std::io::Write;
    let path = dir.join(AMENDMENTS_FILE);
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&path)
        .with_context(|| format!("cannot write {}", path.display()))?;
    for s in sets {
        writeln!(f, "iteration {iteration}, env_steps {env_steps}: --set {s}")
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(())
}

/// The file in a run directory that lists the `--set` amendments made on `--resume`.
pub const AMENDMENTS_FILE: &str = "amendments.log";

pub fn run(args: TrainArgs, global: &Global) -> Result<()> {
    if let Some(dir) = &args.replot {
        let metrics = dir.join("metrics.csv");
        if !metrics.is_file() {
            bail!("--replot {}: no metrics.csv there", dir.display());
        }
        ppo::plot_curves(dir)?;
        eprintln!("redrew {}", dir.join(ppo::trainer::PLOT_FILE).display());
        return Ok(());
    }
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
        if global.config.is_some() {
            bail!("--resume uses the configuration stored in the run's checkpoint; drop --config (--set amends it)");
        }
        let text = ppo::Trainer::checkpoint_config(dir)
            .with_context(|| format!("cannot read the checkpoint in {}", dir.display()))?;
        let table: toml::Table = text.parse().context("the checkpoint's stored config is not valid TOML")?;
        let stored = Config::from_table(table.clone(), "the checkpoint's stored config")?;
        let (cfg, amended) = if global.set.is_empty() {
            (stored, None)
        } else {
            let mut table = table;
            for item in &global.set {
                setup::apply_override(&mut table, item)?;
            }
            let cfg = Config::from_table(table, "the checkpoint's config amended by --set")?;
            refuse_shape_changes(&stored, &cfg)?;
            let text = cfg.to_toml()?;
            (cfg.clone(), Some((cfg.ppo.clone(), text)))
        };
        let env = setup::build_env(&cfg)?;
        let was_amended = amended.is_some();
        let t = ppo::Trainer::resume_amended(dir, env, amended)
            .with_context(|| format!("cannot resume {}", dir.display()))?;
        if was_amended {
            record_amendment(dir, t.iteration(), t.env_steps(), &global.set)?;
        }
        eprintln!("resuming {} at iteration {} ({} env steps)", dir.display(), t.iteration(), t.env_steps());
        t
    } else {
        let cfg = global.config()?;
        let out = args.out.clone().unwrap_or_else(|| {
            let secs =
                std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0);
            PathBuf::from(format!("runs/{}-{secs}", cfg.train.env))
        });
        let env = setup::build_env(&cfg)?;
        let t = ppo::Trainer::new(cfg.ppo.clone(), cfg.nn.clone(), env, &out, &cfg.to_toml()?)
            .with_context(|| format!("cannot start a run in {}", out.display()))?;
        eprintln!("training `{}` into {}", cfg.train.env, out.display());
        t
    };
    trainer.set_quiet(args.quiet);
    trainer.set_pause_at(args.until_steps);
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
