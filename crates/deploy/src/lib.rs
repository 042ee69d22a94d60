//! `deploy`: a trained policy as files for flight software, and the runtimes that run them.
//!
//! - [`export`]: the [`Deployment`] of a [`task::PolicyBundle`] (network, normaliser, action map)
//!   and its two formats, an ONNX model ([`onnx`], a hand-written encoder) and the safetensors file
//!   of the no_std `policy` crate (`aerodash_policy`, the reader and C ABI). Both carry the
//!   bundle's spec (observation layouts and frames, vehicle, control period) in their metadata.
//!   Both take the world-frame observation (`task::obs::observe_world`) and the goal heading and
//!   turn the observation into the goal frame the network takes (`task::obs::to_goal_frame`)
//!   themselves.
//! - [`runtime`]: the same world-frame observations and goal headings through our own forward pass
//!   (`to_goal_frame` + `nn`), the `policy` crate or tract (feature `tract`), for `aerodash act` and
//!   the read-back check after `aerodash export`.
//!
//! The contract for a caller is in docs/DEPLOYMENT.md.

#![forbid(unsafe_code)]

pub mod export;
pub mod onnx;
pub mod runtime;

pub use export::{goal_frame_observations, reference_actions, sample_world_observations, Deployment, ACTION_LAYOUT};
pub use runtime::{crate_actions, tract_actions, Runtime, HAS_TRACT};
/// The ONNX runtime behind the `tract` feature, for callers that run an exported model themselves
/// (`aerodash bench policy`, the CLI tests).
#[cfg(feature = "tract")]
pub use tract_onnx;

use std::path::PathBuf;

/// Errors of exporting and running policies.
#[derive(Debug, thiserror::Error)]
pub enum DeployError {
    /// The input cannot be exported or run as given (the message names the place).
    #[error("{0}")]
    Invalid(String),
    /// A file that is neither a policy directory, an ONNX model nor a safetensors file.
    #[error("--policy {path}: neither a directory, an .onnx file nor a safetensors file")]
    NotAPolicy {
        /// The path given.
        path: PathBuf,
        /// Why it is not a safetensors file.
        #[source]
        source: nn::NnError,
    },
    /// Reading a file failed.
    #[error("cannot read {path}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The network crate failed (serialising a file).
    #[error("network")]
    Nn(#[from] nn::NnError),
    /// The `policy` crate refused a deployment file or an observation.
    #[error("the policy crate")]
    PolicyCrate(#[source] aerodash_policy::PolicyError),
}
