//! The checkpoint file (`checkpoint.safetensors`): everything needed to continue a run bit for bit,
//! read and written only through [`Checkpoint`].
//!
//! Format version 2 (written): the metadata entry `aerodash_checkpoint` holds the JSON
//! `{"version": 2}`; the other metadata entries are `ppo_config` and `nn_config` (JSON),
//! `config_toml` (the resolved configuration text), `rng` (the generator, JSON) and
//! `env_metric_names` (JSON list). Tensors: `actor`, `critic`, `log_std`, `adam_{actor,critic,log_std}.{m,v}`
//! and `obs` (flat f32), `obs_norm.mean`, `obs_norm.var` (f64), `obs_norm.asinh_scale` (f32, absent
//! when there is none), `scalars` = [normaliser count, wall time (s)] (f64), `counters` = [iteration, env
//! steps, Adam steps of actor, critic and log-std, leg start (env steps)] (u64), `ep_return` (f64),
//! `ep_length` (u64), `env_state` (u8, the environment's own serialisation).
//!
//! Version 1 (read): no `aerodash_checkpoint` entry, no `obs_norm.asinh_scale` (it is the stored
//! `nn_config`'s), `counters` without the leg start (the leg starts at step 0).

use crate::{PpoConfig, PpoError};
use nn::io::{TensorReader, TensorWriter};
use nn::NnConfig;
use rand_pcg::Pcg64Mcg;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The checkpoint format version this build writes.
pub const CHECKPOINT_VERSION: u32 = 2;
/// The metadata key of the format header.
pub const CHECKPOINT_HEADER_KEY: &str = "aerodash_checkpoint";

/// The JSON stored under [`CHECKPOINT_HEADER_KEY`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CheckpointHeader {
    /// Format version ([`CHECKPOINT_VERSION`] when written by this build).
    pub version: u32,
}

/// Adam state of one parameter vector, as stored.
#[derive(Debug, Clone, PartialEq)]
pub struct AdamMoments {
    /// First moments.
    pub m: Vec<f32>,
    /// Second moments.
    pub v: Vec<f32>,
    /// Steps taken (count).
    pub t: u64,
}

/// The contents of a checkpoint file.
#[derive(Debug, Clone, PartialEq)]
pub struct Checkpoint {
    /// Format version of the file it was read from ([`CHECKPOINT_VERSION`] for a new one).
    pub version: u32,
    /// Iterations completed (count).
    pub iteration: u64,
    /// Environment steps taken.
    pub env_steps: u64,
    /// Environment step at which the current learning-rate leg started.
    pub leg_start_env_steps: u64,
    /// Training time summed over the iterations (s).
    pub wall_time_s: f64,
    /// The `[ppo]` settings in force.
    pub ppo_config: PpoConfig,
    /// The `[nn]` settings the networks were built with.
    pub nn_config: NnConfig,
    /// The resolved configuration text of the run.
    pub config_toml: String,
    /// The algorithm's random generator.
    pub rng: Pcg64Mcg,
    /// The environment's metric names (empty before the first iteration).
    pub env_metric_names: Vec<String>,
    /// Actor parameters (flat, `nn::Mlp` layout).
    pub actor: Vec<f32>,
    /// Critic parameters (flat, `nn::Mlp` layout).
    pub critic: Vec<f32>,
    /// Log standard deviation per action dimension (ln of action units).
    pub log_std: Vec<f32>,
    /// Adam state of the actor.
    pub adam_actor: AdamMoments,
    /// Adam state of the critic.
    pub adam_critic: AdamMoments,
    /// Adam state of the log-std.
    pub adam_log_std: AdamMoments,
    /// Observation normaliser: running mean per observation component.
    pub obs_norm_mean: Vec<f64>,
    /// Observation normaliser: running variance per component.
    pub obs_norm_var: Vec<f64>,
    /// Observation normaliser: samples seen (count).
    pub obs_norm_count: f64,
    /// Observation normaliser: asinh compression scale per component (empty = none).
    pub obs_asinh_scale: Vec<f32>,
    /// The environments' current raw observations.
    pub obs: Vec<f32>,
    /// Return accumulated in each env's running episode.
    pub ep_return: Vec<f64>,
    /// Steps taken in each env's running episode.
    pub ep_length: Vec<u64>,
    /// The environment's own state bytes (`VecEnv::save_state`).
    pub env_state: Vec<u8>,
}

fn bad(path: &Path, what: impl std::fmt::Display) -> PpoError {
    PpoError::Checkpoint(format!("{}: {what}", path.display()))
}

fn parse_json<T: serde::de::DeserializeOwned>(path: &Path, key: &str, text: &str) -> Result<T, PpoError> {
    serde_json::from_str(text).map_err(|e| bad(path, format!("{key}: {e}")))
}

fn nn_at(path: &Path) -> impl Fn(nn::NnError) -> PpoError + '_ {
    move |source| PpoError::CheckpointFile { path: PathBuf::from(path), source }
}

impl Checkpoint {
    /// Writes the file (version [`CHECKPOINT_VERSION`]) atomically.
    pub fn save(&self, path: &Path) -> Result<(), PpoError> {
        let mut w = TensorWriter::new();
        let flat = |w: &mut TensorWriter, name: &str, v: &[f32]| w.f32(name, &[v.len()], v);
        flat(&mut w, "actor", &self.actor);
        flat(&mut w, "critic", &self.critic);
        flat(&mut w, "log_std", &self.log_std);
        for (name, a) in [("actor", &self.adam_actor), ("critic", &self.adam_critic), ("log_std", &self.adam_log_std)] {
            flat(&mut w, &format!("adam_{name}.m"), &a.m);
            flat(&mut w, &format!("adam_{name}.v"), &a.v);
        }
        flat(&mut w, "obs", &self.obs);
        if !self.obs_asinh_scale.is_empty() {
            flat(&mut w, "obs_norm.asinh_scale", &self.obs_asinh_scale);
        }
        w.f64("obs_norm.mean", &self.obs_norm_mean);
        w.f64("obs_norm.var", &self.obs_norm_var);
        w.f64("scalars", &[self.obs_norm_count, self.wall_time_s]);
        w.u64(
            "counters",
            &[
                self.iteration,
                self.env_steps,
                self.adam_actor.t,
                self.adam_critic.t,
                self.adam_log_std.t,
                self.leg_start_env_steps,
            ],
        );
        w.f64("ep_return", &self.ep_return);
        w.u64("ep_length", &self.ep_length);
        w.u8("env_state", &self.env_state);
        let json = |v: &dyn erased::Ser| v.json();
        let header = CheckpointHeader { version: CHECKPOINT_VERSION };
        w.metadata.insert(CHECKPOINT_HEADER_KEY.into(), json(&header));
        w.metadata.insert("ppo_config".into(), json(&self.ppo_config));
        w.metadata.insert("nn_config".into(), json(&self.nn_config));
        w.metadata.insert("rng".into(), json(&self.rng));
        w.metadata.insert("env_metric_names".into(), json(&self.env_metric_names));
        w.metadata.insert("config_toml".into(), self.config_toml.clone());
        w.write(path).map_err(nn_at(path))
    }

    /// The format version of the file at `path` (1 when it has no format header); an unknown
    /// version is refused, naming it and the version this build writes.
    pub fn version_of(r: &TensorReader, path: &Path) -> Result<u32, PpoError> {
        let Ok(text) = r.meta(CHECKPOINT_HEADER_KEY) else { return Ok(1) };
        let h: CheckpointHeader =
            serde_json::from_str(&text).map_err(|e| bad(path, format!("{CHECKPOINT_HEADER_KEY}: {e}")))?;
        if h.version == 0 || h.version > CHECKPOINT_VERSION {
            return Err(PpoError::CheckpointVersion {
                path: path.to_path_buf(),
                found: h.version,
                supported: CHECKPOINT_VERSION,
            });
        }
        Ok(h.version)
    }

    /// The resolved configuration text stored in the file (to rebuild the environment before
    /// resuming), checking the format version.
    pub fn read_config_toml(path: &Path) -> Result<String, PpoError> {
        let r = TensorReader::open(path).map_err(nn_at(path))?;
        Self::version_of(&r, path)?;
        r.meta("config_toml").map_err(nn_at(path))
    }

    /// Reads a file of version 1 or 2.
    pub fn load(path: &Path) -> Result<Self, PpoError> {
        let r = TensorReader::open(path).map_err(nn_at(path))?;
        let version = Self::version_of(&r, path)?;
        let e = nn_at(path);
        let meta = |k: &str| r.meta(k).map_err(&e);
        let ppo_config: PpoConfig = parse_json(path, "ppo_config", &meta("ppo_config")?)?;
        let nn_config: NnConfig = parse_json(path, "nn_config", &meta("nn_config")?)?;
        let rng: Pcg64Mcg = parse_json(path, "rng", &meta("rng")?)?;
        let env_metric_names: Vec<String> = parse_json(path, "env_metric_names", &meta("env_metric_names")?)?;
        let f32s = |name: &str| r.f32(name).map(|(_, v)| v).map_err(&e);
        let adam = |name: &str, t: u64| -> Result<AdamMoments, PpoError> {
            Ok(AdamMoments { m: f32s(&format!("adam_{name}.m"))?, v: f32s(&format!("adam_{name}.v"))?, t })
        };
        let scalars = r.f64("scalars").map_err(&e)?;
        if scalars.len() != 2 {
            return Err(bad(path, format!("scalars: length {}, expected 2", scalars.len())));
        }
        let counters = r.u64("counters").map_err(&e)?;
        let want = if version == 1 { 5 } else { 6 };
        if counters.len() != want {
            return Err(bad(path, format!("counters: length {}, expected {want} (version {version})", counters.len())));
        }
        let obs_asinh_scale = if r.has("obs_norm.asinh_scale") {
            f32s("obs_norm.asinh_scale")?
        } else if version == 1 {
            nn_config.obs_asinh_scale.clone()
        } else {
            Vec::new()
        };
        Ok(Self {
            version,
            iteration: counters[0],
            env_steps: counters[1],
            leg_start_env_steps: if version == 1 { 0 } else { counters[5] },
            wall_time_s: scalars[1],
            config_toml: meta("config_toml")?,
            ppo_config,
            nn_config,
            rng,
            env_metric_names,
            actor: f32s("actor")?,
            critic: f32s("critic")?,
            log_std: f32s("log_std")?,
            adam_actor: adam("actor", counters[2])?,
            adam_critic: adam("critic", counters[3])?,
            adam_log_std: adam("log_std", counters[4])?,
            obs_norm_mean: r.f64("obs_norm.mean").map_err(&e)?,
            obs_norm_var: r.f64("obs_norm.var").map_err(&e)?,
            obs_norm_count: scalars[0],
            obs_asinh_scale,
            obs: f32s("obs")?,
            ep_return: r.f64("ep_return").map_err(&e)?,
            ep_length: r.u64("ep_length").map_err(&e)?,
            env_state: r.u8("env_state").map_err(&e)?,
        })
    }
}

mod erased {
    /// Object-safe JSON serialisation for the checkpoint metadata.
    pub trait Ser {
        fn json(&self) -> String;
    }
    impl<T: serde::Serialize> Ser for T {
        fn json(&self) -> String {
            serde_json::to_string(self).expect("plain data serialises")
        }
    }
}
