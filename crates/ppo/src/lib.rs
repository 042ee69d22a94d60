//! `ppo`: proximal policy optimisation (Schulman et al. 2017) on the CPU, for any vectorised
//! environment.
//!
//! - [`VecEnv`] / [`StepBuffers`] ([`env`]): the interface environments implement (the quadrotor
//!   task in the `task` crate; the built-in [`envs::PointMassEnv`] for tests).
//! - [`learner::Learner`]: actor + critic MLPs (`nn`), Adam, observation normaliser, and the PPO loss
//!   gradients over fixed row chunks (thread-count independent).
//! - [`gae::compute_gae`]: GAE(λ) with truncation bootstrapping.
//! - [`Trainer`]: rollouts, minibatch epochs, the run directory (metrics.csv, curves.png,
//!   checkpoints, policy.safetensors), progress display, bit-exact resume.
//! - [`PpoConfig`]: the `[ppo]` table, every hyperparameter documented with its unit.

#![forbid(unsafe_code)]

pub mod config;
pub mod env;
pub mod envs;
pub mod gae;
pub mod learner;
pub mod trainer;

pub use config::PpoConfig;
pub use env::{StepBuffers, VecEnv};
pub use trainer::{plot_curves, IterationRecord, RunSummary, Trainer, METRIC_COLUMNS};

/// Errors of the `ppo` crate.
#[derive(Debug, thiserror::Error)]
pub enum PpoError {
    /// A configuration field is invalid (the message names it).
    #[error("invalid config: {0}")]
    Config(String),
    /// A checkpoint is missing data or inconsistent with the configuration.
    #[error("bad checkpoint: {0}")]
    Checkpoint(String),
    /// Reading or writing a run-directory file failed.
    #[error("I/O error: {0}")]
    Io(String),
    /// An error from the network crate.
    #[error(transparent)]
    Nn(#[from] nn::NnError),
}
