//! `aerodash bench train`: end-to-end PPO training throughput, in environment steps per second.
//!
//! The configuration is `configs/default.toml` (compiled in; `--config` replaces it, `--set`
//! amends either): its network, environment, rollout, epochs and minibatch size. A fresh run
//! (the configuration's seed) trains a fixed number of iterations — rollout, GAE, minibatch
//! update — without evaluations, checkpoints or snapshots; the first is a warm-up, the figure is
//! the median over the others. The split of each iteration's time into the environment
//! (`VecEnv::step`: simulation, rewards, resets), rollout inference (normalisation, actor and
//! critic forward, sampling) and the update is reported as medians too.
use super::{median, Figure};
use crate::Global;
use anyhow::{Context, Result};
use ppo::algorithm::Ppo;
use setup::Config;

/// The committed default training configuration.
const DEFAULT_CONFIG: &str = include_str!("../../../../configs/default.toml");

/// The configuration timed: `--config` if given, else `configs/default.toml`; `--set` applied.
fn config(global: &Global) -> Result<Config> {
    if global.config.is_some() {
        return global.config();
    }
    let mut table: toml::Table = DEFAULT_CONFIG.parse().context("configs/default.toml")?;
    for item in &global.set {
        setup::apply_override(&mut table, item)?;
    }
    Ok(Config::from_table(table, "configs/default.toml")?)
}

pub fn run(global: &Global, quick: bool) -> Result<Vec<Figure>> {
    let cfg = config(global)?;
    let iterations = if quick { 2 } else { 5 };
    let mut env = setup::build_env(&cfg)?;
    let mut algo = Ppo::new(cfg.ppo.clone(), &cfg.nn, env.obs_dim(), env.act_dim())?;
    env.reset_all(&mut algo.obs);
    let (mut sps, mut env_s, mut inf_s, mut upd_s, mut total_s) = (vec![], vec![], vec![], vec![], vec![]);
    for it in 0..iterations {
        let rec = algo.iterate(env.as_mut());
        let t = algo.timings;
        eprintln!(
            "bench train: iteration {} {:.0} steps/s (env {:.2} s, inference {:.2} s, GAE {:.3} s, update {:.2} s)",
            it + 1,
            rec.sps,
            t.env_s,
            t.inference_s,
            t.gae_s,
            t.update_s
        );
        if it == 0 && iterations > 1 {
            continue; // warm-up
        }
        sps.push(rec.sps);
        env_s.push(t.env_s);
        inf_s.push(t.inference_s);
        upd_s.push(t.update_s);
        total_s.push(t.env_s + t.inference_s + t.gae_s + t.update_s);
    }
    let batch = cfg.ppo.num_envs * cfg.ppo.rollout_steps;
    let n = sps.len();
    let what = format!(
        "env `{}`, {} envs x {} steps, {} epochs of minibatch {}, actor {:?} critic {:?}; median of {n} iterations",
        cfg.train.env,
        cfg.ppo.num_envs,
        cfg.ppo.rollout_steps,
        cfg.ppo.epochs,
        cfg.ppo.minibatch_size,
        cfg.nn.actor_hidden,
        cfg.nn.critic_hidden
    );
    let total = median(&mut total_s);
    Ok(vec![
        Figure::new("train_env_steps_per_s", median(&mut sps), "steps/s", format!("end-to-end PPO training, {what}")),
        Figure::new("train_iteration_s", total, "s", format!("one iteration ({batch} environment steps)")),
        Figure::new(
            "train_env_s",
            median(&mut env_s),
            "s",
            "per iteration: environment steps (simulation, rewards, resets)",
        ),
        Figure::new(
            "train_inference_s",
            median(&mut inf_s),
            "s",
            "per iteration: rollout inference (normalise, actor + critic forward, sampling)",
        ),
        Figure::new(
            "train_update_s",
            median(&mut upd_s),
            "s",
            "per iteration: minibatch update (gather, loss gradients, Adam)",
        ),
    ])
}
