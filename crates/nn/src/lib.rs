//! `nn`: the small, fast f32 neural-network toolkit PPO needs, on the CPU.
//!
//! - [`Mlp`]: fully connected network, forward and backward on row-major batches, flat parameters,
//!   work buffers ([`MlpWork`]) allocated once and reused, so a training step allocates nothing.
//!   The three matrix products ([`matmul`], [`matmul_at_b`], [`matmul_a_bt`]) run on hand-written
//!   AVX-512 kernels where the CPU has AVX-512F (detected once at run time; `kernel.rs`, measured
//!   1.5–3× faster than the `gemm` crate at the MLP's shapes, table in `gemm_ops.rs`), on
//!   hand-written AVX2 + FMA kernels where it has those but not AVX-512F (`kernel_avx2.rs`, level
//!   with `gemm` on the wide products, 1.4–2.9× on the narrow output layers) and on the `gemm`
//!   crate elsewhere. `NN_KERNEL=gemm` in the environment forces the `gemm` path and
//!   `NN_KERNEL=avx2` the AVX2 kernels (for before/after benchmarks; the paths round differently,
//!   so do not switch within a run that must resume bit for bit).
//! - [`Adam`], [`clip_global_norm`], orthogonal initialisation ([`Mlp::init_orthogonal`]).
//! - [`GaussianPolicy`]: the saved policy (actor + state-independent log-std + observation
//!   normaliser [`RunningNorm`]) with safetensors save/load and deterministic actions;
//!   [`gaussian_log_prob`] / [`gaussian_entropy`] for the diagonal Gaussian head.
//! - [`io`]: safetensors reading and writing (header in sorted key order, so the same content is
//!   the same bytes) and atomic file writes (used for checkpoints too).
//!
//! The crate knows nothing about PPO's loss or about quadrotors. Thread parallelism is left to the
//! caller (the `ppo` crate splits batches into fixed row chunks), so every function here is
//! single-threaded and deterministic.

use serde::{Deserialize, Serialize};

pub mod adam;
mod gemm_ops;
pub mod io;
mod kernel;
#[cfg(target_arch = "x86_64")]
mod kernel_avx2;
pub mod mlp;
pub mod normalizer;
pub mod policy;

pub use adam::{clip_global_norm, global_norm, Adam};
pub use gemm_ops::{matmul, matmul_a_bt, matmul_at_b};
pub use mlp::{param_count, Mlp, MlpWork};
pub use normalizer::RunningNorm;
pub use policy::{gaussian_entropy, gaussian_log_prob, GaussianPolicy, PolicyHeader, HALF_LN_2PI};

/// Errors of the `nn` crate.
#[derive(Debug, thiserror::Error)]
pub enum NnError {
    /// A configuration field is invalid (the message names it).
    #[error("invalid nn config: {0}")]
    Config(String),
    /// Layer or tensor shapes are inconsistent.
    #[error("shape error: {0}")]
    Shape(String),
    /// A file is not a valid safetensors/policy file.
    #[error("format error: {0}")]
    Format(String),
    /// Reading or writing a file failed.
    #[error("{path}")]
    Io {
        /// The file.
        path: std::path::PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
}

/// Hidden-layer nonlinearity.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Activation {
    /// max(0, x) — the paper's choice.
    Relu,
    /// tanh(x).
    Tanh,
}

/// Settings of the `nn` crate: the `[nn]` table of the config tree.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NnConfig {
    /// Hidden layer widths of the actor (neurons per layer; paper: [256, 256]).
    pub actor_hidden: Vec<usize>,
    /// Hidden layer widths of the critic (neurons per layer; paper: [256, 256]).
    pub critic_hidden: Vec<usize>,
    /// Hidden-layer activation: "relu" (paper) or "tanh".
    pub activation: Activation,
    /// Normalised observations are clipped to ±this many standard deviations (dimensionless).
    pub obs_clip: f32,
    /// Per-observation compression scale `s` before the normaliser (observation units; 0 = none):
    /// `x → s·asinh(x/s)`. Empty (the default, the paper): no compression. When set, one value
    /// per observation dimension. Saved in the policy file, applied by every consumer of it.
    pub obs_asinh_scale: Vec<f32>,
}

impl Default for NnConfig {
    fn default() -> Self {
        Self {
            actor_hidden: vec![256, 256],
            critic_hidden: vec![256, 256],
            activation: Activation::Relu,
            obs_clip: 10.0,
            obs_asinh_scale: Vec::new(),
        }
    }
}

impl NnConfig {
    /// Checks every field; the error names the offending one.
    pub fn validate(&self) -> Result<(), NnError> {
        for (name, h) in [("nn.actor_hidden", &self.actor_hidden), ("nn.critic_hidden", &self.critic_hidden)] {
            if h.is_empty() || h.iter().any(|&w| w == 0 || w > 16384) {
                return Err(NnError::Config(format!("{name} must list 1+ widths in 1..=16384, got {h:?}")));
            }
        }
        if !(self.obs_clip.is_finite() && self.obs_clip > 0.0) {
            return Err(NnError::Config(format!("nn.obs_clip must be finite and > 0, got {}", self.obs_clip)));
        }
        if let Some((j, s)) = self.obs_asinh_scale.iter().enumerate().find(|(_, s)| !(s.is_finite() && **s >= 0.0)) {
            return Err(NnError::Config(format!("nn.obs_asinh_scale[{j}] must be finite and >= 0, got {s}")));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_validation_names_the_field() {
        assert!(NnConfig::default().validate().is_ok());
        let c = NnConfig { critic_hidden: vec![], ..Default::default() };
        assert!(c.validate().unwrap_err().to_string().contains("nn.critic_hidden"));
        let c = NnConfig { obs_clip: 0.0, ..Default::default() };
        assert!(c.validate().unwrap_err().to_string().contains("nn.obs_clip"));
    }
}
