//! `aerodash train`: PPO on the environment the config names (`train.env`).
//!
//! `aerodash train [--config F] [--set k=v]... [--out runs/NAME]` starts a run;
//! `aerodash train --resume RUN_DIR` continues one from its checkpoint with the configuration stored
//! in it (no other flag needed); `--resume RUN_DIR --set k=v ...` continues it with that
//! configuration amended (e.g. a new `ppo.total_env_steps` or `ppo.log_std_min`): the amended tree
//! replaces `config.resolved.toml`, each `--set` is logged in `RUN_DIR/amendments.log` with the
//! iteration it took effect at, and a new leg of the learning-rate schedule starts there. The
//! network, `ppo.num_envs` and `train.env` cannot change. `--resume SRC --out NEW` continues a copy
//! of SRC in NEW and leaves SRC as it is; a shipped policy is only resumed that way.
//! `--init-actor POLICY_FILE` gives a fresh or resumed run the actor of a policy file.
//! Ctrl-C stops after the current iteration, with a checkpoint.
use crate::progress::{plot_curves, TrainProgress, PLOT_FILE};
use crate::Global;
use anyhow::{bail, Context, Result};
use ppo::run_dir::{CHECKPOINT_FILE, CONFIG_FILE, METRICS_FILE};
use setup::Config;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// Arguments of `aerodash train`.
///
/// Fine-tuning from another network: `--init-actor POLICY_FILE` takes the actor network, log-std
/// and observation normaliser (mean, variance, count, asinh scale) of a `policy.safetensors` file
/// (as `nn::GaussianPolicy::save` writes it, e.g. the output of `aerodash imitate`). With
/// `--resume RUN` the run continues from its checkpoint (critic and its Adam state, environments,
/// curriculum and counters kept) with that actor and a fresh Adam state for it, logged in
/// `amendments.log`; without `--resume` a fresh run starts with that actor (`--config`, `--set`,
/// `--out` as usual). Either way a new leg of the learning-rate schedule starts: `ppo.lr_start` at
/// the present step, `ppo.lr_end` at `ppo.total_env_steps`. A policy whose layer sizes, activation,
/// observation width or observation clip differ from the run's network is refused.
///
/// Shipped policies: `--resume DIR` without `--out` is refused when DIR holds an `eval.json`
/// (an evaluated, shipped policy) or lies directly in a directory named `policies`; `--resume DIR
/// --out NEW` copies the run (checkpoint, config.resolved.toml, metrics.csv, amendments.log) into
/// NEW and continues there, leaving DIR unchanged.
#[derive(Debug, clap::Args)]
pub struct TrainArgs {
    /// Run directory to create (default: runs/<env>-<unix seconds>); with `--resume`, the directory
    /// a copy of the resumed run continues in.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Continue the run in DIR from its checkpoint (uses the configuration stored there).
    #[arg(long, value_name = "RUN_DIR")]
    pub resume: Option<PathBuf>,
    /// Take the actor network, log-std and observation normaliser from this policy file (see
    /// above); with `--resume`, into the resumed run.
    #[arg(long, value_name = "POLICY_FILE")]
    pub init_actor: Option<PathBuf>,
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
    #[arg(long, value_name = "RUN_DIR", conflicts_with_all = ["out", "resume", "until_steps", "init_actor"])]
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

/// Appends `lines` to `RUN_DIR/amendments.log`, each prefixed with the iteration and environment
/// step it takes effect at, so the run's history stays readable next to metrics.csv.
fn record_amendment(dir: &Path, iteration: u64, env_steps: u64, lines: &[String]) -> Result<()> {
    use std::io::Write;
    if lines.is_empty() {
        return Ok(());
    }
    let path = dir.join(AMENDMENTS_FILE);
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&path)
        .with_context(|| format!("cannot write {}", path.display()))?;
    for s in lines {
        writeln!(f, "iteration {iteration}, env_steps {env_steps}: {s}")
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(())
}

/// The file in a run directory that lists the amendments made on `--resume` (`--set`,
/// `--init-actor`, copies).
pub const AMENDMENTS_FILE: &str = "amendments.log";

/// The files `--resume SRC --out NEW` copies (those present).
const RUN_FILES: [&str; 4] = [CHECKPOINT_FILE, CONFIG_FILE, METRICS_FILE, AMENDMENTS_FILE];

/// True for a directory that is a shipped policy: it holds an `eval.json`, or its parent directory
/// is named `policies`.
fn is_shipped_policy(dir: &Path) -> bool {
    if dir.join("eval.json").is_file() {
        return true;
    }
    let dir = dir.canonicalize().unwrap_or_else(|_| dir.to_path_buf());
    dir.parent().and_then(|p| p.file_name()).is_some_and(|n| n == "policies")
}

/// Copies the run files of `src` into `dst` (created; refused when it already holds a run).
fn copy_run(src: &Path, dst: &Path) -> Result<()> {
    if !src.join(CHECKPOINT_FILE).is_file() {
        bail!("--resume {}: no {CHECKPOINT_FILE} there", src.display());
    }
    if dst.join(CHECKPOINT_FILE).exists() {
        bail!("--out {} already holds a run (resume it directly, or choose another --out)", dst.display());
    }
    std::fs::create_dir_all(dst).with_context(|| format!("cannot create {}", dst.display()))?;
    for f in RUN_FILES {
        if src.join(f).is_file() {
            std::fs::copy(src.join(f), dst.join(f))
                .with_context(|| format!("cannot copy {} into {}", src.join(f).display(), dst.display()))?;
        }
    }
    Ok(())
}

/// Reads the policy file of `--init-actor`.
fn load_policy(path: &Path) -> Result<nn::GaussianPolicy> {
    nn::GaussianPolicy::load(path)
        .with_context(|| format!("--init-actor {}: cannot read the policy file", path.display()))
}

/// For a quadrotor run, an `--init-actor` file must describe itself (a policy bundle) and say
/// that its network means what the run's does: the same observation (checked by the loader),
/// action map and control period. The point-mass test environment has no bundle to check.
fn check_init_actor(path: &Path, cfg: &setup::Config) -> Result<()> {
    if cfg.train.env != "quadrotor" {
        return Ok(());
    }
    let bundle = task::PolicyBundle::load(path).with_context(|| format!("--init-actor {}", path.display()))?;
    let run = task::BundleSpec::for_training(&cfg.task, &cfg.sim)?;
    let (file, want) = (&bundle.spec, &run);
    if file.action_map != want.action_map || file.control_period_s != want.control_period_s {
        bail!(
            "--init-actor {}: the policy file's action map {:?} every {} s does not match the run's {:?} every {} s",
            path.display(),
            file.action_map,
            file.control_period_s,
            want.action_map,
            want.control_period_s
        );
    }
    Ok(())
}

/// The run directory `--resume SRC [--out NEW]` continues in (a copy of SRC in NEW when given).
fn resume_dir(src: &Path, out: Option<&Path>) -> Result<PathBuf> {
    let same = |a: &Path, b: &Path| a.canonicalize().ok().is_some_and(|a| b.canonicalize().ok() == Some(a));
    match out {
        Some(out) if !same(src, out) => {
            copy_run(src, out)?;
            Ok(out.to_path_buf())
        }
        _ if is_shipped_policy(src) => bail!(
            "--resume {}: this is a shipped policy (it holds eval.json or lies in policies/); add --out NEW \
             to continue a copy of it in NEW",
            src.display()
        ),
        _ => Ok(src.to_path_buf()),
    }
}

pub fn run(args: TrainArgs, global: &Global) -> Result<()> {
    if let Some(dir) = &args.replot {
        let metrics = dir.join(METRICS_FILE);
        if !metrics.is_file() {
            bail!("--replot {}: no metrics.csv there", dir.display());
        }
        plot_curves(dir);
        eprintln!("redrew {}", dir.join(PLOT_FILE).display());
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
    let policy = args.init_actor.as_deref().map(load_policy).transpose()?;
    let init_line = |p: &Path| {
        format!("--init-actor {} (actor, log_std and observation normaliser; actor Adam state reset)", p.display())
    };
    let (mut trainer, run_cfg) = if let Some(src) = &args.resume {
        if global.config.is_some() {
            bail!("--resume uses the configuration stored in the run's checkpoint; drop --config (--set amends it)");
        }
        // Read before anything is copied, so that a bad source leaves no directory behind.
        let text = ppo::Trainer::checkpoint_config(src)
            .with_context(|| format!("cannot read the checkpoint in {}", src.display()))?;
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
        if let Some(path) = &args.init_actor {
            check_init_actor(path, &cfg)?;
        }
        let dir = resume_dir(src, args.out.as_deref())?;
        let env = setup::build_env(&cfg)?;
        let was_amended = amended.is_some();
        let mut t = ppo::Trainer::resume_amended(&dir, env, amended)
            .with_context(|| format!("cannot resume {}", dir.display()))?;
        t.set_policy_metadata(setup::policy_metadata(&cfg)?);
        let mut log = Vec::new();
        if dir != *src {
            log.push(format!("continued from a copy of {}", src.display()));
        }
        if was_amended {
            log.extend(global.set.iter().map(|s| format!("--set {s}")));
        }
        if let (Some(p), Some(path)) = (&policy, &args.init_actor) {
            t.init_actor(p).with_context(|| format!("--init-actor {}", path.display()))?;
            // The replaced actor is on disk before anything else happens.
            t.save_checkpoint().context("cannot write the checkpoint with the new actor")?;
            log.push(init_line(path));
        }
        record_amendment(&dir, t.iteration(), t.env_steps(), &log)?;
        eprintln!("resuming {} at iteration {} ({} env steps)", dir.display(), t.iteration(), t.env_steps());
        (t, cfg)
    } else {
        let cfg = global.config()?;
        let out = args.out.clone().unwrap_or_else(|| {
            let secs =
                std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0);
            PathBuf::from(format!("runs/{}-{secs}", cfg.train.env))
        });
        let env = setup::build_env(&cfg)?;
        if let (Some(p), Some(path)) = (&policy, &args.init_actor) {
            // Checked before the run directory is created, so that a refusal leaves nothing behind.
            check_init_actor(path, &cfg)?;
            let mut sizes = vec![env.obs_dim()];
            sizes.extend(&cfg.nn.actor_hidden);
            sizes.push(env.act_dim());
            if p.actor.sizes() != sizes.as_slice() || p.actor.activation() != cfg.nn.activation {
                bail!(
                    "--init-actor {}: actor layer sizes [obs, hidden..., act] and activation: the run has \
                     {sizes:?} {:?}, the policy file {:?} {:?}",
                    path.display(),
                    cfg.nn.activation,
                    p.actor.sizes(),
                    p.actor.activation()
                );
            }
        }
        let mut t = ppo::Trainer::new(cfg.ppo.clone(), cfg.nn.clone(), env, &out, &cfg.to_toml()?)
            .with_context(|| format!("cannot start a run in {}", out.display()))?;
        t.set_policy_metadata(setup::policy_metadata(&cfg)?);
        if let (Some(p), Some(path)) = (&policy, &args.init_actor) {
            t.init_actor(p).with_context(|| format!("--init-actor {}", path.display()))?;
            record_amendment(&out, 0, 0, &[init_line(path)])?;
        }
        eprintln!("training `{}` into {}", cfg.train.env, out.display());
        (t, cfg)
    };
    trainer.set_pause_at(args.until_steps);
    trainer.set_stop_flag(stop);
    let mut progress = TrainProgress::new(args.quiet, run_cfg.ppo.plot_every_iters).with_rest_point(&run_cfg);
    let s = trainer.run(&mut progress).context("training failed")?;
    let ret = s.last.as_ref().map(|r| r.ep_return_mean).unwrap_or(f64::NAN);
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
