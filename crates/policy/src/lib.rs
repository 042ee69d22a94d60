//! `aerodash_policy` (package `policy`): evaluates an exported Aerodash policy on a flight computer.
//!
//! `#![no_std]` with `alloc` and no dependencies. It loads the deployment file that
//! `aerodash export --format safetensors` writes (from bytes: no file system needed) and maps one
//! world-frame observation and the goal heading to the 4-value command in physical units.
//!
//! # What the caller passes
//! - `obs_world[27]`, the world-frame observation (`task::obs::observe_world`, docs/DEPLOYMENT.md),
//!   built from the state estimate in the ENU world frame (z up): velocity (0..3, m/s), the
//!   rotation matrix body→world row-major (3..12), the position relative to the goal `p − p_goal`
//!   (12..15, m), body rates (15..18, rad/s, body frame), the heading from the attitude matrix
//!   `atan2(R10 − R01, R00 + R11)` (18, rad), the previous call's `action_normalised` (19..23),
//!   the next waypoint relative to the current goal `p_next − p_goal` (23..26, m; 0 when the goal
//!   is the last) and `has_next` (26: 1 when a next waypoint exists, else 0);
//! - `goal_yaw_rad`, the goal heading ψ_g [rad] (finite, |ψ_g| ≤ [`GOAL_YAW_MAX_RAD`]).
//!
//! The network never sees world-frame values: [`Policy::act`] first turns the observation into the
//! goal frame, the world turned about z by ψ_g, which is what the policy was trained on.
//!
//! # The computation, in f32
//! 0. goal frame ([`to_goal_frame`]): with `c = cos ψ_g`, `s = sin ψ_g` (computed in f64 by this
//!    crate's own `sin`/`cos`, within an f64 ulp of std's, and rounded to f32), each pair `(x, y)`
//!    of [`GOAL_TURN_PAIRS`] (velocity, attitude columns, position error, next waypoint) becomes
//!    `(c·x + s·y, c·y − s·x)` and index 18 becomes
//!    `d − 2π·round_half_even(d/2π)`, `d = obs_world[18] − ψ_g`; at ψ_g = 0 the observation is
//!    used unchanged;
//! 1. normalise: `x = clamp((c(obs) − mean) · inv_std, ±obs_clip)` (the training normaliser's
//!    frozen statistics, as `nn::normalizer::normalise_with` computes them), where `c` is the
//!    optional compression `c_j(o) = s_j·asinh(o/s_j)` of the dimensions with `s_j > 0` (identity
//!    elsewhere, and everywhere when the file has no `obs_asinh_scale`);
//! 2. MLP: `h = act(x·W + b)` per hidden layer (ReLU, or tanh), linear output layer;
//! 3. sanitise: non-finite outputs become 0, the rest are clamped to [−1, 1] (as
//!    `task::action::sanitize` does) — this is the `action_normalised` the next observation's
//!    `prev_action` block must carry;
//! 4. action map: `phys = clamp(max(a,0)·scale_pos + min(a,0)·scale_neg + offset, min, max)`,
//!    which covers the thrust map of `task::action`, `T = clamp(g + a0 (T_max − g), T_min, T_max)`
//!    (`scale_pos = scale_neg`; the two scales let a map with another slope below hover be
//!    expressed too), for the collective mass-normalised thrust (m/s²), and `ω_i = a_i·rate_max_i`
//!    for the body rates (rad/s).
//!
//! # File layout (safetensors, all tensors little-endian F32)
//! | tensor | shape | meaning |
//! | --- | --- | --- |
//! | `obs_mean`, `obs_inv_std` | `[obs_dim]` | normaliser mean and 1/σ (σ = √(var + 1e-8)) |
//! | `obs_clip` | `[1]` | clip of normalised observations (standard deviations) |
//! | `obs_asinh_scale` (optional) | `[obs_dim]` | compression scale per observation (0: none) |
//! | `layer.{l}.weight` | `[in, out]` | layer `l` weights, row-major (inputs × outputs), `l = 0, 1, …` |
//! | `layer.{l}.bias` | `[out]` | layer `l` bias |
//! | `action_scale_pos`, `action_scale_neg`, `action_offset` | `[act_dim]` | the action map above |
//! | `action_min`, `action_max` | `[act_dim]` | its clamp (physical units) |
//!
//! The first layer takes [`OBS_DIM`] = 27 inputs. Metadata (`__metadata__`, strings):
//! `aerodash.format` = [`FORMAT`] (a file of another format is refused naming both:
//! `aerodash-policy-deploy/1` took the goal-frame observation, `aerodash-policy-deploy/2` the
//! 23-value world-frame observation without the next waypoint), `aerodash.activation` =
//! `relu` | `tanh`; the exporter adds the inputs (`aerodash.inputs`), the world-frame layout of
//! `obs_world` (`aerodash.obs_layout`), the goal-frame layout the network takes
//! (`aerodash.network_obs_layout`), the turn (`aerodash.goal_frame_turn`), units and vehicle (see
//! docs/DEPLOYMENT.md), readable through [`Policy::metadata`].
//!
//! # Speed
//! The dense layers are hand-written: weights are stored inputs × outputs, so for a tile of
//! [`TILE`] outputs the inner loop runs over contiguous weights with the accumulators in registers
//! (AVX + FMA intrinsics on x86-64 builds with those features, a loop LLVM vectorises elsewhere;
//! `aerodash bench policy` measures it against the `nn` forward pass and tract).
//!
//! # C ABI
//! [`ffi`] exports `aerodash_policy_new / _act / _free / _last_error`, declared in
//! `include/aerodash_policy.h` (ABI version [`ffi::ABI_VERSION`]:
//! `aerodash_policy_act(policy, obs_world, goal_yaw_rad, action, action_normalised)`). The `std`
//! feature (default) only links `std` for the panic handler and allocator that the
//! `cdylib`/`staticlib` need on a hosted target; the library code uses `core` + `alloc` alone
//! (checked by `tests/no_std.rs`, which builds it without `std`).

#![no_std]
#![deny(missing_docs)]

extern crate alloc;
#[cfg(any(test, feature = "std"))]
extern crate std;

pub mod ffi;
pub mod frame;
mod json;
mod math;

pub use frame::{goal_turn, to_goal_frame, wrap_pi_f32, GOAL_TURN_PAIRS, GOAL_YAW_MAX_RAD, HEADING_INDEX};

use alloc::format;
use alloc::string::{String, ToString};
use alloc::vec;
use alloc::vec::Vec;
use core::fmt;
use json::Json;

/// Value of the `aerodash.format` metadata entry of a deployment file this crate reads: version 3
/// takes the 27-value world-frame observation (with the next waypoint) and the goal heading.
/// Version 1 (the goal-frame observation) and version 2 (the 23-value world-frame observation)
/// are refused.
pub const FORMAT: &str = "aerodash-policy-deploy/3";
/// Metadata key of the format entry.
pub const FORMAT_KEY: &str = "aerodash.format";
/// Metadata key of the hidden-layer activation (`relu` or `tanh`).
pub const ACTIVATION_KEY: &str = "aerodash.activation";
/// Observation length of the Aerodash task (the C ABI's `obs_world[27]`, the first layer's inputs).
pub const OBS_DIM: usize = 27;
/// Action length of the Aerodash task (the C ABI's `action[4]`).
pub const ACT_DIM: usize = 4;
/// Outputs computed together in the dense kernel: 64 f32 = 8 AVX2 (or 4 AVX-512) registers of
/// accumulators, enough independent add chains to hide the add latency.
pub const TILE: usize = 64;

/// Hidden-layer nonlinearity.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Activation {
    /// max(0, x).
    Relu,
    /// tanh(x).
    Tanh,
}

/// Why a deployment file was refused or a call failed. Every variant names what is wrong.
#[derive(Debug, Clone, PartialEq)]
pub enum PolicyError {
    /// The bytes are not a readable safetensors file.
    Format(String),
    /// A required tensor is absent.
    MissingTensor(String),
    /// A tensor has the wrong dtype, shape or values.
    Tensor {
        /// The tensor's name.
        name: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A metadata entry is missing or has an unsupported value.
    Metadata {
        /// The metadata key.
        key: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// The goal heading passed to [`Policy::act`] is not finite or exceeds
    /// [`GOAL_YAW_MAX_RAD`] in magnitude.
    GoalHeading(f32),
    /// A buffer passed to [`Policy::act`] has the wrong length.
    Length {
        /// Which argument.
        what: &'static str,
        /// The length needed.
        expected: usize,
        /// The length given.
        got: usize,
    },
}

impl fmt::Display for PolicyError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PolicyError::Format(r) => write!(f, "not a policy deployment file: {r}"),
            PolicyError::MissingTensor(n) => write!(f, "tensor `{n}` is missing"),
            PolicyError::Tensor { name, reason } => write!(f, "tensor `{name}`: {reason}"),
            PolicyError::Metadata { key, reason } => write!(f, "metadata `{key}`: {reason}"),
            PolicyError::GoalHeading(v) => {
                write!(f, "goal_yaw_rad = {v}: expected a finite angle in rad within ±{GOAL_YAW_MAX_RAD:e}")
            }
            PolicyError::Length { what, expected, got } => write!(f, "{what} has {got} values, expected {expected}"),
        }
    }
}

impl core::error::Error for PolicyError {}

/// One dense layer, weights `fan_in × fan_out` row-major.
#[derive(Debug, Clone, PartialEq)]
struct Layer {
    fan_in: usize,
    fan_out: usize,
    weight: Vec<f32>,
    bias: Vec<f32>,
}

/// A loaded policy with its work buffers (so [`Policy::act`] allocates nothing).
#[derive(Debug, Clone, PartialEq)]
pub struct Policy {
    /// Empty: no compression.
    obs_asinh_scale: Vec<f32>,
    obs_mean: Vec<f32>,
    obs_inv_std: Vec<f32>,
    obs_clip: f32,
    layers: Vec<Layer>,
    activation: Activation,
    scale_pos: Vec<f32>,
    scale_neg: Vec<f32>,
    offset: Vec<f32>,
    action_min: Vec<f32>,
    action_max: Vec<f32>,
    metadata: Vec<(String, String)>,
    buf_a: Vec<f32>,
    buf_b: Vec<f32>,
}

/// A tensor's shape and its values (row-major).
type Tensor = (Vec<usize>, Vec<f32>);

/// A safetensors file: its parsed header and data section.
struct TensorFile<'a> {
    header: Json,
    data: &'a [u8],
}

/// Largest header accepted (the reference implementation's limit), bytes.
const MAX_HEADER_BYTES: u64 = 100_000_000;

impl<'a> TensorFile<'a> {
    fn parse(bytes: &'a [u8]) -> Result<Self, PolicyError> {
        let len_bytes: [u8; 8] = bytes
            .get(..8)
            .and_then(|b| b.try_into().ok())
            .ok_or_else(|| PolicyError::Format(format!("{} bytes, too short for a safetensors header", bytes.len())))?;
        let n = u64::from_le_bytes(len_bytes);
        if n > MAX_HEADER_BYTES || n > (bytes.len() - 8) as u64 {
            return Err(PolicyError::Format(format!(
                "header length {n} exceeds the file ({} bytes after the length field)",
                bytes.len() - 8
            )));
        }
        let n = n as usize;
        let header = json::parse(&bytes[8..8 + n])
            .map_err(|e| PolicyError::Format(format!("header JSON at byte {}: {}", e.offset, e.reason)))?;
        if !matches!(header, Json::Obj(_)) {
            return Err(PolicyError::Format("header is not a JSON object".into()));
        }
        Ok(Self { header, data: &bytes[8 + n..] })
    }

    fn metadata(&self) -> Result<Vec<(String, String)>, PolicyError> {
        match self.header.get("__metadata__") {
            None => Ok(Vec::new()),
            Some(Json::Obj(m)) => m
                .iter()
                .map(|(k, v)| match v {
                    Json::Str(s) => Ok((k.clone(), s.clone())),
                    _ => Err(PolicyError::Format(format!("metadata entry `{k}` is not a string"))),
                })
                .collect(),
            Some(_) => Err(PolicyError::Format("`__metadata__` is not an object".into())),
        }
    }

    /// Shape and values of the F32 tensor `name`, `None` if absent.
    fn f32(&self, name: &str) -> Result<Option<Tensor>, PolicyError> {
        let Some(entry) = self.header.get(name) else { return Ok(None) };
        let bad = |reason: String| PolicyError::Tensor { name: name.to_string(), reason };
        let dtype = entry.get("dtype").and_then(Json::as_str).ok_or_else(|| bad("no `dtype`".into()))?;
        if dtype != "F32" {
            return Err(bad(format!("dtype {dtype}, expected F32")));
        }
        let shape = entry
            .get("shape")
            .and_then(Json::as_array)
            .ok_or_else(|| bad("no `shape` array".into()))?
            .iter()
            .map(|d| d.as_u64().and_then(|d| usize::try_from(d).ok()))
            .collect::<Option<Vec<usize>>>()
            .ok_or_else(|| bad("`shape` must hold non-negative integers".into()))?;
        let offsets = entry
            .get("data_offsets")
            .and_then(Json::as_array)
            .filter(|o| o.len() == 2)
            .and_then(|o| Some((usize::try_from(o[0].as_u64()?).ok()?, usize::try_from(o[1].as_u64()?).ok()?)))
            .ok_or_else(|| bad("`data_offsets` must be two non-negative integers".into()))?;
        let count = shape
            .iter()
            .try_fold(1usize, |acc, &d| acc.checked_mul(d))
            .ok_or_else(|| bad("element count overflows".into()))?;
        let (begin, end) = offsets;
        if begin > end || end > self.data.len() {
            return Err(bad(format!(
                "data_offsets [{begin}, {end}] outside the {}-byte data section",
                self.data.len()
            )));
        }
        if count.checked_mul(4) != Some(end - begin) {
            return Err(bad(format!("{} data bytes for shape {shape:?} ({count} f32 values)", end - begin)));
        }
        let values: Vec<f32> =
            self.data[begin..end].chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
        if let Some(i) = values.iter().position(|v| !v.is_finite()) {
            return Err(bad(format!("value {i} is not finite ({})", values[i])));
        }
        Ok(Some((shape, values)))
    }

    fn required(&self, name: &str) -> Result<Tensor, PolicyError> {
        self.f32(name)?.ok_or_else(|| PolicyError::MissingTensor(name.to_string()))
    }

    /// A required 1-D tensor of length `len`.
    fn vector(&self, name: &str, len: usize) -> Result<Vec<f32>, PolicyError> {
        let (shape, v) = self.required(name)?;
        if shape != [len] {
            return Err(PolicyError::Tensor {
                name: name.to_string(),
                reason: format!("shape {shape:?}, expected [{len}]"),
            });
        }
        Ok(v)
    }
}

impl Policy {
    /// Loads a deployment file from its bytes, checking format, shapes and values.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, PolicyError> {
        let file = TensorFile::parse(bytes)?;
        let metadata = file.metadata()?;
        let meta = |key: &str| metadata.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str());
        match meta(FORMAT_KEY) {
            Some(FORMAT) => {}
            Some(other) => {
                let why = match other {
                    "aerodash-policy-deploy/1" => {
                        "; its input was the goal-frame observation, this crate takes the world-frame observation \
                         and the goal heading: export the policy again with `aerodash export --format safetensors`"
                    }
                    "aerodash-policy-deploy/2" => {
                        "; its input was the 23-value world-frame observation, this crate takes 27 values (the \
                         next waypoint relative to the goal and has_next after the previous action): export the \
                         policy again with `aerodash export --format safetensors`"
                    }
                    _ => "",
                };
                return Err(PolicyError::Metadata {
                    key: FORMAT_KEY,
                    reason: format!("`{other}` is not supported (expected `{FORMAT}`){why}"),
                });
            }
            None => {
                return Err(PolicyError::Metadata {
                    key: FORMAT_KEY,
                    reason: "missing: not an exported deployment file (use `aerodash export --format safetensors`)"
                        .into(),
                })
            }
        }
        let activation = match meta(ACTIVATION_KEY) {
            Some("relu") => Activation::Relu,
            Some("tanh") => Activation::Tanh,
            Some(other) => {
                return Err(PolicyError::Metadata {
                    key: ACTIVATION_KEY,
                    reason: format!("`{other}` (expected relu or tanh)"),
                })
            }
            None => return Err(PolicyError::Metadata { key: ACTIVATION_KEY, reason: "missing".into() }),
        };

        let mut layers = Vec::new();
        loop {
            let l = layers.len();
            let wname = format!("layer.{l}.weight");
            let Some((ws, weight)) = file.f32(&wname)? else { break };
            let bname = format!("layer.{l}.bias");
            let (bs, bias) = file.required(&bname)?;
            if ws.len() != 2 || ws[0] == 0 || ws[1] == 0 {
                return Err(PolicyError::Tensor {
                    name: wname,
                    reason: format!("shape {ws:?}, expected [inputs, outputs] > 0"),
                });
            }
            if bs != [ws[1]] {
                return Err(PolicyError::Tensor { name: bname, reason: format!("shape {bs:?}, expected [{}]", ws[1]) });
            }
            if let Some(prev) = layers.last().map(|p: &Layer| p.fan_out) {
                if ws[0] != prev {
                    return Err(PolicyError::Tensor {
                        name: wname,
                        reason: format!("{} inputs, but the previous layer has {prev} outputs", ws[0]),
                    });
                }
            }
            layers.push(Layer { fan_in: ws[0], fan_out: ws[1], weight, bias });
        }
        let (Some(first), Some(last)) = (layers.first(), layers.last()) else {
            return Err(PolicyError::MissingTensor("layer.0.weight".into()));
        };
        let (obs_dim, act_dim) = (first.fan_in, last.fan_out);
        if obs_dim != OBS_DIM {
            return Err(PolicyError::Tensor {
                name: "layer.0.weight".into(),
                reason: format!("{obs_dim} inputs, expected the {OBS_DIM} values of the observation"),
            });
        }
        let obs_mean = file.vector("obs_mean", obs_dim)?;
        let obs_inv_std = file.vector("obs_inv_std", obs_dim)?;
        if let Some(i) = obs_inv_std.iter().position(|&v| v <= 0.0) {
            return Err(PolicyError::Tensor {
                name: "obs_inv_std".into(),
                reason: format!("value {i} is not positive"),
            });
        }
        let obs_asinh_scale = if file.header.get("obs_asinh_scale").is_some() {
            file.vector("obs_asinh_scale", obs_dim)?
        } else {
            Vec::new()
        };
        if let Some(i) = obs_asinh_scale.iter().position(|&v| !(v >= 0.0 && v.is_finite())) {
            return Err(PolicyError::Tensor {
                name: "obs_asinh_scale".into(),
                reason: format!("value {i} is not finite and >= 0"),
            });
        }
        let obs_clip = file.vector("obs_clip", 1)?[0];
        if obs_clip <= 0.0 {
            return Err(PolicyError::Tensor { name: "obs_clip".into(), reason: format!("{obs_clip} is not positive") });
        }
        let scale_pos = file.vector("action_scale_pos", act_dim)?;
        let scale_neg = file.vector("action_scale_neg", act_dim)?;
        let offset = file.vector("action_offset", act_dim)?;
        let action_min = file.vector("action_min", act_dim)?;
        let action_max = file.vector("action_max", act_dim)?;
        if let Some(j) = (0..act_dim).find(|&j| action_min[j] > action_max[j]) {
            return Err(PolicyError::Tensor {
                name: "action_min".into(),
                reason: format!("value {j} ({}) exceeds action_max ({})", action_min[j], action_max[j]),
            });
        }
        let width = layers.iter().map(|l| l.fan_out).max().unwrap_or(0);
        Ok(Self {
            obs_asinh_scale,
            obs_mean,
            obs_inv_std,
            obs_clip,
            layers,
            activation,
            scale_pos,
            scale_neg,
            offset,
            action_min,
            action_max,
            metadata,
            buf_a: vec![0.0; width.max(obs_dim)],
            buf_b: vec![0.0; width.max(obs_dim)],
        })
    }

    /// Observation length.
    pub fn obs_dim(&self) -> usize {
        self.obs_mean.len()
    }
    /// Action length.
    pub fn act_dim(&self) -> usize {
        self.offset.len()
    }
    /// Layer sizes `[obs_dim, hidden…, act_dim]`.
    pub fn sizes(&self) -> Vec<usize> {
        let mut s = vec![self.obs_dim()];
        s.extend(self.layers.iter().map(|l| l.fan_out));
        s
    }
    /// Hidden-layer activation.
    pub fn activation(&self) -> Activation {
        self.activation
    }
    /// A metadata entry of the file (e.g. `aerodash.obs_layout`).
    pub fn metadata(&self, key: &str) -> Option<&str> {
        self.metadata.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str())
    }

    /// The command for one world-frame observation `obs_world` (27 values, see the crate docs) and
    /// the goal heading `goal_yaw_rad` [rad]: `action` = (collective mass-normalised thrust m/s²,
    /// body rates x, y, z rad/s).
    pub fn act(&mut self, obs_world: &[f32], goal_yaw_rad: f32, action: &mut [f32]) -> Result<(), PolicyError> {
        let mut normalised = [0.0f32; 16];
        let n = self.act_dim();
        if n <= normalised.len() {
            self.act_full(obs_world, goal_yaw_rad, action, &mut normalised[..n])
        } else {
            let mut v = vec![0.0; n];
            self.act_full(obs_world, goal_yaw_rad, action, &mut v)
        }
    }

    /// As [`Policy::act`], also writing the sanitised network action in [−1, 1] (what the next
    /// observation's `prev_action` block holds) into `action_normalised`.
    pub fn act_full(
        &mut self,
        obs_world: &[f32],
        goal_yaw_rad: f32,
        action: &mut [f32],
        action_normalised: &mut [f32],
    ) -> Result<(), PolicyError> {
        let (d, a) = (self.obs_dim(), self.act_dim());
        if obs_world.len() != d {
            return Err(PolicyError::Length { what: "observation", expected: d, got: obs_world.len() });
        }
        if !(goal_yaw_rad.abs() <= GOAL_YAW_MAX_RAD) {
            return Err(PolicyError::GoalHeading(goal_yaw_rad));
        }
        if action.len() != a {
            return Err(PolicyError::Length { what: "action", expected: a, got: action.len() });
        }
        if action_normalised.len() != a {
            return Err(PolicyError::Length { what: "action_normalised", expected: a, got: action_normalised.len() });
        }
        // Step 0: the goal frame (d = OBS_DIM, checked at load).
        let mut obs = [0.0f32; OBS_DIM];
        to_goal_frame(obs_world, goal_yaw_rad, &mut obs);
        let clip = self.obs_clip;
        let scale = &self.obs_asinh_scale;
        for (j, (((x, &o), &m), &s)) in
            self.buf_a.iter_mut().zip(&obs).zip(&self.obs_mean).zip(&self.obs_inv_std).enumerate()
        {
            let c = scale.get(j).copied().unwrap_or(0.0);
            let o = if c > 0.0 { c * math::asinh_f32(o / c) } else { o };
            *x = ((o - m) * s).clamp(-clip, clip);
        }
        let n = self.layers.len();
        let (mut cur, mut nxt) = (&mut self.buf_a, &mut self.buf_b);
        for (l, layer) in self.layers.iter().enumerate() {
            let hidden = if l + 1 < n { Some(self.activation) } else { None };
            dense(layer, &cur[..layer.fan_in], &mut nxt[..layer.fan_out], hidden);
            core::mem::swap(&mut cur, &mut nxt);
        }
        for j in 0..a {
            let y = cur[j];
            let s = if y.is_finite() { y.clamp(-1.0, 1.0) } else { 0.0 };
            action_normalised[j] = s;
            let mapped = (s.max(0.0) * self.scale_pos[j] + s.min(0.0) * self.scale_neg[j]) + self.offset[j];
            action[j] = mapped.clamp(self.action_min[j], self.action_max[j]);
        }
        Ok(())
    }
}

/// `y = act(x·W + b)` for one input row, W stored `fan_in × fan_out` row-major.
///
/// Hand-written because it is measurably faster than the general `gemm` path for a single row
/// (docs/DEPLOYMENT.md has the figures): full tiles of [`TILE`] outputs keep their accumulators in
/// registers across the whole input loop and read each weight row's tile contiguously; leftover
/// outputs (the 4-wide output layer) use a scalar loop. The order of operations is that of the `nn`
/// forward pass (`x·W` accumulated over the inputs in order from zero, then `+ b`), and with FMA
/// (x86-64 built with `fma`, e.g. `-C target-cpu=native` on this project's machines) each term is
/// one fused multiply-add as in the `gemm` kernels: on the default-wip policy that brought the
/// difference to `nn` in the body-rate outputs from 4.3e-6 to 2.4e-7 rad/s (about one f32 ulp of
/// the network output; docs/DEPLOYMENT.md). Without FMA the separate multiply and add round twice.
fn dense(layer: &Layer, x: &[f32], y: &mut [f32], activation: Option<Activation>) {
    let fo = layer.fan_out;
    let w = &layer.weight;
    let mut j0 = 0;
    while j0 + TILE <= fo {
        let mut acc = [0.0f32; TILE];
        kernel::tile(&mut acc, x, w, fo, j0);
        for (a, &b) in acc.iter_mut().zip(&layer.bias[j0..j0 + TILE]) {
            *a += b;
        }
        finish(&mut acc, activation);
        y[j0..j0 + TILE].copy_from_slice(&acc);
        j0 += TILE;
    }
    if j0 < fo {
        let rest = &mut y[j0..fo];
        rest.fill(0.0);
        for (&xi, row) in x.iter().zip(w.chunks_exact(fo)) {
            for (yv, &wv) in rest.iter_mut().zip(&row[j0..fo]) {
                *yv = kernel::mul_add(xi, wv, *yv);
            }
        }
        for (v, &b) in rest.iter_mut().zip(&layer.bias[j0..fo]) {
            *v += b;
        }
        finish(rest, activation);
    }
}

/// The inner loops: `acc[t] = Σ_i x[i]·w[i·fo + j0 + t]` in input order.
mod kernel {
    use super::TILE;

    /// FMA path: 8 AVX registers of 8 accumulators, one fused multiply-add per weight.
    #[cfg(all(target_arch = "x86_64", target_feature = "avx", target_feature = "fma"))]
    pub fn tile(acc: &mut [f32; TILE], x: &[f32], w: &[f32], fo: usize, j0: usize) {
        use core::arch::x86_64::*;
        const LANES: usize = 8;
        // SAFETY: the avx and fma target features are enabled at compile time (this cfg), and every
        // load/store is within a slice whose length was checked (TILE = 8 · LANES values).
        unsafe {
            let mut a = [_mm256_setzero_ps(); TILE / LANES];
            for (&xi, row) in x.iter().zip(w.chunks_exact(fo)) {
                let tile = &row[j0..j0 + TILE];
                let xv = _mm256_set1_ps(xi);
                for (k, ak) in a.iter_mut().enumerate() {
                    *ak = _mm256_fmadd_ps(xv, _mm256_loadu_ps(tile.as_ptr().add(k * LANES)), *ak);
                }
            }
            for (k, ak) in a.iter().enumerate() {
                _mm256_storeu_ps(acc.as_mut_ptr().add(k * LANES), *ak);
            }
        }
    }

    /// Portable path: LLVM vectorises the fixed-length inner loop (multiply, then add).
    #[cfg(not(all(target_arch = "x86_64", target_feature = "avx", target_feature = "fma")))]
    pub fn tile(acc: &mut [f32; TILE], x: &[f32], w: &[f32], fo: usize, j0: usize) {
        for (&xi, row) in x.iter().zip(w.chunks_exact(fo)) {
            let tile = &row[j0..j0 + TILE];
            for t in 0..TILE {
                acc[t] += xi * tile[t];
            }
        }
    }

    /// `a·b + c`, fused (one rounding) where the target has FMA.
    #[inline(always)]
    pub fn mul_add(a: f32, b: f32, c: f32) -> f32 {
        #[cfg(all(target_arch = "x86_64", target_feature = "fma"))]
        {
            use core::arch::x86_64::*;
            // SAFETY: the fma target feature is enabled at compile time (this cfg).
            unsafe { _mm_cvtss_f32(_mm_fmadd_ss(_mm_set_ss(a), _mm_set_ss(b), _mm_set_ss(c))) }
        }
        #[cfg(not(all(target_arch = "x86_64", target_feature = "fma")))]
        {
            a * b + c
        }
    }

    /// Whether this build uses fused multiply-adds.
    pub const FUSED: bool = cfg!(all(target_arch = "x86_64", target_feature = "avx", target_feature = "fma"));
}

/// Whether this build of the kernel uses fused multiply-adds (x86-64 with `avx` + `fma` enabled).
pub const FUSED_MULTIPLY_ADD: bool = kernel::FUSED;

fn finish(v: &mut [f32], activation: Option<Activation>) {
    match activation {
        Some(Activation::Relu) => v.iter_mut().for_each(|x| *x = x.max(0.0)),
        Some(Activation::Tanh) => v.iter_mut().for_each(|x| *x = math::tanh_f32(*x)),
        None => {}
    }
}

#[cfg(test)]
mod tests;
