//! `ppo`: proximal policy optimisation (Schulman et al. 2017) on the CPU, for any vectorised
//! environment.
//!
//! - [`VecEnv`] / [`StepBuffers`] ([`env`]): the interface environments implement (the built-in
//!   [`envs::PointMassEnv`] for tests; others live in their own crates).
//! - [`learner::Learner`]: actor + critic MLPs (`nn`), Adam, observation normaliser, and the PPO
//!   loss next to its gradient over fixed row chunks (thread-count independent).
//! - [`gae::compute_gae`]: GAE(λ) with truncation bootstrapping.
//! - [`algorithm::Ppo`]: one iteration — rollout collection, GAE, the minibatch update — and the
//!   state it carries between iterations; no files.
//! - [`IterationRecord`] ([`metrics`]): an iteration's metrics as named fields and their
//!   `metrics.csv` columns [`METRIC_COLUMNS`].
//! - [`Checkpoint`] ([`checkpoint`]): the versioned checkpoint file, read and written in one place.
//! - [`run_dir::RunDir`]: the run directory's files (configuration, metrics, snapshots).
//! - [`Trainer`]: the loop over a run directory: fresh runs, bit-exact resume, amended resume,
//!   [`Trainer::init_actor`], checkpoints, snapshots, telling a [`TrainObserver`] (progress
//!   display and plots are the caller's).
//! - [`PpoConfig`]: the `[ppo]` table, every hyperparameter documented with its unit.

#![forbid(unsafe_code)]

pub mod algorithm;
pub mod checkpoint;
pub mod config;
pub mod env;
pub mod envs;
pub mod gae;
pub mod learner;
pub mod metrics;
pub mod observer;
pub mod run_dir;
pub mod trainer;

pub use checkpoint::{Checkpoint, CHECKPOINT_VERSION};
pub use config::PpoConfig;
pub use env::{StepBuffers, VecEnv};
pub use metrics::{IterationRecord, METRIC_COLUMNS};
pub use observer::{NoObserver, TrainObserver};
pub use trainer::{RunSummary, Trainer};

use std::path::PathBuf;

/// Errors of the `ppo` crate.
#[derive(Debug, thiserror::Error)]
pub enum PpoError {
    /// A configuration field is invalid (the message names it).
    #[error("invalid config: {0}")]
    Config(String),
    /// A checkpoint is missing data or inconsistent with the configuration.
    #[error("bad checkpoint: {0}")]
    Checkpoint(String),
    /// A checkpoint file could not be read or written.
    #[error("checkpoint {}", path.display())]
    CheckpointFile {
        /// The file.
        path: PathBuf,
        /// What failed.
        #[source]
        source: nn::NnError,
    },
    /// A checkpoint of a format version this build does not read.
    #[error(
        "{}: checkpoint format version {found}, but this build reads versions 1 to {supported} \
         (it writes version {supported})",
        path.display()
    )]
    CheckpointVersion {
        /// The file.
        path: PathBuf,
        /// The version in the file.
        found: u32,
        /// The newest version this build reads and the one it writes.
        supported: u32,
    },
    /// The environment refused the state stored in a checkpoint.
    #[error("bad checkpoint: environment state: {0}")]
    EnvState(String),
    /// A policy file's network does not fit the run's (`Trainer::init_actor`).
    #[error("the policy's network does not fit the run's: {0}")]
    ActorMismatch(String),
    /// Reading or writing a run-directory file failed.
    #[error("I/O error on {}", path.display())]
    File {
        /// The file or directory.
        path: PathBuf,
        /// What failed.
        #[source]
        source: std::io::Error,
    },
    /// An error from the network crate.
    #[error(transparent)]
    Nn(#[from] nn::NnError),
}
