//! The policy bundle: a trained network together with everything needed to fly it.
//!
//! A policy file (`policy.safetensors`) holds the network and its observation normaliser
//! (`nn::GaussianPolicy`) and, in its metadata under [`BUNDLE_KEY`], a JSON [`BundleSpec`]: the
//! observation (width, frame, layout), the action map that turns the network's output into a
//! collective-thrust-and-body-rates command, the control period and the vehicle it was trained for.
//! [`PolicyBundle::load`] is the one loader every consumer (`fly`, `eval`, `imitate`, `act`,
//! `export`, the benchmarks) uses; a file whose observation does not match this build's, or that has
//! no spec, is refused with both descriptions, never flown with a guessed meaning.
//!
//! One older layout is read on purpose: a policy of the paper's 23 values (the observation without
//! the next waypoint, [`crate::obs::OBS_DIM_SINGLE_GOAL`]) is loaded as a network of this build's
//! width whose weights on the next-waypoint values are zero ([`PolicyBundle::load`]). It flies
//! exactly as it was trained (it ignores the values it never saw), and it can be fine-tuned on
//! waypoint sequences from there.

use crate::obs::{ObsFrame, OBS_DIM, OBS_DIM_SINGLE_GOAL, OBS_LAYOUT};
use crate::{ActionMap, ACT_DIM};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Metadata key of the [`BundleSpec`] in a policy file.
pub const BUNDLE_KEY: &str = "aerodash_bundle";
/// Format name written into every spec.
pub const BUNDLE_FORMAT: &str = "aerodash-policy-bundle";
/// Version of the spec this build writes and reads.
pub const BUNDLE_VERSION: u32 = 1;

/// Errors of reading or writing a policy bundle.
#[derive(Debug, thiserror::Error)]
pub enum BundleError {
    /// The network part could not be read or written.
    #[error("cannot load the policy {path}")]
    Network {
        /// The policy file.
        path: PathBuf,
        /// Why.
        #[source]
        source: nn::NnError,
    },
    /// The policy file could not be written.
    #[error("cannot write the policy {path}")]
    Write {
        /// The policy file.
        path: PathBuf,
        /// Why.
        #[source]
        source: nn::NnError,
    },
    /// The file carries no spec (a plain network file).
    #[error("{path}: no `{BUNDLE_KEY}` entry: the file holds a network but not what its inputs and outputs mean")]
    MissingSpec {
        /// The policy file.
        path: PathBuf,
    },
    /// The spec is not valid JSON of the expected shape.
    #[error("{path}: `{BUNDLE_KEY}` is malformed")]
    MalformedSpec {
        /// The policy file.
        path: PathBuf,
        /// The parser's message.
        #[source]
        source: serde_json::Error,
    },
    /// The spec is of another format or version.
    #[error("{path}: policy bundle {found}, this build reads {BUNDLE_FORMAT} version {BUNDLE_VERSION}")]
    Version {
        /// The policy file.
        path: PathBuf,
        /// What the file says it is.
        found: String,
    },
    /// The file's observation, action or network does not match what this build flies.
    #[error("{path}: {what}: the policy file has {file}, this build needs {build}")]
    Mismatch {
        /// The policy file.
        path: PathBuf,
        /// Which part.
        what: &'static str,
        /// The file's value.
        file: String,
        /// This build's value.
        build: String,
    },
}

/// One block of the observation: name, first index, length, frame and unit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObsBlock {
    /// Block name (e.g. `vel_world`).
    pub name: String,
    /// First index in the observation vector.
    pub start: usize,
    /// Number of values.
    pub len: usize,
    /// Frame and unit, in words.
    pub unit: String,
}

/// What the network observes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObsSpec {
    /// Number of observation values.
    pub dim: usize,
    /// Frame of the velocity, attitude and position blocks, by name (this build: `goal`, see
    /// [`ObsFrame`]); a name, not an enum, so that a file of another frame is refused by name.
    pub frame: String,
    /// The blocks in order.
    pub layout: Vec<ObsBlock>,
}

impl ObsSpec {
    /// The observation this build produces (`task::obs`).
    pub fn current() -> Self {
        Self {
            dim: OBS_DIM,
            frame: ObsFrame::Goal.name().to_string(),
            layout: OBS_LAYOUT
                .iter()
                .map(|(name, start, len, unit)| ObsBlock {
                    name: name.to_string(),
                    start: *start,
                    len: *len,
                    unit: unit.to_string(),
                })
                .collect(),
        }
    }
}

/// The vehicle a policy was trained for.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleSpec {
    /// The preset name or file the training config named (`sim.vehicle`).
    pub name: String,
    /// Its nominal parameters (gravity included).
    pub params: sim::VehicleParams,
}

/// Everything a policy file says about its network's inputs and outputs ([`BUNDLE_KEY`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BundleSpec {
    /// Always [`BUNDLE_FORMAT`].
    pub format: String,
    /// [`BUNDLE_VERSION`] when written by this build.
    pub version: u32,
    /// The observation.
    pub observation: ObsSpec,
    /// Number of action values (4: thrust, ωx, ωy, ωz).
    pub action_dim: usize,
    /// The action map (network output in [−1, 1] → thrust [m/s²] and body rates [rad/s]).
    pub action_map: ActionMap,
    /// Time between two policy calls [s].
    pub control_period_s: f64,
    /// The vehicle it was trained for.
    pub vehicle: VehicleSpec,
}

impl BundleSpec {
    /// The spec of a policy trained with this build's observation, `action_map`, control period
    /// [s] and vehicle.
    pub fn new(action_map: ActionMap, control_period_s: f64, vehicle_name: &str, vehicle: sim::VehicleParams) -> Self {
        Self {
            format: BUNDLE_FORMAT.to_string(),
            version: BUNDLE_VERSION,
            observation: ObsSpec::current(),
            action_dim: ACT_DIM,
            action_map,
            control_period_s,
            vehicle: VehicleSpec { name: vehicle_name.to_string(), params: vehicle },
        }
    }

    /// The spec of a training run from its task and simulator configs: the action map the
    /// environment uses (`task.action` against the nominal vehicle), `task.substeps × sim.dt_s`.
    pub fn for_training(task: &crate::TaskConfig, sim_cfg: &sim::SimConfig) -> Result<Self, crate::TaskError> {
        let vehicle = sim_cfg.resolve_vehicle()?;
        let map = crate::action_map_for(&task.action, &vehicle)?;
        Ok(Self::new(map, sim_cfg.dt_s * task.substeps as f64, &sim_cfg.vehicle, vehicle))
    }

    /// The metadata entry (key, JSON value).
    pub fn metadata(&self) -> (String, String) {
        (BUNDLE_KEY.to_string(), serde_json::to_string(self).expect("a bundle spec serialises"))
    }
}

/// A network with its [`BundleSpec`].
#[derive(Debug, Clone, PartialEq)]
pub struct PolicyBundle {
    /// The network and its normaliser.
    pub policy: nn::GaussianPolicy,
    /// What its inputs and outputs mean.
    pub spec: BundleSpec,
}

impl PolicyBundle {
    /// Reads a policy file and checks its spec against this build: format and version, observation
    /// width, frame and layout, action width, and the network's own widths. A policy of the
    /// single-goal layout (the first [`OBS_DIM_SINGLE_GOAL`] values of this one) is widened to this
    /// layout with zero weights on the new values ([`PolicyBundle::widened_from_single_goal`]).
    pub fn load(path: &Path) -> Result<Self, BundleError> {
        let net = |source| BundleError::Network { path: path.to_path_buf(), source };
        let reader = nn::io::TensorReader::open(path).map_err(net)?;
        let text = reader.meta(BUNDLE_KEY).map_err(|_| BundleError::MissingSpec { path: path.to_path_buf() })?;
        let policy = nn::GaussianPolicy::load(path).map_err(net)?;
        let spec = Self::parse_spec(path, &text)?;
        let mut b = Self { policy, spec };
        if b.is_single_goal_layout() {
            b = b.widened_from_single_goal();
        }
        b.check(path)?;
        Ok(b)
    }

    /// Whether the spec and the network are those of the single-goal layout: the first
    /// [`OBS_DIM_SINGLE_GOAL`] values of this build's, block for block, in the goal frame.
    fn is_single_goal_layout(&self) -> bool {
        let want = ObsSpec::current();
        let o = &self.spec.observation;
        let n = o.layout.len();
        o.dim == OBS_DIM_SINGLE_GOAL
            && self.policy.obs_dim() == OBS_DIM_SINGLE_GOAL
            && o.frame == want.frame
            && n < want.layout.len()
            && o.layout[..] == want.layout[..n]
            && want.layout[n].start == OBS_DIM_SINGLE_GOAL
    }

    /// A single-goal policy as one of this build's layout: zero weights on the next-waypoint
    /// values, so that its actions do not depend on them (equal up to the rounding of the longer
    /// first-layer sums). The normaliser of the next waypoint's offset starts with mean 0 and the
    /// variance and compression of the position error (the same kind of value), that of the flag
    /// with mean 0 and variance 1.
    pub fn widened_from_single_goal(&self) -> Self {
        let n = &self.policy.obs_norm;
        let extra: Vec<(f64, f64, f32)> = (0..OBS_DIM - OBS_DIM_SINGLE_GOAL)
            .map(|k| {
                if k < 3 {
                    (0.0, n.var[12 + k], n.asinh_scale.get(12 + k).copied().unwrap_or(0.0))
                } else {
                    (0.0, 1.0, 0.0)
                }
            })
            .collect();
        let policy = nn::GaussianPolicy {
            actor: self.policy.actor.with_extra_inputs(OBS_DIM - OBS_DIM_SINGLE_GOAL),
            log_std: self.policy.log_std.clone(),
            obs_norm: n.with_extra_dims(&extra),
        };
        let mut spec = self.spec.clone();
        spec.observation = ObsSpec::current();
        Self { policy, spec }
    }

    fn parse_spec(path: &Path, text: &str) -> Result<BundleSpec, BundleError> {
        // The format and version first, so that a future spec is named as such, not as malformed.
        #[derive(Deserialize)]
        struct Head {
            format: Option<String>,
            version: Option<u32>,
        }
        let malformed = |source| BundleError::MalformedSpec { path: path.to_path_buf(), source };
        let head: Head = serde_json::from_str(text).map_err(malformed)?;
        if head.format.as_deref() != Some(BUNDLE_FORMAT) || head.version != Some(BUNDLE_VERSION) {
            return Err(BundleError::Version {
                path: path.to_path_buf(),
                found: format!("{} version {}", head.format.unwrap_or_default(), head.version.unwrap_or_default()),
            });
        }
        serde_json::from_str(text).map_err(malformed)
    }

    fn check(&self, path: &Path) -> Result<(), BundleError> {
        let mismatch = |what, file: String, build: String| {
            Err(BundleError::Mismatch { path: path.to_path_buf(), what, file, build })
        };
        let want = ObsSpec::current();
        let o = &self.spec.observation;
        if o.frame != want.frame {
            return mismatch("observation frame", format!("`{}`", o.frame), format!("`{}`", want.frame));
        }
        if o.dim != want.dim || o.layout != want.layout {
            let names = |s: &ObsSpec| {
                let blocks: Vec<String> =
                    s.layout.iter().map(|b| format!("{}[{}..{}]", b.name, b.start, b.start + b.len)).collect();
                format!("{} values ({})", s.dim, blocks.join(", "))
            };
            return mismatch("observation layout", names(o), names(&want));
        }
        if self.spec.action_dim != ACT_DIM {
            return mismatch("action width", self.spec.action_dim.to_string(), ACT_DIM.to_string());
        }
        let (od, ad) = (self.policy.obs_dim(), self.policy.act_dim());
        if od != o.dim || ad != self.spec.action_dim {
            return mismatch("network widths", format!("{od} → {ad}"), format!("{} → {}", o.dim, self.spec.action_dim));
        }
        if !(self.spec.control_period_s.is_finite() && self.spec.control_period_s > 0.0) {
            return mismatch("control period", format!("{} s", self.spec.control_period_s), "a period > 0 s".into());
        }
        Ok(())
    }

    /// Writes the network with its spec.
    pub fn save(&self, path: &Path) -> Result<(), BundleError> {
        self.policy
            .save_with_metadata(path, &[self.spec.metadata()])
            .map_err(|source| BundleError::Write { path: path.to_path_buf(), source })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bundle() -> PolicyBundle {
        let actor = nn::Mlp::new(&[OBS_DIM, 8, ACT_DIM], nn::Activation::Relu).unwrap();
        let policy =
            nn::GaussianPolicy { actor, log_std: vec![-1.0; 4], obs_norm: nn::RunningNorm::new(OBS_DIM, 10.0) };
        let spec = BundleSpec::for_training(&crate::TaskConfig::default(), &sim::SimConfig::default()).unwrap();
        PolicyBundle { policy, spec }
    }

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("aerodash_bundle_{name}_{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d.join("policy.safetensors")
    }

    #[test]
    fn round_trips_and_describes_the_training_setup() {
        let b = bundle();
        assert_eq!(b.spec.control_period_s, 0.01);
        assert_eq!(b.spec.vehicle.name, "a300");
        assert_eq!(b.spec.observation.layout.len(), OBS_LAYOUT.len());
        let p = tmp("round_trip");
        b.save(&p).unwrap();
        assert_eq!(PolicyBundle::load(&p).unwrap(), b);
        std::fs::remove_dir_all(p.parent().unwrap()).ok();
    }

    #[test]
    fn refuses_a_plain_network_another_version_and_another_observation() {
        let b = bundle();
        let p = tmp("refuse");
        b.policy.save(&p).unwrap();
        let e = PolicyBundle::load(&p).unwrap_err().to_string();
        assert!(e.contains("no `aerodash_bundle`"), "{e}");
        let mut other = b.clone();
        other.spec.version = 7;
        other.save(&p).unwrap();
        let e = PolicyBundle::load(&p).unwrap_err().to_string();
        assert!(e.contains("version 7") && e.contains("version 1"), "{e}");
        let mut other = b.clone();
        other.spec.observation.layout[0].name = "vel_body".into();
        other.save(&p).unwrap();
        let e = PolicyBundle::load(&p).unwrap_err().to_string();
        assert!(e.contains("observation layout") && e.contains("vel_body") && e.contains("vel_goal"), "{e}");
        let mut world = b.clone();
        world.spec.observation.frame = "world".into();
        world.save(&p).unwrap();
        let e = PolicyBundle::load(&p).unwrap_err().to_string();
        assert!(e.contains("observation frame") && e.contains("`world`") && e.contains("`goal`"), "{e}");
        let mut wide = b.clone();
        wide.policy.actor = nn::Mlp::new(&[OBS_DIM + 3, 8, ACT_DIM], nn::Activation::Relu).unwrap();
        wide.policy.obs_norm = nn::RunningNorm::new(OBS_DIM + 3, 10.0);
        wide.save(&p).unwrap();
        let e = PolicyBundle::load(&p).unwrap_err().to_string();
        assert!(e.contains("network widths") && e.contains("30 → 4"), "{e}");
        std::fs::remove_dir_all(p.parent().unwrap()).ok();
    }

    #[test]
    fn a_single_goal_policy_loads_widened_and_flies_as_before() {
        let b = bundle();
        let n = OBS_DIM_SINGLE_GOAL;
        let mut actor = nn::Mlp::new(&[n, 8, ACT_DIM], nn::Activation::Relu).unwrap();
        for (i, p) in actor.params.iter_mut().enumerate() {
            *p = ((i * 37 % 23) as f32 - 11.0) * 0.02;
        }
        let mut obs_norm = nn::RunningNorm::new(n, 10.0);
        obs_norm.asinh_scale = (0..n).map(|j| if (12..15).contains(&j) { 2.0 } else { 0.0 }).collect();
        obs_norm.var[13] = 9.0;
        let mut spec = b.spec.clone();
        spec.observation.dim = n;
        spec.observation.layout.truncate(6);
        let old = PolicyBundle { policy: nn::GaussianPolicy { actor, log_std: vec![-1.0; 4], obs_norm }, spec };
        let p = tmp("single_goal");
        old.save(&p).unwrap();
        let w = PolicyBundle::load(&p).unwrap();
        assert_eq!(w.spec.observation, ObsSpec::current());
        assert_eq!(w.policy.obs_dim(), OBS_DIM);
        assert_eq!(&w.policy.obs_norm.var[23..27], &[1.0, 9.0, 1.0, 1.0]);
        assert_eq!(&w.policy.obs_norm.asinh_scale[23..27], &[2.0, 2.0, 2.0, 0.0]);
        let x: Vec<f32> = (0..n).map(|j| (j as f32 * 0.37).sin() * 3.0).collect();
        let mut xw = x.clone();
        xw.extend([12.0, -4.0, 2.0, 1.0]);
        let (mut a, mut c) = ([0f32; ACT_DIM], [0f32; ACT_DIM]);
        old.policy.act_deterministic(&x, &mut a);
        w.policy.act_deterministic(&xw, &mut c);
        for (u, v) in a.iter().zip(&c) {
            assert!((u - v).abs() < 1e-6, "{a:?} vs {c:?}");
        }
        // A 23-value file of another layout is still refused.
        let mut other = old.clone();
        other.spec.observation.layout[2].name = "pos_world".into();
        other.save(&p).unwrap();
        let e = PolicyBundle::load(&p).unwrap_err().to_string();
        assert!(e.contains("observation layout") && e.contains("pos_world"), "{e}");
        std::fs::remove_dir_all(p.parent().unwrap()).ok();
    }
}
