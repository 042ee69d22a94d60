//! The `[ppo]` configuration table (and its `[ppo.pointmass]` sub-table).

use crate::envs::pointmass::PointMassConfig;
use crate::PpoError;
use serde::{Deserialize, Serialize};

/// Settings of the `ppo` crate: the `[ppo]` table of the config tree.
///
/// Defaults follow the paper where it states a value (500 envs, γ = 0.99, learning rate linear
/// 5e-4 → 2e-5, 3·10⁹ steps, 2×256 networks in `[nn]`); the rest (epochs, minibatch, clip range,
/// λ, entropy) are the common PPO defaults (the paper does not give them).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PpoConfig {
    /// Parallel environments stepped together (count).
    pub num_envs: usize,
    /// Steps per environment in each rollout (count); batch = num_envs × rollout_steps samples.
    pub rollout_steps: usize,
    /// Training stops after this many environment steps (all envs together).
    pub total_env_steps: u64,
    /// Passes over each rollout batch (count).
    pub epochs: usize,
    /// Samples per gradient step (count); the batch is shuffled and cut into minibatches (a last
    /// shorter one keeps the remainder).
    pub minibatch_size: usize,
    /// Discount factor γ per step (dimensionless).
    pub gamma: f64,
    /// GAE λ (dimensionless, 0 = one-step TD, 1 = Monte Carlo).
    pub gae_lambda: f64,
    /// PPO clip range ε of the probability ratio (dimensionless).
    pub clip_range: f64,
    /// Weight of the value loss mean((V − R)²) in the total loss (dimensionless).
    pub value_coef: f64,
    /// Weight of the entropy bonus (nats⁻¹ of loss).
    pub entropy_coef: f64,
    /// Global gradient L2-norm limit (0 = no clipping).
    pub max_grad_norm: f64,
    /// Adam learning rate where the current training leg starts (per unit gradient): step 0 for a
    /// fresh run, the resume step for a run resumed with `--set` or `--init-actor`.
    pub lr_start: f64,
    /// Learning rate reached at `total_env_steps` (linear from the leg's start).
    pub lr_end: f64,
    /// Stop an iteration's epochs once a minibatch's approximate KL exceeds 1.5 × this (nats; 0 = off).
    pub target_kl: f64,
    /// Normalise advantages to zero mean, unit variance per minibatch.
    pub normalise_advantages: bool,
    /// Seed of every random draw of the trainer (sampling, shuffling, initialisation) and of the
    /// built-in environment.
    pub seed: u64,
    /// Write a checkpoint (and policy.safetensors) every this many iterations (count, ≥ 1).
    pub checkpoint_every_iters: u64,
    /// Also keep a copy of the policy every this many iterations (count; 0 = off), as
    /// `snapshots/policy_<env steps, zero-padded to 12 digits>.safetensors` in the run directory:
    /// the last iterate is not always the best (docs/PPO.md), and `aerodash eval` on the snapshots
    /// picks the one to ship. Each is ~0.3 MB.
    pub snapshot_every_iters: u64,
    /// Initial log standard deviation of the Gaussian policy (ln of action units).
    pub log_std_init: f64,
    /// Floor of the policy's log standard deviation (ln of action units), applied after every
    /// gradient step; the default −20 never binds. Keeps PPO exploring: without it the quadrotor
    /// task's σ collapsed to 0.03 within 20 M steps and learning stalled (docs/PPO.md).
    pub log_std_min: f64,
    /// Ceiling of the policy's log standard deviation (ln of action units), applied after every
    /// gradient step; the default 20 never binds. For a fine-tuning leg on `--resume` that lowers
    /// the exploration noise at once (e.g. −3.0, σ ≤ 0.05) instead of waiting for the gradient to
    /// shrink it: the hover offset of the shipped policy fell with σ (docs/PPO.md). A `log_std_init`
    /// above it is lowered to it at the first gradient step.
    pub log_std_max: f64,
    /// Redraw the plots every this many iterations (count; 0 = only at the end).
    pub plot_every_iters: u64,
    /// The built-in point-mass environment (`train.env = "pointmass"`).
    pub pointmass: PointMassConfig,
}

impl Default for PpoConfig {
    fn default() -> Self {
        Self {
            num_envs: 500,
            rollout_steps: 2000,
            total_env_steps: 3_000_000_000,
            epochs: 5,
            minibatch_size: 65_536,
            gamma: 0.99,
            gae_lambda: 0.95,
            clip_range: 0.2,
            value_coef: 0.5,
            entropy_coef: 0.0,
            max_grad_norm: 0.5,
            lr_start: 5e-4,
            lr_end: 2e-5,
            target_kl: 0.0,
            normalise_advantages: true,
            seed: 0,
            checkpoint_every_iters: 10,
            snapshot_every_iters: 0,
            log_std_init: 0.0,
            log_std_min: -20.0,
            log_std_max: 20.0,
            plot_every_iters: 10,
            pointmass: PointMassConfig::default(),
        }
    }
}

impl PpoConfig {
    /// Checks every field; the error names the offending one.
    pub fn validate(&self) -> Result<(), PpoError> {
        let bad = |f: &str, why: String| Err(PpoError::Config(format!("ppo.{f} {why}")));
        if self.num_envs == 0 || self.num_envs > 1_000_000 {
            return bad("num_envs", format!("must be in 1..=1000000, got {}", self.num_envs));
        }
        if self.rollout_steps == 0 {
            return bad("rollout_steps", "must be ≥ 1".into());
        }
        if self.num_envs.saturating_mul(self.rollout_steps) > 200_000_000 {
            return bad(
                "rollout_steps",
                format!("× num_envs = {} samples is too large a batch", self.num_envs * self.rollout_steps),
            );
        }
        if self.total_env_steps == 0 {
            return bad("total_env_steps", "must be ≥ 1".into());
        }
        if self.epochs == 0 {
            return bad("epochs", "must be ≥ 1".into());
        }
        if self.minibatch_size == 0 {
            return bad("minibatch_size", "must be ≥ 1".into());
        }
        let unit = |f: &str, v: f64, lo_open: bool| -> Result<(), PpoError> {
            let ok = v.is_finite() && v <= 1.0 && if lo_open { v > 0.0 } else { v >= 0.0 };
            if ok {
                Ok(())
            } else {
                Err(PpoError::Config(format!("ppo.{f} must be in {}0, 1], got {v}", if lo_open { "(" } else { "[" })))
            }
        };
        unit("gamma", self.gamma, true)?;
        unit("gae_lambda", self.gae_lambda, false)?;
        for (f, v) in [
            ("clip_range", self.clip_range),
            ("value_coef", self.value_coef),
            ("entropy_coef", self.entropy_coef),
            ("max_grad_norm", self.max_grad_norm),
            ("lr_end", self.lr_end),
            ("target_kl", self.target_kl),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(f, format!("must be finite and ≥ 0, got {v}"));
            }
        }
        if self.clip_range <= 0.0 {
            return bad("clip_range", format!("must be > 0, got {}", self.clip_range));
        }
        if !(self.lr_start.is_finite() && self.lr_start > 0.0 && self.lr_start < 1.0) {
            return bad("lr_start", format!("must be in (0, 1), got {}", self.lr_start));
        }
        if self.checkpoint_every_iters == 0 {
            return bad("checkpoint_every_iters", "must be ≥ 1".into());
        }
        if !(self.log_std_init.is_finite() && (-10.0..=5.0).contains(&self.log_std_init)) {
            return bad("log_std_init", format!("must be in [-10, 5], got {}", self.log_std_init));
        }
        if !(self.log_std_min.is_finite() && self.log_std_min <= self.log_std_init) {
            return bad(
                "log_std_min",
                format!("must be finite and ≤ log_std_init = {}, got {}", self.log_std_init, self.log_std_min),
            );
        }
        if !(self.log_std_max.is_finite() && self.log_std_max >= self.log_std_min) {
            return bad(
                "log_std_max",
                format!("must be finite and ≥ log_std_min = {}, got {}", self.log_std_min, self.log_std_max),
            );
        }
        self.pointmass.validate()
    }

    /// Learning rate after `env_steps` steps in a leg that started at `leg_start_env_steps`: linear
    /// from `lr_start` at the leg's first step to `lr_end` at `total_env_steps` (`lr_end` from
    /// there on). A run's first leg starts at step 0.
    pub fn learning_rate(&self, env_steps: u64, leg_start_env_steps: u64) -> f64 {
        let done = env_steps.saturating_sub(leg_start_env_steps) as f64;
        let span = self.total_env_steps.saturating_sub(leg_start_env_steps) as f64;
        let frac = if span > 0.0 { (done / span).clamp(0.0, 1.0) } else { 1.0 };
        self.lr_start + (self.lr_end - self.lr_start) * frac
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn learning_rate_is_linear_over_the_leg() {
        let c = PpoConfig { lr_start: 1e-3, lr_end: 1e-4, total_env_steps: 1000, ..Default::default() };
        let close = |a: f64, b: f64| (a - b).abs() < 1e-15;
        assert_eq!(c.learning_rate(0, 0), 1e-3);
        assert!(close(c.learning_rate(500, 0), 5.5e-4));
        assert_eq!(c.learning_rate(600, 600), 1e-3);
        assert!(close(c.learning_rate(800, 600), 5.5e-4));
        assert!(close(c.learning_rate(2000, 600), 1e-4));
        assert!(close(c.learning_rate(1000, 1000), 1e-4));
        // Leg start 0 is the whole-run schedule: env_steps / total_env_steps, bit for bit.
        let frac = 333.0f64 / 1000.0;
        assert_eq!(c.learning_rate(333, 0), 1e-3 + (1e-4 - 1e-3) * frac);
    }
}
