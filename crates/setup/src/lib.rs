//! `setup`: the one configuration tree of Aerodash ([`Config`]) and the wiring from a resolved
//! config to the objects it describes: the training environment ([`build_env`]) that `ppo`'s
//! trainer runs, the controllers that fly evaluations ([`controller_factory`]), a policy with
//! the config it flies under ([`load_policy`]), its rest point at the goal ([`rest_point`]) and a
//! run's learning curve over its snapshots ([`curve`]). The command-line tool and the end-to-end tests go through these functions, so a
//! run in a test is built exactly as `aerodash train` builds it.

#![forbid(unsafe_code)]

mod config;
pub mod curve;
mod env;
mod flight;

pub use config::{apply_override, Config, TrainSection, RESOLVED_FILE};
pub use env::{build_env, policy_metadata};
pub use flight::{
    controller_factory, load_policy, policy_config, policy_file, rest_point, training_config_of, ControllerChoice,
    ControllerKind, Factory, LoadedPolicy, REST_POINT_FLIGHT_S,
};

use std::path::PathBuf;

/// Errors of reading, amending, resolving and wiring a configuration.
#[derive(Debug, thiserror::Error)]
pub enum SetupError {
    /// A config file could not be read.
    #[error("cannot read config file {path}")]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// A config file or stored config is not valid TOML.
    #[error("malformed TOML in {what}")]
    Toml {
        /// Which text (a file's path or "the checkpoint's stored config").
        what: String,
        /// The parser's message.
        #[source]
        source: toml::de::Error,
    },
    /// A `--set key.path=value` override is malformed.
    #[error("--set {item}: {reason}")]
    Override {
        /// The override as given.
        item: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A key is unknown or a value has the wrong type; `key` is its full path.
    #[error("invalid configuration ({source_name}): at key `{key}`: {message}")]
    Invalid {
        /// Where the tree came from (a file, defaults, a checkpoint).
        source_name: String,
        /// The full key path.
        key: String,
        /// The deserialiser's message.
        message: String,
    },
    /// The resolved tree could not be serialised.
    #[error("cannot serialise the resolved config")]
    Serialise(#[source] toml::ser::Error),
    /// Writing an output file failed.
    #[error("cannot write {path}")]
    Write {
        /// The file or directory.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// A run directory's file or folder could not be read.
    #[error("cannot read {path}")]
    ReadRun {
        /// The file or directory.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// `train.env` names no known environment.
    #[error("train.env: unknown environment `{0}` (known: pointmass, quadrotor)")]
    UnknownEnv(String),
    /// The PMM limits of the reward's reference are invalid.
    #[error("[pmm] limits of the PMM reference")]
    Pmm(#[source] pmm::PmmError),
    /// The quadrotor task rejected its configuration.
    #[error("building the quadrotor environment")]
    Task(#[source] task::TaskError),
    /// The PPO crate rejected its configuration.
    #[error("building the point-mass environment")]
    Ppo(#[source] ppo::PpoError),
    /// The simulator rejected its configuration.
    #[error("[sim]")]
    Sim(#[source] sim::SimError),
    /// The NMPC rejected its configuration.
    #[error("[mpc]")]
    Mpc(#[source] mpc::MpcError),
    /// The evaluation settings or a controller are invalid.
    #[error("evaluation")]
    Eval(#[source] eval::EvalError),
    /// A policy file could not be used.
    #[error(transparent)]
    Bundle(task::BundleError),
    /// No policy at the path given.
    #[error("--policy {0}: no such file or directory")]
    NoPolicy(PathBuf),
    /// The config would fly a policy otherwise than it was trained.
    #[error("{path}: {what}: the policy was trained with {file}, the config gives {config}")]
    PolicyMismatch {
        /// The policy file.
        path: PathBuf,
        /// Which setting.
        what: &'static str,
        /// The policy file's value.
        file: String,
        /// The config's value.
        config: String,
    },
    /// A command-line argument is invalid.
    #[error("{flag}: {reason}")]
    Argument {
        /// The flag.
        flag: &'static str,
        /// What is wrong.
        reason: String,
    },
}
