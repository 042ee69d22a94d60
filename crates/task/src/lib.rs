//! `task`: the minimum-time state-to-state learning task (paper sections 3.2–3.4 and 4.3).
//!
//! A vectorised environment ([`QuadEnv`], implementing [`ppo::VecEnv`]) of many quadrotors in the
//! `sim` simulator. Each control step (100 Hz by default: 10 simulator steps of 1 ms) the policy's
//! action in [−1, 1]⁴ is mapped to a collective-thrust-and-body-rates command ([`action`]) for the
//! simulator's rate controller. The observation is the paper's 23 values and the next waypoint, in
//! the goal frame ([`obs`]). The reward is the sum of the paper's terms ([`reward`]), including the
//! PMM proxy: at every episode reset a minimum-time point-mass trajectory from the start state to
//! the goal at rest is planned (`pmm::state_to_state`, allocation-free; in a waypoint sequence,
//! `[task.waypoints]`, `pmm::plan` through the remaining waypoints, re-planned at every switch)
//! and sampled at the elapsed time. Start positions come
//! from a curriculum over the start distance ([`curriculum`]). Episodes last 5 s (a waypoint sequence
//! longer, by its PMM time to the waypoint before the goal; truncated) and
//! terminate when the vehicle leaves a box around the goal or its state stops being finite.
//!
//! [`PassingFrame`] and [`PassingTracker`] ([`passing`]) are how a hover policy flies through a
//! waypoint at speed: the goal moved with the PMM plan's passing velocity (docs/TASK.md).
//!
//! [`PolicyBundle`] ([`bundle`]) is a trained network with what its inputs and outputs mean (the
//! observation layout and frame, the action map, the control period, the vehicle): the policy
//! file every other crate loads through one function.
//!
//! Choices where the paper is silent or ambiguous are listed, with reasons, in `docs/TASK.md`.

#![forbid(unsafe_code)]

pub mod action;
pub mod bundle;
pub mod curriculum;
pub mod env;
pub mod obs;
pub mod passing;
pub mod reward;

pub use action::{ActionConfig, ActionMap};
pub use bundle::{BundleError, BundleSpec, PolicyBundle, BUNDLE_KEY};
pub use curriculum::{Curriculum, CurriculumConfig};
pub use env::QuadEnv;
pub use obs::{ObsFrame, ACT_DIM, OBS_DIM, OBS_LAYOUT};
pub use passing::{PassingFrame, PassingTracker};
pub use reward::{RewardConfig, RewardTerms, TERM_NAMES};

use serde::{Deserialize, Serialize};

/// Errors of the task crate.
#[derive(Debug, thiserror::Error)]
pub enum TaskError {
    /// A config value is out of its allowed range.
    #[error("invalid `{field}`: {reason}")]
    Invalid {
        /// Name (key path) of the offending config value.
        field: &'static str,
        /// Why the value was rejected.
        reason: String,
    },
    /// The simulator configuration is invalid.
    #[error(transparent)]
    Sim(#[from] sim::SimError),
    /// The PMM planner rejected the reference problem.
    #[error("PMM reference: {0}")]
    Pmm(#[from] pmm::PmmError),
}

/// The action map of `cfg` for `vehicle` (its maximum mass-normalised thrust `4 f_max / m` and its
/// gravity): the map the training environment uses and a policy file carries.
pub fn action_map_for(cfg: &ActionConfig, vehicle: &sim::VehicleParams) -> Result<ActionMap, TaskError> {
    let (_, f_max) = vehicle.motor_thrust_range_n();
    ActionMap::new(cfg, 4.0 * f_max / vehicle.mass_kg, vehicle.gravity_mps2)
}

/// How episodes start (the `[task.start]` table).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StartConfig {
    /// Start heading drawn uniformly in ±this [rad] (the paper: π).
    pub heading_range_rad: f64,
    /// Share of episodes that start moving [0, 1] (0: all at rest, the paper); see
    /// [`draw_start_velocity`].
    pub moving_share: f64,
    /// A moving start's speed is uniform in [0, this] [m/s], in a direction uniform on the sphere.
    pub speed_max_mps: f64,
    /// Start tilt: roll and pitch each uniform in ±this [rad] (0: level, the paper).
    pub tilt_range_rad: f64,
    /// Goal heading drawn per episode uniformly in `task.goal_yaw_rad` ± this [rad] (0: always
    /// `task.goal_yaw_rad`, the paper). Not in the paper. Reason: with one goal heading, the hover,
    /// where most of the training samples are, is always at that heading, and the world-frame
    /// policies fly worst from headings far from it (docs/TASK.md, "Goal heading").
    pub goal_heading_range_rad: f64,
    /// Share of episodes whose start is mostly vertical from the goal [0, 1]: the horizontal
    /// offset from the goal shrunk to a third (0: none, the paper). Not in the paper. Reason:
    /// mostly vertical flights were the shipped network's weak spot (docs/TASK.md, "Near-vertical
    /// starts").
    pub vertical_share: f64,
}

impl Default for StartConfig {
    fn default() -> Self {
        Self {
            heading_range_rad: std::f64::consts::PI,
            moving_share: 0.0,
            speed_max_mps: 0.0,
            tilt_range_rad: 0.0,
            goal_heading_range_rad: 0.0,
            vertical_share: 0.0,
        }
    }
}

/// A start velocity [m/s, world]: with probability `moving_share` a speed uniform in
/// [0, `speed_max_mps`] in a direction uniform on the sphere, else at rest. Draws nothing when
/// `moving_share` is 0 (so that runs at rest keep their random streams); `eval --random` and the
/// training environment both draw through this function.
pub fn draw_start_velocity<R: rand::Rng + ?Sized>(rng: &mut R, moving_share: f64, speed_max_mps: f64) -> [f64; 3] {
    use rand::RngExt;
    if moving_share <= 0.0 || rng.random_range(0.0..1.0) >= moving_share {
        return [0.0; 3];
    }
    let speed = speed_max_mps * rng.random_range(0.0..=1.0);
    let z: f64 = rng.random_range(-1.0..=1.0);
    let phi = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
    let r = (1.0 - z * z).max(0.0).sqrt();
    [speed * r * phi.cos(), speed * r * phi.sin(), speed * z]
}

/// Waypoint sequences (the `[task.waypoints]` table): episodes that fly through several waypoints
/// to a hover at the last, so that flying on through a waypoint at speed is practised. Off by
/// default (the paper trains single goals). See docs/TASK.md, "Waypoint sequences".
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WaypointsConfig {
    /// Share of episodes flown through a sequence [0, 1]; 0 = single goals only.
    pub share: f64,
    /// A sequence has 2 to this many waypoints, uniformly, the last being the goal [count].
    pub count_max: u32,
    /// The goal moves on to the next waypoint when the vehicle comes within this distance of it
    /// [m] (the rule of `eval.waypoint_switch_radius_m`, and the same value).
    pub radius_m: f64,
}

impl Default for WaypointsConfig {
    fn default() -> Self {
        Self { share: 0.0, count_max: 3, radius_m: 1.0 }
    }
}

/// Settings of the learning task: the `[task]` table of the config tree.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TaskConfig {
    /// Simulator steps per control step [steps]; with `sim.dt_s` = 1 ms, 10 gives 100 Hz control.
    pub substeps: usize,
    /// Episode length before truncation [s] (the paper: 5 s); a waypoint sequence lasts longer by
    /// the PMM time from its start to the waypoint before the goal (docs/TASK.md).
    pub episode_s: f64,
    /// The episode terminates when any axis of `p − p_goal` exceeds this [m]. Must exceed the largest
    /// curriculum range.
    pub bounds_half_extent_m: f64,
    /// Goal position [m, world].
    pub goal_world: [f64; 3],
    /// Goal heading [rad].
    pub goal_yaw_rad: f64,
    /// Seed of the environments' random draws (each env derives its own stream from it).
    pub seed: u64,
    /// Start distribution.
    pub start: StartConfig,
    /// Action scaling.
    pub action: ActionConfig,
    /// Reward scales.
    pub reward: RewardConfig,
    /// Start-distance curriculum.
    pub curriculum: CurriculumConfig,
    /// Waypoint sequences.
    pub waypoints: WaypointsConfig,
}

impl Default for TaskConfig {
    fn default() -> Self {
        Self {
            substeps: 10,
            episode_s: 5.0,
            bounds_half_extent_m: 30.0,
            goal_world: [0.0; 3],
            goal_yaw_rad: 0.0,
            seed: 0,
            start: StartConfig::default(),
            action: ActionConfig::default(),
            reward: RewardConfig::default(),
            curriculum: CurriculumConfig::default(),
            waypoints: WaypointsConfig::default(),
        }
    }
}

impl TaskConfig {
    /// Checks every value, naming the offending field.
    pub fn validate(&self) -> Result<(), TaskError> {
        use TaskError::Invalid;
        if self.substeps == 0 {
            return Err(Invalid { field: "task.substeps", reason: "must be ≥ 1".into() });
        }
        if !(self.episode_s.is_finite() && self.episode_s > 0.0) {
            return Err(Invalid { field: "task.episode_s", reason: format!("must be > 0, got {}", self.episode_s) });
        }
        self.curriculum.validate()?;
        let max_range = self.curriculum.ranges_m.iter().cloned().fold(0.0, f64::max);
        if !(self.bounds_half_extent_m.is_finite() && self.bounds_half_extent_m > max_range) {
            return Err(Invalid {
                field: "task.bounds_half_extent_m",
                reason: format!(
                    "must exceed the largest curriculum range {max_range} m, got {}",
                    self.bounds_half_extent_m
                ),
            });
        }
        if self.goal_world.iter().any(|v| !v.is_finite()) || !self.goal_yaw_rad.is_finite() {
            return Err(Invalid { field: "task.goal_world", reason: "goal must be finite".into() });
        }
        let s = &self.start;
        for (f, v) in [
            ("task.start.heading_range_rad", s.heading_range_rad),
            ("task.start.speed_max_mps", s.speed_max_mps),
            ("task.start.tilt_range_rad", s.tilt_range_rad),
            ("task.start.goal_heading_range_rad", s.goal_heading_range_rad),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Invalid { field: f, reason: format!("must be finite and ≥ 0, got {v}") });
            }
        }
        if !(0.0..=1.0).contains(&s.moving_share) {
            return Err(Invalid {
                field: "task.start.moving_share",
                reason: format!("must be in [0, 1], got {}", s.moving_share),
            });
        }
        if !(0.0..=1.0).contains(&s.vertical_share) {
            return Err(Invalid {
                field: "task.start.vertical_share",
                reason: format!("must be in [0, 1], got {}", s.vertical_share),
            });
        }
        let w = &self.waypoints;
        if !(0.0..=1.0).contains(&w.share) {
            return Err(Invalid {
                field: "task.waypoints.share",
                reason: format!("must be in [0, 1], got {}", w.share),
            });
        }
        if w.count_max < 2 {
            return Err(Invalid {
                field: "task.waypoints.count_max",
                reason: format!("must be ≥ 2 (a sequence has a waypoint and the goal), got {}", w.count_max),
            });
        }
        if !(w.radius_m.is_finite() && w.radius_m > 0.0) {
            return Err(Invalid {
                field: "task.waypoints.radius_m",
                reason: format!("must be > 0, got {}", w.radius_m),
            });
        }
        if s.tilt_range_rad >= std::f64::consts::FRAC_PI_2 {
            return Err(Invalid { field: "task.start.tilt_range_rad", reason: "must be below π/2".into() });
        }
        self.reward.validate()
    }
}
