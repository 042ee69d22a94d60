//! `eval`: every controller judged by the same code on the same tasks.
//!
//! - [`tasks`]: flight tasks (the tasks file of `aerodash eval`, the paper shapes, random tasks).
//! - [`controller`]: the [`Controller`] interface with the NMPC tracking a PMM plan
//!   ([`NmpcController`]), the NMPC re-planning its PMM reference from the measured state at every
//!   call, through waypoints following the plan of the last switch from its nearest point
//!   (a new one where the vehicle strays more than 1 m from it; [`ReplanningNmpc`], the expert of
//!   the `imitate` crate)
//!   and the learned policy flying waypoint to waypoint, seeing the next one ([`PolicyController`]).
//! - [`flight`]: flying one task in the full simulator (1 ms RK4, motors, rate controller) and
//!   judging it: arrival time, approach times (first within 5 / 2 / 1 m), top speed, the closest
//!   approach to each waypoint and the speed there ([`WaypointPass`]), RMSE to the reference, success.
//! - [`evaluate`]: many tasks in parallel (rayon), reproducible from the seed whatever the thread
//!   count, with optional per-task domain randomisation, and the summary.
//! - [`perturb`]: robustness — the flown vehicle differs from the nominal one (motor time constant,
//!   command delay through the [`CommandDelay`] wrapper, rate-controller gains, mass).
//! - [`rest`]: a controller's rest point, where it holds the vehicle hovering at the goal
//!   (`aerodash inspect`, and `rest_point.csv` of a training run).
//! - [`report`]: reading a training run's `metrics.csv` (the training curves `aerodash report` draws).
//!
//! Definitions (arrival, duration, success, `pmm_time`) are in docs/EVALUATION.md, their constants
//! in [`EvalConfig`] (the `[eval]` table).

#![forbid(unsafe_code)]

pub mod controller;
pub mod flight;
pub mod perturb;
pub mod report;
pub mod rest;
pub mod tasks;

pub use controller::{
    mpc_model_for, passing_frame, Controller, NmpcController, PassingFrame, PassingTracker, PolicyController,
    ReplanningNmpc,
};
pub use flight::{fly, pmm_time, Approach, FlightResult, FlightSetup, LogRow, WaypointPass};
pub use perturb::{evaluate_perturbed, CommandDelay, Perturbation};
pub use report::TrainingMetrics;
pub use rest::{rest_point, RestPoint};
pub use tasks::{
    check_stoppable, from_waypoints, load_scenarios, paper_shapes, parse_scenarios, parse_tasks, random_tasks,
    FlightTask, RandomTaskConfig, PAPER_SHAPES_JSON,
};

use rand::SeedableRng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Errors of the evaluation.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// The tasks or scenario file cannot be parsed or is inconsistent.
    #[error("tasks file: {0}")]
    TasksFile(String),
    /// A scenarios file cannot be read.
    #[error("cannot read the scenarios file {path}")]
    Read {
        /// The file.
        path: std::path::PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// One task has a bad value.
    #[error("task `{id}`: `{field}` {reason}")]
    Task {
        /// The task's id.
        id: String,
        /// The offending field of the task.
        field: String,
        /// Why the value was rejected.
        reason: String,
    },
    /// A config value is out of its allowed range.
    #[error("invalid `{field}`: {reason}")]
    Invalid {
        /// Key path of the offending config value.
        field: &'static str,
        /// Why the value was rejected.
        reason: String,
    },
    /// The policy does not fit the task (observation or action width).
    #[error("policy: {0}")]
    Policy(String),
    /// A flight stopped with a simulator error.
    #[error("flight `{id}`: {reason}")]
    Flight {
        /// The flight's id.
        id: String,
        /// The simulator's message.
        reason: String,
    },
    /// The PMM planner failed.
    #[error(transparent)]
    Pmm(#[from] pmm::PmmError),
    /// The NMPC failed to build.
    #[error(transparent)]
    Mpc(#[from] mpc::MpcError),
    /// The simulator configuration is invalid.
    #[error(transparent)]
    Sim(#[from] sim::SimError),
}

/// Settings of the evaluation: the `[eval]` table of the config tree.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EvalConfig {
    /// Arrival = first time within this distance of the final goal [m].
    pub arrival_radius_m: f64,
    /// Each task runs for `time_factor · pmm_time + time_margin_s` [dimensionless].
    pub time_factor: f64,
    /// See `time_factor` [s].
    pub time_margin_s: f64,
    /// Success needs the whole last `settle_window_s` within `settle_radius_m` of the goal [s] ...
    pub settle_window_s: f64,
    /// ... [m] ...
    pub settle_radius_m: f64,
    /// ... and under this speed [m/s].
    pub settle_speed_mps: f64,
    /// Out of bounds = leaving the box around the task's points grown by this margin [m].
    pub bounds_margin_m: f64,
    /// The policy switches to the next waypoint within this distance of the current one [m].
    pub waypoint_switch_radius_m: f64,
    /// The policy flies a waypoint that the path turns at by at most `passing_max_turn_rad` in
    /// the frame moving with this share of the PMM plan's passing velocity
    /// ([`controller::PassingFrame`]; docs/TASK.md) [dimensionless, in [0, 2]; 0 = never, the goal is
    /// the waypoint itself].
    pub passing_speed_scale: f64,
    /// See `passing_speed_scale`: the largest turn between the legs into and out of a waypoint
    /// [rad, in [0, π]].
    pub passing_max_turn_rad: f64,
    /// Time constant of the filter on the passing frame from one control step to the next [s, ≥ 0;
    /// 0 = none] (`task::PassingFrame::filter_s`).
    pub passing_filter_s: f64,
    /// The passing frame is held once the waypoint is less than this PMM time ahead [s, ≥ 0; 0 =
    /// never] (`task::PassingFrame::hold_s`).
    pub passing_hold_s: f64,
    /// Control period of the NMPC [s] (a whole number of simulator steps).
    pub control_period_s: f64,
    /// Success needs the final heading within this of the goal heading [rad].
    pub heading_tolerance_rad: f64,
    /// The distribution of `eval --random`.
    pub random: RandomTaskConfig,
    /// Approach radii [m]: each flight also records the first time within each of these distances of
    /// the final goal, and the summary the median of that time over the PMM time (where the time
    /// ratio accumulates: far from the goal or in the last metres). Reported, not judged; may be
    /// empty.
    pub approach_radii_m: Vec<f64>,
}

impl Default for EvalConfig {
    fn default() -> Self {
        Self {
            arrival_radius_m: 0.5,
            time_factor: 2.0,
            time_margin_s: 3.0,
            settle_window_s: 1.0,
            settle_radius_m: 0.2,
            settle_speed_mps: 0.3,
            bounds_margin_m: 10.0,
            waypoint_switch_radius_m: 1.0,
            passing_speed_scale: 0.9,
            passing_max_turn_rad: std::f64::consts::FRAC_PI_4,
            passing_filter_s: 0.2,
            passing_hold_s: 0.3,
            control_period_s: 0.01,
            approach_radii_m: vec![5.0, 2.0, 1.0],
            heading_tolerance_rad: 0.1,
            random: RandomTaskConfig::default(),
        }
    }
}

impl EvalConfig {
    /// Checks every value; the error names the offending field.
    pub fn validate(&self) -> Result<(), EvalError> {
        for (field, v) in [
            ("eval.arrival_radius_m", self.arrival_radius_m),
            ("eval.time_factor", self.time_factor),
            ("eval.settle_window_s", self.settle_window_s),
            ("eval.settle_radius_m", self.settle_radius_m),
            ("eval.settle_speed_mps", self.settle_speed_mps),
            ("eval.bounds_margin_m", self.bounds_margin_m),
            ("eval.waypoint_switch_radius_m", self.waypoint_switch_radius_m),
            ("eval.control_period_s", self.control_period_s),
            ("eval.heading_tolerance_rad", self.heading_tolerance_rad),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(EvalError::Invalid { field, reason: format!("must be finite and > 0, got {v}") });
            }
        }
        if !(self.passing_speed_scale.is_finite() && (0.0..=2.0).contains(&self.passing_speed_scale)) {
            return Err(EvalError::Invalid {
                field: "eval.passing_speed_scale",
                reason: format!("must be in [0, 2] (0 = off), got {}", self.passing_speed_scale),
            });
        }
        if !(self.passing_max_turn_rad.is_finite() && (0.0..=std::f64::consts::PI).contains(&self.passing_max_turn_rad))
        {
            return Err(EvalError::Invalid {
                field: "eval.passing_max_turn_rad",
                reason: format!("must be in [0, π] rad, got {}", self.passing_max_turn_rad),
            });
        }
        for (field, v) in
            [("eval.passing_filter_s", self.passing_filter_s), ("eval.passing_hold_s", self.passing_hold_s)]
        {
            if !(v.is_finite() && (0.0..=10.0).contains(&v)) {
                return Err(EvalError::Invalid { field, reason: format!("must be in [0, 10] s, got {v}") });
            }
        }
        if let Some(r) = self.approach_radii_m.iter().find(|r| !(r.is_finite() && **r > 0.0)) {
            return Err(EvalError::Invalid {
                field: "eval.approach_radii_m",
                reason: format!("every radius must be finite and > 0, got {r}"),
            });
        }
        if !(self.time_margin_s.is_finite() && self.time_margin_s >= 0.0) {
            return Err(EvalError::Invalid { field: "eval.time_margin_s", reason: "must be ≥ 0".into() });
        }
        self.random.validate()
    }

    /// Simulator steps per NMPC control step.
    pub fn substeps(&self, sim_dt_s: f64) -> Result<usize, EvalError> {
        let n = (self.control_period_s / sim_dt_s).round();
        if n < 1.0 || ((n * sim_dt_s) - self.control_period_s).abs() > 1e-9 {
            return Err(EvalError::Invalid {
                field: "eval.control_period_s",
                reason: format!("{} s is not a whole number of simulator steps of {sim_dt_s} s", self.control_period_s),
            });
        }
        Ok(n as usize)
    }
}

/// The summary over many results.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// Number of flights.
    pub n: usize,
    /// Share of successful flights [0, 1].
    pub success_rate: f64,
    /// Median of the time ratio over the tasks that arrived (null if none).
    pub median_time_ratio: Option<f64>,
    /// 90th percentile of the time ratio over the tasks that arrived (null if none).
    pub p90_time_ratio: Option<f64>,
    /// Share of flights that arrived [0, 1].
    pub arrived_rate: f64,
    /// Share of flights that went out of bounds [0, 1].
    pub out_of_bounds_rate: f64,
    /// Percentiles of `final_position_error_m` over the flights without a simulator error.
    pub final_position_error_m: Percentiles,
    /// Percentiles of `final_heading_error_rad` over the flights without a simulator error.
    pub final_heading_error_rad: Percentiles,
    /// Per approach radius (`eval.approach_radii_m`, in the flights' order): the share of flights
    /// that came within it and the median of their time to it over the PMM time.
    pub approach: Vec<ApproachSummary>,
    /// Percentiles of the closest approach to each waypoint between start and goal
    /// ([`FlightResult::waypoints`]), over every such waypoint of every flight [m] (null without any).
    pub waypoint_closest_m: Percentiles,
}

/// Median, 90th and 99th percentile of a quantity (null when there are no values).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Percentiles {
    /// Median.
    pub p50: Option<f64>,
    /// 90th percentile.
    pub p90: Option<f64>,
    /// 99th percentile.
    pub p99: Option<f64>,
}

impl Percentiles {
    /// Of the finite values of `values`.
    pub fn of(values: impl Iterator<Item = f64>) -> Self {
        let mut v: Vec<f64> = values.filter(|x| x.is_finite()).collect();
        v.sort_by(|a, b| a.total_cmp(b));
        Self { p50: quantile(&v, 0.5), p90: quantile(&v, 0.9), p99: quantile(&v, 0.99) }
    }
}

/// Summary of one approach radius.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ApproachSummary {
    /// The approach radius [m].
    pub radius_m: f64,
    /// Share of flights that came within the radius [0, 1].
    pub reached_rate: f64,
    /// Median of `time_s / pmm_time_s` over the flights that reached the radius (null if none).
    pub median_time_ratio: Option<f64>,
}

/// Quantile by linear interpolation of sorted values.
pub fn quantile(sorted: &[f64], q: f64) -> Option<f64> {
    if sorted.is_empty() {
        return None;
    }
    let x = q * (sorted.len() - 1) as f64;
    let (i, f) = (x.floor() as usize, x - x.floor());
    Some(if i + 1 < sorted.len() { sorted[i] * (1.0 - f) + sorted[i + 1] * f } else { sorted[i] })
}

/// The summary of `results` (rates are NaN when there are none).
pub fn summarize(results: &[FlightResult]) -> Summary {
    let n = results.len();
    let frac = |k: usize| if n > 0 { k as f64 / n as f64 } else { f64::NAN };
    let mut ratios: Vec<f64> = results.iter().filter_map(|r| r.time_ratio).collect();
    ratios.sort_by(|a, b| a.total_cmp(b));
    Summary {
        n,
        success_rate: frac(results.iter().filter(|r| r.success).count()),
        median_time_ratio: quantile(&ratios, 0.5),
        p90_time_ratio: quantile(&ratios, 0.9),
        arrived_rate: frac(ratios.len()),
        out_of_bounds_rate: frac(results.iter().filter(|r| r.out_of_bounds).count()),
        final_position_error_m: Percentiles::of(results.iter().map(|r| r.final_position_error_m)),
        final_heading_error_rad: Percentiles::of(results.iter().map(|r| r.final_heading_error_rad)),
        approach: approach_summary(results),
        waypoint_closest_m: Percentiles::of(results.iter().flat_map(|r| r.waypoints.iter().map(|w| w.closest_m))),
    }
}

/// The approach summary: radii taken from the first result that has any (all flights of one
/// evaluation share `eval.approach_radii_m`).
fn approach_summary(results: &[FlightResult]) -> Vec<ApproachSummary> {
    let n = results.len();
    let radii: Vec<f64> = results
        .iter()
        .find(|r| !r.approach.is_empty())
        .map(|r| r.approach.iter().map(|a| a.radius_m).collect())
        .unwrap_or_default();
    radii
        .iter()
        .enumerate()
        .map(|(i, &radius_m)| {
            let mut ratios: Vec<f64> =
                results.iter().filter_map(|r| r.approach.get(i).and_then(|a| a.time_ratio)).collect();
            ratios.sort_by(|a, b| a.total_cmp(b));
            ApproachSummary {
                radius_m,
                reached_rate: if n > 0 { ratios.len() as f64 / n as f64 } else { f64::NAN },
                median_time_ratio: quantile(&ratios, 0.5),
            }
        })
        .collect()
}

/// Per-task seed (splitmix64 of seed and index): of the randomised vehicle, and of the random
/// task itself.
pub(crate) fn task_seed(seed: u64, i: usize) -> u64 {
    let mut z = seed.wrapping_add((i as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15));
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// What [`evaluate`] needs besides the tasks.
pub struct EvalSetup<'a> {
    /// Simulator settings, including the nominal vehicle and its randomisation.
    pub sim_cfg: &'a sim::SimConfig,
    /// Evaluation settings (duration, radii, bounds).
    pub eval_cfg: &'a EvalConfig,
    /// PMM limits and settings of the reference time (`pmm_time`).
    pub limits: pmm::Limits,
    /// PMM planner settings of the reference time.
    pub pmm_cfg: &'a pmm::PmmConfig,
    /// Simulator steps per control step of the controller.
    pub substeps: usize,
    /// Sample each task's vehicle from `sim_cfg.randomization` (else the nominal vehicle).
    pub randomize_dynamics: bool,
    /// Seed of the per-task vehicle randomisation.
    pub seed: u64,
}

/// Flies every task in parallel, each with a fresh controller from `make`; results in task order.
pub fn evaluate(
    tasks: &[FlightTask],
    make: &(dyn Fn() -> Result<Box<dyn Controller>, EvalError> + Sync),
    setup: &EvalSetup,
) -> Result<Vec<FlightResult>, EvalError> {
    Ok(evaluate_recorded(tasks, make, setup, 0)?.0)
}

/// A flown path: the vehicle's position per control step [m, world frame].
pub type FlownPath = Vec<[f64; 3]>;

/// [`evaluate`], also returning the flown paths (position per control step, world frame, m) of
/// the first `record_first` tasks (for path plots); the results are the same as `evaluate`'s.
pub fn evaluate_recorded(
    tasks: &[FlightTask],
    make: &(dyn Fn() -> Result<Box<dyn Controller>, EvalError> + Sync),
    setup: &EvalSetup,
    record_first: usize,
) -> Result<(Vec<FlightResult>, Vec<FlownPath>), EvalError> {
    setup.eval_cfg.validate()?;
    let nominal = setup.sim_cfg.resolve_vehicle()?;
    let flown = tasks
        .par_iter()
        .enumerate()
        .map(|(i, task)| {
            let vehicle = if setup.randomize_dynamics {
                let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(task_seed(setup.seed, i));
                setup.sim_cfg.randomization.sample(&nominal, &mut rng)
            } else {
                nominal
            };
            let speed = task.start.velocity.iter().map(|v| v * v).sum::<f64>().sqrt();
            check_stoppable("start.velocity", &task.id, speed, &setup.limits, setup.eval_cfg.bounds_margin_m)?;
            let pmm_time_s = match pmm_time(task, &setup.limits, setup.pmm_cfg) {
                Ok(t) => t,
                Err(e) => return Ok((failed(task, format!("PMM reference: {e}")), Vec::new())),
            };
            let mut c = make()?;
            let fs = FlightSetup {
                vehicle,
                sim_cfg: setup.sim_cfg,
                eval_cfg: setup.eval_cfg,
                substeps: setup.substeps,
                pmm_time_s,
            };
            let (r, log) = fly(task, c.as_mut(), &fs, i < record_first);
            Ok((r, log.iter().map(|row| row.state.pos_world).collect()))
        })
        .collect::<Result<Vec<_>, EvalError>>()?;
    let (results, mut paths): (Vec<_>, Vec<_>) = flown.into_iter().unzip();
    paths.truncate(record_first);
    Ok((results, paths))
}

fn failed(task: &FlightTask, error: String) -> FlightResult {
    FlightResult {
        id: task.id.clone(),
        success: false,
        arrival_time_s: None,
        pmm_time_s: f64::NAN,
        time_ratio: None,
        max_speed_mps: 0.0,
        final_position_error_m: f64::NAN,
        final_heading_error_rad: f64::NAN,
        out_of_bounds: false,
        rmse_to_reference_m: None,
        duration_s: 0.0,
        approach: Vec::new(),
        waypoints: Vec::new(),
        error: Some(error),
    }
}

#[cfg(test)]
mod tests;
