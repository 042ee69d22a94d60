//! The vectorised quadrotor environment ([`QuadEnv`]), implementing [`ppo::VecEnv`].
//!
//! Every environment slot holds its own vehicle (with per-episode randomised parameters), its own
//! PCG random stream, its PMM reference and its episode bookkeeping. A batched step runs the slots
//! in parallel (rayon); they share nothing, and everything that crosses slots (the curriculum, the
//! metrics) is updated afterwards in slot order, so results do not depend on the thread count.

use crate::action::ActionMap;
use crate::curriculum::Curriculum;
use crate::obs::{observe, quat_from_yaw, ObsInputs, ACT_DIM, OBS_DIM};
use crate::reward::{StepInputs, TERM_NAMES};
use crate::{TaskConfig, TaskError};
use ppo::{StepBuffers, VecEnv};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use sim::{Ctbr, Quadrotor, State, VehicleParams};

/// One environment: vehicle, random stream, reference and episode state.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Slot {
    rng: Pcg64Mcg,
    /// The episode's start position and velocity (the PMM reference is re-planned from these when a
    /// checkpoint is loaded, which gives the same segment bit for bit).
    start_pos_world: [f64; 3],
    start_vel_world: [f64; 3],
    #[serde(skip)]
    reference: Reference,
    /// For each of [`SLOWER_PASS_FACTORS`]: the reference's time from the current waypoint, passed
    /// at that factor times the reference's velocity there, to the goal [s] (its next segment
    /// re-made from that velocity); NaN where that segment failed or no trajectory is held. Set
    /// with the reference, since it does not depend on the vehicle's state.
    #[serde(skip)]
    slower_pass_rest_s: [f64; 4],
    /// Control steps taken in this episode.
    steps: u32,
    prev_action: [f64; 4],
    /// Curriculum stage the episode started in.
    stage: usize,
    /// A sequence episode's waypoints as offsets from `task.goal_world` [m, world], the last being
    /// the goal (all zeros); empty for a single goal.
    #[serde(default)]
    waypoints: Vec<[f64; 3]>,
    /// Index of the current goal in `waypoints` (0 for a single goal).
    #[serde(default)]
    index: usize,
    /// Control step at which the current PMM reference starts (its start state is
    /// `start_pos_world`/`start_vel_world`: the episode's start, or the state at the last switch).
    #[serde(default)]
    ref_start_step: u32,
    /// This episode's goal heading minus `task.goal_yaw_rad` (drawn from
    /// `task.start.goal_heading_range_rad`; 0 when that is 0) [rad].
    #[serde(default)]
    goal_yaw_offset_rad: f64,
    /// Control steps a sequence episode lasts beyond `task.episode_s`: the PMM time from its start
    /// to the waypoint before the goal, so that the last leg has a single goal's time (0 for a
    /// single goal).
    #[serde(default)]
    extra_steps: u32,
    /// Undiscounted return so far.
    ep_return: f64,
}

/// Factors on the reference's velocity at the current waypoint with which the sequence time to go
/// also tries to pass it ([`Slot::sequence_time_to_go_s`]).
const SLOWER_PASS_FACTORS: [f64; 4] = [0.0, 0.25, 0.5, 0.75];

/// The LTD settings of the time to go's segments.
const TIME_TO_GO_LTD: pmm::LtdSettings =
    pmm::LtdSettings { precision_mps2: pmm::segment::STATE_TO_STATE_PRECISION_MPS2, max_iter: 20 };

/// For a trajectory from the start through `waypoint` and `next` (goal frame): its time from
/// `waypoint` to its end when `waypoint` is passed at each of [`SLOWER_PASS_FACTORS`] times its
/// velocity there (the segment to `next` re-made, to the trajectory's velocity at `next`; the rest
/// unchanged); NaN where that segment fails.
fn slower_pass_rest_s(t: &pmm::Trajectory, waypoint: [f64; 3], next: [f64; 3], limits: &pmm::Limits) -> [f64; 4] {
    let (v, times) = (t.waypoint_velocities(), t.segment_times_s());
    let (pass, next_vel) = (v[1], v.get(2).copied().unwrap_or([0.0; 3]));
    let after_next_s: f64 = times.iter().skip(2).sum();
    SLOWER_PASS_FACTORS.map(|lambda| {
        pmm::segment_scanned(waypoint, pass.map(|x| lambda * x), next, next_vel, limits, &TIME_TO_GO_LTD)
            .map_or(f64::NAN, |b| b.duration_s() + after_next_s)
    })
}

/// The PMM reference of an episode, in the goal frame relative to `task.goal_world`: one segment
/// to the goal at rest, or (in a sequence) a trajectory through the remaining waypoints.
#[derive(Debug, Clone)]
enum Reference {
    Segment(pmm::Segment3),
    Trajectory(pmm::Trajectory),
}

impl Default for Reference {
    fn default() -> Self {
        Reference::Segment(pmm::Segment3::default())
    }
}

impl Reference {
    fn sample(&self, t_s: f64) -> pmm::Sample {
        match self {
            Reference::Segment(s) => s.sample(t_s),
            Reference::Trajectory(t) => t.sample(t_s),
        }
    }

    #[cfg(test)]
    fn duration_s(&self) -> f64 {
        match self {
            Reference::Segment(s) => s.duration_s(),
            Reference::Trajectory(t) => t.total_time_s(),
        }
    }
}

/// What one slot's step reports to the sequential part.
#[derive(Debug, Clone, Copy, Default)]
struct Outcome {
    terms: [f64; 9],
    done: bool,
    terminated: bool,
    /// The episode was a waypoint sequence.
    sequence: bool,
    final_error_m: f64,
    ep_return: f64,
    ep_steps: u32,
    stage: usize,
}

/// Metrics accumulated between two `take_metrics` calls.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
struct Accum {
    term_sums: [f64; 9],
    steps: u64,
    episodes: u64,
    terminated: u64,
    final_err_sq: f64,
    final_within_1m: u64,
    #[serde(default)]
    sequences: u64,
}

/// The state saved into checkpoints.
#[derive(Serialize, Deserialize)]
struct Saved {
    quads: Vec<Quadrotor>,
    slots: Vec<Slot>,
    curriculum: Curriculum,
    total_steps: u64,
    accum: Accum,
}

/// Many quadrotors learning the state-to-state task.
pub struct QuadEnv {
    cfg: TaskConfig,
    sim_cfg: sim::SimConfig,
    nominal: VehicleParams,
    limits: pmm::Limits,
    pmm_cfg: pmm::PmmConfig,
    action_map: ActionMap,
    max_steps: u32,
    /// The vehicles, contiguous so that chunks of `sim::batch::LANES` are stepped together.
    quads: Vec<Quadrotor>,
    slots: Vec<Slot>,
    outcomes: Vec<Outcome>,
    curriculum: Curriculum,
    total_steps: u64,
    accum: Accum,
}

/// Per-slot seed: splitmix64 of the base seed and the slot index (independent streams).
fn slot_seed(seed: u64, index: usize) -> u64 {
    let mut z = seed ^ (index as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(0xD1B5_4A32_D192_ED03);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

fn norm3(a: [f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

impl QuadEnv {
    /// Builds `num_envs` environments from the task, simulator and planner settings.
    pub fn new(
        num_envs: usize,
        cfg: &TaskConfig,
        sim_cfg: &sim::SimConfig,
        pmm_cfg: &pmm::PmmConfig,
    ) -> Result<Self, TaskError> {
        cfg.validate()?;
        sim_cfg.validate()?;
        pmm_cfg.validate()?;
        let limits = pmm::Limits::from_config(pmm_cfg);
        limits.validate()?;
        if num_envs == 0 {
            return Err(TaskError::Invalid { field: "ppo.num_envs", reason: "must be ≥ 1".into() });
        }
        let nominal = sim_cfg.resolve_vehicle()?;
        let action_map = crate::action_map_for(&cfg.action, &nominal)?;
        let max_steps = ((cfg.episode_s / (sim_cfg.dt_s * cfg.substeps as f64)).round() as u32).max(1);
        let quad = sim_cfg.make_quadrotor(cfg.goal_world)?;
        let slots = (0..num_envs)
            .map(|i| Slot {
                rng: Pcg64Mcg::seed_from_u64(slot_seed(cfg.seed, i)),
                start_pos_world: cfg.goal_world,
                start_vel_world: [0.0; 3],
                reference: Reference::default(),
                slower_pass_rest_s: [f64::NAN; 4],
                steps: 0,
                prev_action: [0.0; 4],
                stage: 0,
                waypoints: Vec::new(),
                index: 0,
                ref_start_step: 0,
                goal_yaw_offset_rad: 0.0,
                extra_steps: 0,
                ep_return: 0.0,
            })
            .collect();
        Ok(Self {
            cfg: cfg.clone(),
            sim_cfg: sim_cfg.clone(),
            nominal,
            limits,
            pmm_cfg: pmm_cfg.clone(),
            action_map,
            max_steps,
            quads: vec![quad; num_envs],
            slots,
            outcomes: vec![Outcome::default(); num_envs],
            curriculum: Curriculum::new(cfg.curriculum.clone()),
            total_steps: 0,
            accum: Accum::default(),
        })
    }

    /// The current curriculum (stage, window, promotion steps).
    pub fn curriculum(&self) -> &Curriculum {
        &self.curriculum
    }

    /// The resolved action map.
    pub fn action_map(&self) -> &ActionMap {
        &self.action_map
    }

    /// Control steps per single-goal episode (`task.episode_s`); a waypoint sequence lasts longer by
    /// the PMM time from its start to the waypoint before the goal.
    pub fn max_steps(&self) -> u32 {
        self.max_steps
    }

    /// The state of slot `i`'s vehicle.
    pub fn vehicle_state(&self, i: usize) -> &State {
        &self.quads[i].state
    }
}

/// Everything a slot needs from the environment (shared, read-only during a parallel step).
struct Shared<'a> {
    cfg: &'a TaskConfig,
    sim_cfg: &'a sim::SimConfig,
    nominal: &'a VehicleParams,
    limits: &'a pmm::Limits,
    pmm_cfg: &'a pmm::PmmConfig,
    action_map: &'a ActionMap,
    max_steps: u32,
    stage: usize,
    range_m: f64,
}

impl Slot {
    fn reset(&mut self, quad: &mut Quadrotor, sh: &Shared) {
        let cfg = sh.cfg;
        let r = sh.range_m;
        let mut p = cfg.goal_world;
        if r > 0.0 {
            for k in 0..3 {
                p[k] += self.rng.random_range(-r..=r);
            }
        }
        let vs = cfg.start.vertical_share;
        if vs > 0.0 && r > 0.0 && self.rng.random_range(0.0..1.0) < vs {
            for k in 0..2 {
                p[k] = cfg.goal_world[k] + (p[k] - cfg.goal_world[k]) / 3.0;
            }
        }
        let h = cfg.start.heading_range_rad;
        let yaw = if h > 0.0 { self.rng.random_range(-h..=h) } else { 0.0 };
        let v = crate::draw_start_velocity(&mut self.rng, cfg.start.moving_share, cfg.start.speed_max_mps);
        let params = sh.sim_cfg.randomization.sample(sh.nominal, &mut self.rng);
        let mut state = State::hover_at_yaw(p, yaw, &params);
        let tr = cfg.start.tilt_range_rad;
        if tr > 0.0 {
            let roll = self.rng.random_range(-tr..=tr);
            let pitch = self.rng.random_range(-tr..=tr);
            // q = q_yaw ⊗ q_pitch ⊗ q_roll (ZYX).
            let (cr, sr) = ((0.5 * roll).cos(), (0.5 * roll).sin());
            let (cp, sp) = ((0.5 * pitch).cos(), (0.5 * pitch).sin());
            let (cy, sy) = ((0.5 * yaw).cos(), (0.5 * yaw).sin());
            state.quat_body_to_world = [
                cy * cp * cr + sy * sp * sr,
                cy * cp * sr - sy * sp * cr,
                cy * sp * cr + sy * cp * sr,
                sy * cp * cr - cy * sp * sr,
            ];
        } else {
            state.quat_body_to_world = quat_from_yaw(yaw);
        }
        // A sequence: drawn only when sequences are on, so that runs without them keep their random
        // streams. Its waypoints are drawn back from the goal, each uniform in ±range per axis
        // around the next; the start keeps its offset from the first waypoint (the curriculum's
        // distance to the first goal).
        self.waypoints.clear();
        self.index = 0;
        let ws = &cfg.waypoints;
        if ws.share > 0.0 && self.rng.random_range(0.0..1.0) < ws.share {
            let n = self.rng.random_range(2..=ws.count_max) as usize;
            let mut w = vec![[0.0; 3]; n];
            for i in (0..n - 1).rev() {
                for k in 0..3 {
                    w[i][k] = w[i + 1][k] + if r > 0.0 { self.rng.random_range(-r..=r) } else { 0.0 };
                }
            }
            for k in 0..3 {
                p[k] += w[0][k];
            }
            state.pos_world = p;
            self.waypoints = w;
        }
        state.vel_world = v;
        quad.reset(state, params);
        self.start_pos_world = p;
        self.start_vel_world = v;
        self.ref_start_step = 0;
        // Likewise drawn only when the range is > 0.
        let gh = cfg.start.goal_heading_range_rad;
        self.goal_yaw_offset_rad = if gh > 0.0 { self.rng.random_range(-gh..=gh) } else { 0.0 };
        self.replan(sh.limits, sh.pmm_cfg, cfg);
        self.extra_steps = match &self.reference {
            Reference::Trajectory(t) if !self.waypoints.is_empty() => {
                let before_goal_s: f64 = t.segment_times_s().iter().rev().skip(1).sum();
                (before_goal_s / (sh.sim_cfg.dt_s * cfg.substeps as f64)).ceil() as u32
            }
            _ => 0,
        };
        self.steps = 0;
        self.prev_action = [0.0; 4];
        self.stage = sh.stage;
        self.ep_return = 0.0;
    }

    /// Plans the PMM reference from the start state (the episode's, or the state at the last
    /// switch) through the remaining waypoints to the goal at rest, in the goal frame (relative to
    /// `task.goal_world`, turned by the goal heading: docs/TASK.md, "The goal frame"), so that the
    /// reward, like the observation, is the same for every goal heading. One goal left: the
    /// allocation-free `pmm::state_to_state`; more: `pmm::plan`, which optimises the velocities at
    /// the waypoints.
    fn replan(&mut self, limits: &pmm::Limits, pmm_cfg: &pmm::PmmConfig, cfg: &TaskConfig) {
        let yaw = self.goal_yaw_rad(cfg);
        let rel = [0, 1, 2].map(|k| self.start_pos_world[k] - cfg.goal_world[k]);
        let p0 = crate::obs::turn_to_goal(rel, yaw);
        let v0 = crate::obs::turn_to_goal(self.start_vel_world, yaw);
        let remaining = self.waypoints.len().saturating_sub(self.index);
        if remaining > 1 {
            let mut pts = Vec::with_capacity(remaining + 1);
            pts.push(p0);
            pts.extend(self.waypoints[self.index..].iter().map(|w| crate::obs::turn_to_goal(*w, yaw)));
            if let Ok(t) = pmm::plan(&pts, v0, [0.0; 3], limits, pmm_cfg) {
                self.slower_pass_rest_s = slower_pass_rest_s(&t, pts[1], pts[2], limits);
                self.reference = Reference::Trajectory(t);
                return;
            }
        }
        // The current goal at rest (the goal itself for a single goal: its offset is 0). The problem
        // is always feasible for validated limits; should the planner still fail (or, in a
        // sequence, refuse a start faster than its per-axis speed limit), the reference degenerates
        // to the goal at rest (documented), never a panic.
        let g = crate::obs::turn_to_goal(self.waypoints.get(self.index).copied().unwrap_or([0.0; 3]), yaw);
        self.slower_pass_rest_s = [f64::NAN; 4];
        self.reference = Reference::Segment(
            pmm::state_to_state(p0, v0, g, limits)
                .or_else(|_| pmm::state_to_state(g, [0.0; 3], g, limits))
                .unwrap_or_default(),
        );
    }

    /// The reference at `t_s` along it [s], in the world frame: (position [m], velocity [m/s]).
    fn reference_world(&self, cfg: &TaskConfig, t_s: f64) -> ([f64; 3], [f64; 3]) {
        let r = self.reference.sample(t_s);
        let yaw = self.goal_yaw_rad(cfg);
        let p = crate::obs::turn_to_world(r.p, yaw);
        (std::array::from_fn(|k| cfg.goal_world[k] + p[k]), crate::obs::turn_to_world(r.v, yaw))
    }

    /// In a sequence with more than the goal left: the PMM time to go through the rest of it [s],
    /// in the goal frame (that of the reference): the time from `(pos, vel)` to the current
    /// waypoint at the velocity the reference passes it with, plus the reference's time from there
    /// to the goal at rest, or, where shorter, the same through the waypoint passed at one of
    /// [`SLOWER_PASS_FACTORS`] times that velocity (so that it does not rise as a slow vehicle nears
    /// a waypoint that the reference passes fast, docs/TASK.md). At the step of a switch this is
    /// the reference's total time (up to the planner's optimum over the waypoint velocities). `None` for
    /// a single goal, at the last waypoint, or where the planner failed (the reference is then a
    /// segment, and the time to go is that to the current waypoint at rest).
    fn sequence_time_to_go_s(
        &self,
        pos_world: [f64; 3],
        vel_world: [f64; 3],
        cfg: &TaskConfig,
        limits: &pmm::Limits,
    ) -> Option<f64> {
        let Reference::Trajectory(t) = &self.reference else { return None };
        let pass_vel = *t.waypoint_velocities().get(1)?;
        let rest_s = t.total_time_s() - t.segment_times_s().first()?;
        let yaw = self.goal_yaw_rad(cfg);
        let p = crate::obs::turn_to_goal(std::array::from_fn(|k| pos_world[k] - cfg.goal_world[k]), yaw);
        let v = crate::obs::turn_to_goal(vel_world, yaw).map(|x| x.clamp(-limits.max_vel_mps, limits.max_vel_mps));
        let wp = crate::obs::turn_to_goal(*self.waypoints.get(self.index)?, yaw);
        let ltd = TIME_TO_GO_LTD;
        let seg = pmm::segment_scanned(p, v, wp, pass_vel, limits, &ltd).ok()?;
        let mut best = seg.duration_s() + rest_s;
        // The waypoint passed slower: λ · the plan's velocity there, then the rest from it.
        for (lambda, rest) in SLOWER_PASS_FACTORS.iter().zip(self.slower_pass_rest_s) {
            if !rest.is_finite() {
                continue;
            }
            if let Ok(a) = pmm::segment_scanned(p, v, wp, pass_vel.map(|x| lambda * x), limits, &ltd) {
                best = best.min(a.duration_s() + rest);
            }
        }
        Some(best)
    }

    /// The current goal [m, world].
    fn goal(&self, cfg: &TaskConfig) -> [f64; 3] {
        let o = self.waypoints.get(self.index).copied().unwrap_or([0.0; 3]);
        [cfg.goal_world[0] + o[0], cfg.goal_world[1] + o[1], cfg.goal_world[2] + o[2]]
    }

    /// The waypoint after the current goal [m, world], if any.
    fn next_goal(&self, cfg: &TaskConfig) -> Option<[f64; 3]> {
        self.waypoints.get(self.index + 1).map(|o| std::array::from_fn(|k| cfg.goal_world[k] + o[k]))
    }

    /// Length of the polyline through the waypoints after the current goal [m].
    fn path_after_goal_m(&self) -> f64 {
        let w = &self.waypoints;
        (self.index + 1..w.len()).map(|i| norm3([0, 1, 2].map(|k| w[i][k] - w[i - 1][k]))).sum()
    }

    /// This episode's goal heading [rad] (a sequence's final goal's, for every waypoint).
    fn goal_yaw_rad(&self, cfg: &TaskConfig) -> f64 {
        cfg.goal_yaw_rad + self.goal_yaw_offset_rad
    }

    /// Moves on to the next waypoint, with a new PMM reference from the present state through the
    /// remaining ones, timed from this step.
    fn switch_goal(&mut self, quad: &Quadrotor, sh: &Shared) {
        self.index += 1;
        self.start_pos_world = quad.state.pos_world;
        self.start_vel_world = quad.state.vel_world;
        self.ref_start_step = self.steps;
        self.replan(sh.limits, sh.pmm_cfg, sh.cfg);
    }

    fn observe(&self, quad: &Quadrotor, cfg: &TaskConfig, out: &mut [f32]) {
        let s = &quad.state;
        observe(
            &ObsInputs {
                vel_world: s.vel_world,
                quat_body_to_world: s.quat_body_to_world,
                pos_world: s.pos_world,
                goal_world: self.goal(cfg),
                goal_yaw_rad: self.goal_yaw_rad(cfg),
                next_world: self.next_goal(cfg),
                omega_body: s.omega_body,
                prev_action: self.prev_action,
            },
            out,
        );
        // A diverged state never reaches the policy as NaN: such episodes terminate, and their
        // final observation is zeroed where non-finite.
        for o in out.iter_mut() {
            if !o.is_finite() {
                *o = 0.0;
            }
        }
    }

    /// The command for a raw action (and the sanitised action it applies).
    fn command(sh: &Shared, raw_action: &[f32]) -> (Ctbr, [f64; 4]) {
        let raw = [raw_action[0] as f64, raw_action[1] as f64, raw_action[2] as f64, raw_action[3] as f64];
        let (thrust, rates, action) = sh.action_map.map(raw);
        (Ctbr { thrust_mps2: thrust, rates_body_rad_s: rates }, action)
    }

    /// The rest of one control step once the vehicle has been stepped (`stepped`: the simulator's
    /// verdict). Writes the next observation (after an auto-reset) and, when the episode ended, the
    /// final observation.
    #[allow(clippy::too_many_arguments)]
    fn finish(
        &mut self,
        quad: &mut Quadrotor,
        sh: &Shared,
        stepped: &Result<(), sim::SimError>,
        action: [f64; 4],
        prev_pos: [f64; 3],
        obs: &mut [f32],
        final_obs: &mut [f32],
    ) -> Outcome {
        let cfg = sh.cfg;
        let crashed = stepped.is_err();
        let dt = sh.sim_cfg.dt_s;
        self.steps += 1;
        // Time along the current PMM reference (from the episode start or the last waypoint switch).
        let t = (self.steps - self.ref_start_step) as f64 * dt * cfg.substeps as f64;
        let goal = self.goal(cfg);
        let s = &quad.state;
        let rel = [s.pos_world[0] - goal[0], s.pos_world[1] - goal[1], s.pos_world[2] - goal[2]];
        let finite = s.is_finite();
        let crashed = crashed || !finite;
        let out_of_bounds = finite && rel.iter().any(|d| d.abs() > cfg.bounds_half_extent_m);
        let terminated = crashed || out_of_bounds;
        let (ref_pos_world, ref_vel_world) = self.reference_world(cfg, t);
        let pmm_time_to_go_s = if finite && cfg.reward.k_pmm_time_to_go != 0.0 {
            self.sequence_time_to_go_s(s.pos_world, s.vel_world, cfg, sh.limits)
                .unwrap_or_else(|| time_to_go_s(s.pos_world, s.vel_world, goal, sh.limits))
        } else {
            0.0
        };
        let mut terms = if finite {
            cfg.reward
                .terms(&StepInputs {
                    pos_world: s.pos_world,
                    prev_pos_world: prev_pos,
                    vel_world: s.vel_world,
                    acc_world: quad.last_accel_world(),
                    omega_body: s.omega_body,
                    yaw_rad: s.heading_rad(),
                    goal_world: goal,
                    goal_yaw_rad: self.goal_yaw_rad(cfg),
                    path_after_goal_m: self.path_after_goal_m(),
                    action,
                    prev_action: self.prev_action,
                    pmm_pos_world: ref_pos_world,
                    pmm_vel_world: ref_vel_world,
                    pmm_time_to_go_s,
                    crashed: terminated,
                    steps_left: (sh.max_steps + self.extra_steps).saturating_sub(self.steps),
                })
                .as_array()
        } else {
            let mut a = [0.0; 9];
            a[8] = -cfg.reward.crash_penalty.abs();
            a
        };
        for x in &mut terms {
            *x *= cfg.reward.scale;
        }
        let r: f64 = terms.iter().sum();
        self.ep_return += r;
        self.prev_action = action;
        let truncated = !terminated && self.steps >= sh.max_steps + self.extra_steps;
        let done = terminated || truncated;
        let sequence = !self.waypoints.is_empty();
        let mut out = Outcome { terms, done, terminated, sequence, ..Default::default() };
        if done {
            self.observe(quad, cfg, final_obs);
            out.final_error_m = if finite { norm3(rel) } else { f64::INFINITY };
            out.ep_return = self.ep_return;
            out.ep_steps = self.steps;
            out.stage = self.stage;
            self.reset(quad, sh);
        } else if self.index + 1 < self.waypoints.len() && norm3(rel) < cfg.waypoints.radius_m {
            self.switch_goal(quad, sh);
        }
        self.observe(quad, cfg, obs);
        out
    }
}

/// The PMM minimum time from `(pos, vel)` to `goal` at rest [s]. A velocity component beyond the
/// PMM's per-axis limit is clamped to it (the vehicle is faster than the model allows; the time
/// is then the model's from its fastest state); should the planner still fail, the time of a
/// start at rest, then 0.
fn time_to_go_s(pos_world: [f64; 3], vel_world: [f64; 3], goal_world: [f64; 3], limits: &pmm::Limits) -> f64 {
    let v = vel_world.map(|x| x.clamp(-limits.max_vel_mps, limits.max_vel_mps));
    pmm::state_to_state(pos_world, v, goal_world, limits)
        .or_else(|_| pmm::state_to_state(pos_world, [0.0; 3], goal_world, limits))
        .map(|seg| seg.duration_s())
        .unwrap_or(0.0)
}

/// Borrows the read-only parts of a `QuadEnv` as a [`Shared`] (a macro so that the borrow stays
/// disjoint from `slots` and `outcomes`, which the parallel step mutates).
macro_rules! shared {
    ($env:expr) => {
        Shared {
            cfg: &$env.cfg,
            sim_cfg: &$env.sim_cfg,
            nominal: &$env.nominal,
            limits: &$env.limits,
            pmm_cfg: &$env.pmm_cfg,
            action_map: &$env.action_map,
            max_steps: $env.max_steps,
            stage: $env.curriculum.stage,
            range_m: $env.curriculum.range_m(),
        }
    };
}

impl VecEnv for QuadEnv {
    fn num_envs(&self) -> usize {
        self.slots.len()
    }

    fn obs_dim(&self) -> usize {
        OBS_DIM
    }

    fn act_dim(&self) -> usize {
        ACT_DIM
    }

    fn reset_all(&mut self, obs: &mut [f32]) {
        let sh = shared!(self);
        let cfg = &self.cfg;
        let od = OBS_DIM;
        self.slots.par_iter_mut().zip(self.quads.par_iter_mut()).zip(obs.par_chunks_mut(od)).for_each(
            |((slot, quad), o)| {
                slot.reset(quad, &sh);
                slot.observe(quad, cfg, o);
            },
        );
    }

    fn step(&mut self, actions: &[f32], out: &mut StepBuffers) {
        let n = self.slots.len();
        assert_eq!(actions.len(), n * ACT_DIM, "actions: expected {} values", n * ACT_DIM);
        {
            let sh = shared!(self);
            // Chunks of LANES vehicles are stepped together by the simulator's lane code (bit-identical
            // to stepping them one by one); everything else is per slot.
            const L: usize = sim::batch::LANES;
            let substeps = self.cfg.substeps;
            let dt = self.sim_cfg.dt_s;
            let od = OBS_DIM;
            self.quads
                .par_chunks_mut(L)
                .zip(self.slots.par_chunks_mut(L))
                .zip(actions.par_chunks(L * ACT_DIM))
                .zip(out.obs.par_chunks_mut(L * od))
                .zip(out.final_obs.par_chunks_mut(L * od))
                .zip(self.outcomes.par_chunks_mut(L))
                .with_min_len(2)
                .for_each(|(((((quads, slots), a), o), fo), oc)| {
                    let m = quads.len();
                    let mut cmds = [Ctbr { thrust_mps2: 0.0, rates_body_rad_s: [0.0; 3] }; L];
                    let mut applied = [[0.0; 4]; L];
                    let mut prev_pos = [[0.0; 3]; L];
                    for j in 0..m {
                        (cmds[j], applied[j]) = Slot::command(&sh, &a[j * ACT_DIM..(j + 1) * ACT_DIM]);
                        prev_pos[j] = quads[j].state.pos_world;
                    }
                    let mut status: [Result<(), sim::SimError>; L] = std::array::from_fn(|_| Ok(()));
                    sim::batch::step_ctbr_chunk(quads, &cmds[..m], substeps, dt, &mut status[..m]);
                    for j in 0..m {
                        oc[j] = slots[j].finish(
                            &mut quads[j],
                            &sh,
                            &status[j],
                            applied[j],
                            prev_pos[j],
                            &mut o[j * od..(j + 1) * od],
                            &mut fo[j * od..(j + 1) * od],
                        );
                    }
                });
        }
        self.total_steps += n as u64;
        for (i, oc) in self.outcomes.iter().enumerate() {
            out.reward[i] = oc.terms.iter().sum::<f64>() as f32;
            out.terminated[i] = oc.terminated;
            out.truncated[i] = oc.done && !oc.terminated;
            for (s, t) in self.accum.term_sums.iter_mut().zip(oc.terms) {
                *s += t;
            }
            self.accum.steps += 1;
            if oc.done {
                self.accum.episodes += 1;
                self.accum.terminated += oc.terminated as u64;
                if oc.sequence {
                    // Sequences are not part of the curriculum, which grows the distance to the
                    // first goal from single-goal episodes (docs/TASK.md, "Waypoint sequences").
                    self.accum.sequences += 1;
                } else {
                    let e = if oc.final_error_m.is_finite() { oc.final_error_m } else { 1e3 };
                    self.accum.final_err_sq += e * e;
                    self.accum.final_within_1m += (e < 1.0) as u64;
                    self.curriculum.record(oc.stage, oc.final_error_m, self.total_steps);
                }
            }
        }
    }

    fn take_metrics(&mut self) -> Vec<(String, f64)> {
        let a = std::mem::take(&mut self.accum);
        let per_step = |x: f64| if a.steps > 0 { x / a.steps as f64 } else { f64::NAN };
        let per_ep = |x: f64| if a.episodes > 0 { x / a.episodes as f64 } else { f64::NAN };
        let mut m: Vec<(String, f64)> =
            TERM_NAMES.iter().zip(a.term_sums).map(|(n, s)| (n.to_string(), per_step(s))).collect();
        m.push(("stage".into(), self.curriculum.stage as f64));
        m.push(("start_range_m".into(), self.curriculum.range_m()));
        m.push(("curriculum_rmse_m".into(), self.curriculum.rmse_m()));
        m.push(("episodes_ended".into(), a.episodes as f64));
        m.push(("terminated_frac".into(), per_ep(a.terminated as f64)));
        let single = a.episodes - a.sequences;
        let per_single = |x: f64| if single > 0 { x / single as f64 } else { f64::NAN };
        m.push(("final_err_rmse_m".into(), per_single(a.final_err_sq).sqrt()));
        m.push(("final_within_1m_frac".into(), per_single(a.final_within_1m as f64)));

        m
    }

    fn save_state(&self) -> Vec<u8> {
        let saved = Saved {
            quads: self.quads.clone(),
            slots: self.slots.clone(),
            curriculum: self.curriculum.clone(),
            total_steps: self.total_steps,
            accum: self.accum.clone(),
        };
        serde_json::to_vec(&saved).expect("environment state serialises")
    }

    fn load_state(&mut self, bytes: &[u8]) -> Result<(), String> {
        let saved: Saved = serde_json::from_slice(bytes).map_err(|e| format!("environment state: {e}"))?;
        if saved.slots.len() != self.slots.len() {
            return Err(format!(
                "environment state holds {} environments, the config asks for {}",
                saved.slots.len(),
                self.slots.len()
            ));
        }
        if saved.quads.len() != saved.slots.len() {
            return Err("environment state: vehicle and slot counts differ".into());
        }
        self.quads = saved.quads;
        self.slots = saved.slots;
        let limits = self.limits;
        for s in &mut self.slots {
            s.replan(&limits, &self.pmm_cfg, &self.cfg);
        }
        self.curriculum = saved.curriculum;
        self.total_steps = saved.total_steps;
        self.accum = saved.accum;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env(n: usize, seed: u64) -> QuadEnv {
        let cfg = TaskConfig { seed, ..Default::default() };
        let sim_cfg = sim::SimConfig::default();
        QuadEnv::new(n, &cfg, &sim_cfg, &pmm::PmmConfig::default()).unwrap()
    }

    /// Deterministic pseudo-random actions, including extreme and NaN values.
    fn actions(n: usize, k: usize, wild: bool) -> Vec<f32> {
        (0..n * ACT_DIM)
            .map(|i| {
                let h = slot_seed(k as u64, i);
                let u = (h >> 11) as f64 / (1u64 << 53) as f64;
                if wild {
                    match h % 11 {
                        0 => f32::NAN,
                        1 => f32::INFINITY,
                        2 => -1e30,
                        3 => 7.0,
                        _ => (4.0 * u - 2.0) as f32,
                    }
                } else {
                    (0.6 * u - 0.3) as f32
                }
            })
            .collect()
    }

    fn run(e: &mut QuadEnv, steps: usize, from: usize, wild: bool) -> Vec<u32> {
        let n = e.num_envs();
        let mut out = StepBuffers::new(n, e.obs_dim());
        let mut bits = Vec::new();
        for k in from..from + steps {
            e.step(&actions(n, k, wild), &mut out);
            bits.extend(out.obs.iter().map(|x| x.to_bits()));
            bits.extend(out.reward.iter().map(|x| x.to_bits()));
            bits.extend(out.terminated.iter().zip(&out.truncated).map(|(a, b)| *a as u32 + 2 * *b as u32));
        }
        bits
    }

    #[test]
    fn reference_starts_at_the_start_and_ends_at_the_goal_at_rest() {
        // Moving starts, goal headings and a goal away from the origin: the reference (planned in
        // the goal frame) starts at the start state and ends at the goal at rest, in the world.
        let mut cfg = TaskConfig { seed: 3, goal_world: [4.0, -7.0, 2.0], ..Default::default() };
        cfg.start.goal_heading_range_rad = std::f64::consts::PI;
        cfg.start.moving_share = 0.5;
        cfg.start.speed_max_mps = 3.0;
        let lim = &pmm::PmmConfig::default();
        let mut e = QuadEnv::new(16, &cfg, &sim::SimConfig::default(), lim).unwrap();
        let mut obs = vec![0f32; 16 * OBS_DIM];
        e.curriculum.stage = 3; // ±20 m starts
        e.reset_all(&mut obs);
        let moving = e.slots.iter().filter(|s| s.start_vel_world != [0.0; 3]).count();
        assert!((3..=13).contains(&moving), "{moving} of 16 starts moving");
        for (s, q) in e.slots.iter().zip(&e.quads) {
            let speed = norm3(s.start_vel_world);
            assert!(speed <= 3.0 && q.state.vel_world == s.start_vel_world);
            let (p0, v0) = s.reference_world(&e.cfg, 0.0);
            for k in 0..3 {
                assert!((p0[k] - s.start_pos_world[k]).abs() < 1e-9);
                assert!((p0[k] - q.state.pos_world[k]).abs() < 1e-9);
                assert!((v0[k] - s.start_vel_world[k]).abs() < 1e-9);
            }
            let d = s.reference.duration_s();
            assert!(d > 0.0 && d.is_finite());
            for t in [d, d + 1.0, 100.0] {
                let (p, v) = s.reference_world(&e.cfg, t);
                for k in 0..3 {
                    assert!((p[k] - e.cfg.goal_world[k]).abs() < 1e-6, "t {t}: {p:?}");
                    assert!(v[k].abs() < 1e-9);
                }
            }
        }
    }

    /// Rewards with every term off but the PMM time to go, at −1 per second.
    fn time_to_go_only() -> crate::RewardConfig {
        crate::RewardConfig {
            k_goal: 0.0,
            k_heading: 0.0,
            k_stay: 0.0,
            k_acc: 0.0,
            k_omega: 0.0,
            k_thrust_smooth: 0.0,
            k_rate_smooth: 0.0,
            k_pmm_pos: 0.0,
            k_pmm_vel: 0.0,
            k_pmm_time_to_go: -1.0,
            crash_penalty: 0.0,
            ..Default::default()
        }
    }

    /// With only the time-to-go term on, each step's reward is minus the PMM minimum time from the
    /// state after the step to the goal at rest, and flying towards the goal raises it.
    #[test]
    fn time_to_go_reward_is_the_pmm_time_from_the_state_after_the_step() {
        let mut cfg = TaskConfig { seed: 4, goal_world: [1.0, 2.0, -3.0], ..Default::default() };
        cfg.start.moving_share = 1.0;
        cfg.start.speed_max_mps = 3.0;
        cfg.reward = time_to_go_only();
        let lim = pmm::PmmConfig::default();
        let mut e = QuadEnv::new(8, &cfg, &sim::SimConfig::default(), &lim).unwrap();
        let mut obs = vec![0f32; 8 * OBS_DIM];
        e.curriculum.stage = 3;
        e.reset_all(&mut obs);
        let mut out = StepBuffers::new(8, e.obs_dim());
        for k in 0..3 {
            e.step(&actions(8, k, false), &mut out);
            for (i, (slot, q)) in e.slots.iter().zip(&e.quads).enumerate() {
                let want = pmm::state_to_state(q.state.pos_world, q.state.vel_world, slot.goal(&e.cfg), &e.limits)
                    .unwrap()
                    .duration_s();
                assert!(want > 0.5, "{want}");
                assert!((out.reward[i] as f64 + want).abs() < 1e-4 * want, "env {i}: {} vs −{want}", out.reward[i]);
            }
        }
        // From a start 10 m from the goal at rest, 10 m/s towards it leaves less time to go than
        // 10 m/s away from it.
        let (g, l) = ([0.0; 3], &e.limits);
        assert!(
            time_to_go_s([10.0, 0.0, 0.0], [-10.0, 0.0, 0.0], g, l) < time_to_go_s([10.0, 0.0, 0.0], [0.0; 3], g, l)
        );
        assert!(
            time_to_go_s([10.0, 0.0, 0.0], [10.0, 0.0, 0.0], g, l) > time_to_go_s([10.0, 0.0, 0.0], [0.0; 3], g, l)
        );
        // Faster than the model allows: the model's time from its fastest state, finite.
        let fast = time_to_go_s([10.0, 0.0, 0.0], [500.0, 0.0, 0.0], g, l);
        assert!(fast.is_finite() && fast > time_to_go_s([10.0, 0.0, 0.0], [10.0, 0.0, 0.0], g, l));
    }

    /// The task is the same for every goal heading: the same start turned with the goal heading
    /// gives the same observations and rewards (to rounding), episode after episode.
    #[test]
    fn a_turned_task_gives_the_same_observations_and_rewards() {
        let sim_cfg = sim::SimConfig { randomization: sim::Randomization::off(), ..Default::default() };
        let lim = &pmm::PmmConfig::default();
        let cfg = TaskConfig { seed: 8, ..Default::default() };
        let mut a = QuadEnv::new(4, &cfg, &sim_cfg, lim).unwrap();
        let mut b = QuadEnv::new(4, &cfg, &sim_cfg, lim).unwrap();
        let mut obs = vec![0f32; 4 * OBS_DIM];
        a.curriculum.stage = 3;
        b.curriculum.stage = 3;
        a.reset_all(&mut obs);
        b.reset_all(&mut obs);
        let alpha = 2.3f64;
        let (sa, ca) = alpha.sin_cos();
        for (slot, quad) in b.slots.iter_mut().zip(b.quads.iter_mut()) {
            slot.goal_yaw_offset_rad = alpha;
            let p = slot.start_pos_world;
            slot.start_pos_world = [ca * p[0] - sa * p[1], sa * p[0] + ca * p[1], p[2]];
            let mut st = quad.state;
            st.pos_world = slot.start_pos_world;
            st.quat_body_to_world = crate::obs::quat_from_yaw(st.heading_rad() + alpha);
            quad.reset(st, quad.params);
            slot.replan(&b.limits, lim, &b.cfg);
        }
        let (mut oa, mut ob) = (StepBuffers::new(4, OBS_DIM), StepBuffers::new(4, OBS_DIM));
        for k in 0..120 {
            let act = actions(4, k, false);
            a.step(&act, &mut oa);
            b.step(&act, &mut ob);
            for i in 0..4 * OBS_DIM {
                let d = (oa.obs[i] - ob.obs[i]).abs();
                let d = if i % OBS_DIM == 18 { d.min((d - std::f32::consts::TAU).abs()) } else { d };
                assert!(d < 2e-3 * (1.0 + oa.obs[i].abs()), "step {k}, value {i}: {} vs {}", oa.obs[i], ob.obs[i]);
            }
            for i in 0..4 {
                assert!((oa.reward[i] - ob.reward[i]).abs() < 1e-3 * (1.0 + oa.reward[i].abs()), "step {k}");
            }
        }
    }

    #[test]
    fn vertical_starts_keep_a_third_of_the_horizontal_offset() {
        let mut cfg = TaskConfig { seed: 3, ..Default::default() };
        let sim_cfg = sim::SimConfig::default();
        let lim = &pmm::PmmConfig::default();
        let mut obs = vec![0f32; 256 * OBS_DIM];
        let mut plain = QuadEnv::new(256, &cfg, &sim_cfg, lim).unwrap();
        plain.reset_all(&mut obs);
        cfg.start.vertical_share = 1.0;
        let mut vertical = QuadEnv::new(256, &cfg, &sim_cfg, lim).unwrap();
        vertical.reset_all(&mut obs);
        // The same draws, the horizontal part divided by 3 (goal at the origin), height unchanged.
        for (a, b) in plain.slots.iter().zip(&vertical.slots) {
            for k in 0..2 {
                assert!((b.start_pos_world[k] - a.start_pos_world[k] / 3.0).abs() < 1e-12);
            }
            assert_eq!(a.start_pos_world[2], b.start_pos_world[2]);
        }
        cfg.start.vertical_share = 1.5;
        assert!(QuadEnv::new(1, &cfg, &sim_cfg, lim).is_err(), "a share above 1 must be refused");
    }

    #[test]
    fn starts_follow_the_curriculum_range_and_are_at_rest() {
        let mut e = env(64, 1);
        let mut obs = vec![0f32; 64 * OBS_DIM];
        e.reset_all(&mut obs);
        for (i, s) in e.slots.iter().enumerate() {
            assert!(s.start_pos_world.iter().all(|p| p.abs() <= 1.0));
            assert_eq!(&obs[i * OBS_DIM..i * OBS_DIM + 3], &[0.0, 0.0, 0.0]);
            assert_eq!(&obs[i * OBS_DIM + 12..i * OBS_DIM + 15], &s.start_pos_world.map(|x| x as f32));
        }
        let spread = e.slots.iter().map(|s| s.start_pos_world[0]).fold(0.0f64, |a, b| a.max(b.abs()));
        assert!(spread > 0.5, "starts are not spread over the range: {spread}");
    }

    #[test]
    fn wild_actions_never_give_non_finite_values() {
        let mut e = env(16, 5);
        let mut obs = vec![0f32; 16 * OBS_DIM];
        e.curriculum.stage = 3;
        e.reset_all(&mut obs);
        let mut out = StepBuffers::new(16, OBS_DIM);
        let mut ended = 0;
        for k in 0..600 {
            e.step(&actions(16, k, true), &mut out);
            assert!(out.obs.iter().all(|x| x.is_finite()), "step {k}");
            assert!(out.final_obs.iter().all(|x| x.is_finite()), "step {k}");
            assert!(out.reward.iter().all(|x| x.is_finite()), "step {k}: {:?}", out.reward);
            for i in 0..16 {
                assert!(!(out.terminated[i] && out.truncated[i]));
                ended += (out.terminated[i] || out.truncated[i]) as usize;
            }
        }
        assert!(ended > 0, "600 steps of wild actions ended no episode");
        let m = e.take_metrics();
        assert!(m.iter().all(|(n, v)| v.is_finite() || n == "curriculum_rmse_m"), "{m:?}");
    }

    #[test]
    fn episodes_truncate_at_five_seconds() {
        // Nominal vehicles: with randomised mass a hover command is not a hover (the controller
        // converts the mass-normalised thrust with the nominal mass).
        let sim_cfg = sim::SimConfig { randomization: sim::Randomization::off(), ..Default::default() };
        let lim = &pmm::PmmConfig::default();
        let mut e = QuadEnv::new(4, &TaskConfig { seed: 2, ..Default::default() }, &sim_cfg, lim).unwrap();
        let mut obs = vec![0f32; 4 * OBS_DIM];
        e.reset_all(&mut obs);
        let mut out = StepBuffers::new(4, OBS_DIM);
        let hover = vec![0f32; 4 * ACT_DIM];
        for k in 0..500 {
            e.step(&hover, &mut out);
            let last = k == 499;
            for i in 0..4 {
                assert!(!out.terminated[i], "hovering near the goal terminated at step {k}");
                assert_eq!(out.truncated[i], last, "step {k}");
            }
        }
        // Truncated episodes of a hover command from ±1 m starts end where they started (≤ √3 m).
        let m: std::collections::HashMap<_, _> = e.take_metrics().into_iter().collect();
        assert_eq!(m["episodes_ended"], 4.0);
        assert!(m["final_err_rmse_m"] < 1.8, "{m:?}");
    }

    /// A sequence episode lasts `episode_s` plus the PMM time from its start to the waypoint before
    /// the goal, so that its last leg has what a single goal has: at ±20 m most sequences of 4 and
    /// 5 waypoints need more than 5 s at the PMM optimum (docs/TASK.md).
    #[test]
    fn sequence_episodes_last_as_long_as_their_waypoints_need() {
        let sim_cfg = sim::SimConfig { randomization: sim::Randomization::off(), ..Default::default() };
        let lim = &pmm::PmmConfig::default();
        let mut cfg = TaskConfig { seed: 4, ..Default::default() };
        cfg.curriculum.enabled = false;
        cfg.waypoints = crate::WaypointsConfig { share: 0.5, count_max: 5, radius_m: 1.0 };
        let n = 16;
        let mut e = QuadEnv::new(n, &cfg, &sim_cfg, lim).unwrap();
        let mut obs = vec![0f32; n * OBS_DIM];
        e.reset_all(&mut obs);
        let step_s = sim_cfg.dt_s * cfg.substeps as f64;
        let (mut sequences, mut long) = (0, 0);
        for s in &e.slots {
            match &s.reference {
                Reference::Trajectory(t) => {
                    sequences += 1;
                    let n = t.segment_times_s().len();
                    let before_goal_s: f64 = t.segment_times_s()[..n - 1].iter().sum();
                    assert!(before_goal_s > 0.0);
                    assert_eq!(s.extra_steps, (before_goal_s / step_s).ceil() as u32);
                    long += (t.total_time_s() > cfg.episode_s) as usize;
                }
                Reference::Segment(_) => assert_eq!(s.extra_steps, 0),
            }
        }
        assert!(sequences >= 4 && sequences < n, "{sequences} sequences of {n}");
        assert!(long >= 1, "no sequence longer than the episode");
        // One step before `episode_s`: single goals truncate, sequences go on to their own end.
        let max = e.max_steps();
        let single: Vec<bool> = e.slots.iter().map(|s| s.waypoints.is_empty()).collect();
        for s in &mut e.slots {
            s.steps = max - 1;
        }
        let mut out = StepBuffers::new(n, OBS_DIM);
        e.step(&vec![0f32; n * ACT_DIM], &mut out);
        let mut going_on = 0;
        for i in 0..n {
            if !out.terminated[i] {
                assert_eq!(out.truncated[i], single[i], "slot {i}");
                going_on += !single[i] as usize;
            }
        }
        assert!(going_on >= 2, "{going_on} sequences left to check");
    }

    #[test]
    fn same_seed_same_bits_whatever_the_thread_count() {
        let go = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| {
                let mut e = env(33, 9);
                let mut obs = vec![0f32; 33 * OBS_DIM];
                e.reset_all(&mut obs);
                run(&mut e, 120, 0, true)
            })
        };
        let a = go(1);
        assert_eq!(a, go(2));
        assert_eq!(a, go(3));
        let mut other = env(33, 10);
        let mut obs = vec![0f32; 33 * OBS_DIM];
        other.reset_all(&mut obs);
        assert_ne!(a, run(&mut other, 120, 0, true), "a different seed gave the same rollout");
    }

    #[test]
    fn save_and_load_continue_bit_for_bit_with_the_curriculum() {
        let mut a = env(12, 4);
        let mut obs = vec![0f32; 12 * OBS_DIM];
        a.reset_all(&mut obs);
        run(&mut a, 70, 0, false);
        a.curriculum.stage = 2;
        a.curriculum.window.push_back(1.5);
        a.curriculum.promoted_at_steps = vec![100, 200];
        let saved = a.save_state();
        let tail_a = run(&mut a, 300, 70, false);
        let mut b = env(12, 777); // different seed: everything must come from the saved state
        b.load_state(&saved).unwrap();
        assert_eq!(b.curriculum.stage, 2);
        assert_eq!(b.curriculum.promoted_at_steps, vec![100, 200]);
        let tail_b = run(&mut b, 300, 70, false);
        assert_eq!(tail_a, tail_b);
        assert!(env(5, 0).load_state(&saved).unwrap_err().contains("12 environments"));
        assert!(env(5, 0).load_state(b"garbage").is_err());
    }

    /// In a sequence the time to go runs through the rest of it: at the reference's start it is the
    /// reference's total time, it is never below the direct time to the goal at rest (more
    /// constraints), and each step's reward is minus it.
    #[test]
    fn sequence_time_to_go_runs_through_the_remaining_waypoints() {
        let sim_cfg = sim::SimConfig { randomization: sim::Randomization::off(), ..Default::default() };
        let lim = &pmm::PmmConfig::default();
        let mut cfg = TaskConfig { seed: 9, goal_world: [1.0, -2.0, 3.0], ..Default::default() };
        cfg.waypoints = crate::WaypointsConfig { share: 1.0, count_max: 4, radius_m: 1.0 };
        cfg.start.goal_heading_range_rad = 3.0;
        cfg.start.moving_share = 1.0;
        cfg.start.speed_max_mps = 3.0;
        cfg.reward = time_to_go_only();
        let n = 10;
        let mut e = QuadEnv::new(n, &cfg, &sim_cfg, lim).unwrap();
        e.curriculum.stage = 2; // ±10 m between waypoints
        let mut obs = vec![0f32; n * OBS_DIM];
        e.reset_all(&mut obs);
        for (i, (s, q)) in e.slots.iter().zip(&e.quads).enumerate() {
            let Reference::Trajectory(t) = &s.reference else { panic!("slot {i}: no trajectory") };
            let at_start = s.sequence_time_to_go_s(q.state.pos_world, q.state.vel_world, &e.cfg, &e.limits).unwrap();
            assert!((at_start - t.total_time_s()).abs() < 1e-3 * t.total_time_s(), "slot {i}: {at_start} vs {t:?}");
            let direct = time_to_go_s(q.state.pos_world, q.state.vel_world, e.cfg.goal_world, &e.limits);
            assert!(at_start > direct + 1e-3, "slot {i}: through the waypoints {at_start} s, direct {direct} s");
        }
        let mut out = StepBuffers::new(n, OBS_DIM);
        let mut checked = 0;
        for k in 0..5 {
            e.step(&actions(n, k, false), &mut out);
            for (i, (s, q)) in e.slots.iter().zip(&e.quads).enumerate() {
                let direct = time_to_go_s(q.state.pos_world, q.state.vel_world, s.goal(&e.cfg), &e.limits);
                let want =
                    s.sequence_time_to_go_s(q.state.pos_world, q.state.vel_world, &e.cfg, &e.limits).unwrap_or(direct);
                assert!((out.reward[i] as f64 + want).abs() < 1e-4 * want, "env {i}: {} vs −{want}", out.reward[i]);
                if s.waypoints.len() > s.index + 1 {
                    assert!(want > direct, "env {i}: the rest of the sequence is missing");
                    checked += 1;
                }
            }
        }
        assert!(checked > 20, "{checked}");
    }

    /// Approached from rest along the plan's passing direction, a waypoint that the plan passes fast
    /// does not get farther in time as the vehicle nears it: the time to go may pass it slower than
    /// the plan does (the least over five passing speeds, so it may rise by a little between two
    /// samples; 0.1 s allowed). Held at the plan's passing velocity it rose by 0.2 s from 2 m to
    /// 1.1 m here (one must back off to pass at 12 m/s), and PPO trained on it stopped short.
    #[test]
    fn sequence_time_to_go_does_not_rise_as_a_slow_vehicle_nears_a_waypoint() {
        let sim_cfg = sim::SimConfig { randomization: sim::Randomization::off(), ..Default::default() };
        let lim = &pmm::PmmConfig::default();
        let mut cfg = TaskConfig { seed: 4, ..Default::default() };
        cfg.waypoints = crate::WaypointsConfig { share: 1.0, count_max: 3, radius_m: 1.0 };
        cfg.start.goal_heading_range_rad = 3.0;
        cfg.reward = time_to_go_only();
        let n = 16;
        let mut e = QuadEnv::new(n, &cfg, &sim_cfg, lim).unwrap();
        e.curriculum.stage = 3;
        let mut obs = vec![0f32; n * OBS_DIM];
        e.reset_all(&mut obs);
        let mut fast = 0;
        for (i, s) in e.slots.iter().enumerate() {
            let Reference::Trajectory(t) = &s.reference else { continue };
            let pass = crate::obs::turn_to_goal(t.waypoint_velocities()[1], -s.goal_yaw_rad(&e.cfg));
            let speed = (pass[0] * pass[0] + pass[1] * pass[1] + pass[2] * pass[2]).sqrt();
            if speed < 8.0 {
                continue;
            }
            fast += 1;
            let wp = s.goal(&e.cfg);
            let at = |d: f64| {
                let p = std::array::from_fn(|k| wp[k] - d * pass[k] / speed);
                s.sequence_time_to_go_s(p, [0.0; 3], &e.cfg, &e.limits).unwrap()
            };
            let times: Vec<f64> = [5.0, 4.0, 3.0, 2.0, 1.5, 1.1].map(at).to_vec();
            assert!(times.windows(2).all(|w| w[1] <= w[0] + 0.1), "env {i}, pass at {speed:.1} m/s: {times:?}");
        }
        assert!(fast >= 3, "{fast} sequences pass their first waypoint at 8 m/s or more");
    }

    #[test]
    fn sequences_switch_within_the_radius_observe_the_next_waypoint_and_replan_through_the_rest() {
        // Every episode is a sequence of 3 waypoints 1 m apart per axis at most (stage 0) and
        // switches within 3 m: with ±1 m starts, the first step switches.
        let sim_cfg = sim::SimConfig { randomization: sim::Randomization::off(), ..Default::default() };
        let lim = &pmm::PmmConfig::default();
        let mut cfg = TaskConfig { seed: 6, ..Default::default() };
        cfg.waypoints = crate::WaypointsConfig { share: 1.0, count_max: 3, radius_m: 3.0 };
        let n = 12;
        let mut e = QuadEnv::new(n, &cfg, &sim_cfg, lim).unwrap();
        let mut obs = vec![0f32; n * OBS_DIM];
        e.reset_all(&mut obs);
        let mut lengths = std::collections::BTreeSet::new();
        for (i, s) in e.slots.iter().enumerate() {
            lengths.insert(s.waypoints.len());
            assert!((2..=3).contains(&s.waypoints.len()) && s.index == 0);
            assert_eq!(*s.waypoints.last().unwrap(), [0.0; 3]);
            // The start is within ±1 m of the first waypoint; the observation shows the next one.
            let o = &obs[i * OBS_DIM..(i + 1) * OBS_DIM];
            for k in 0..3 {
                assert!((s.start_pos_world[k] - s.waypoints[0][k]).abs() <= 1.0);
                let want = (s.waypoints[1][k] - s.waypoints[0][k]) as f32;
                assert!((o[23 + k] - want).abs() < 1e-6, "slot {i}: {:?}", &o[23..27]);
            }
            assert_eq!(o[26], 1.0);
            // The reference runs through every waypoint to the goal at rest.
            assert!(matches!(s.reference, Reference::Trajectory(_)));
            let end = s.reference_world(&e.cfg, 1e3);
            assert!(end.0.iter().chain(&end.1).all(|x| x.abs() < 1e-6), "{end:?}");
        }
        assert_eq!(lengths.len(), 2, "both lengths drawn: {lengths:?}");
        let mut out = StepBuffers::new(n, OBS_DIM);
        e.step(&[0f32; 12 * ACT_DIM], &mut out);
        for (i, (s, q)) in e.slots.iter().zip(&e.quads).enumerate() {
            assert_eq!(s.index, 1, "slot {i} did not switch");
            assert_eq!(s.ref_start_step, 1);
            // The new reference starts at the present state and ends at the goal at rest.
            let (p0, v0) = s.reference_world(&e.cfg, 0.0);
            for k in 0..3 {
                assert!((p0[k] - q.state.pos_world[k]).abs() < 1e-9);
                assert!((v0[k] - q.state.vel_world[k]).abs() < 1e-9);
                assert!(s.reference_world(&e.cfg, 1e3).0[k].abs() < 1e-6);
            }
            // The observation is relative to the new goal, with the next waypoint if there is one.
            let o = &out.obs[i * OBS_DIM..(i + 1) * OBS_DIM];
            let goal = s.goal(&e.cfg);
            for k in 0..3 {
                assert!((o[12 + k] - (q.state.pos_world[k] - goal[k]) as f32).abs() < 1e-5);
            }
            if s.waypoints.len() == 2 {
                assert_eq!(&o[23..27], &[0.0; 4]);
                assert_eq!(s.path_after_goal_m(), 0.0);
            } else {
                assert_eq!(o[26], 1.0);
                assert!(s.path_after_goal_m() > 0.0);
            }
        }
        // A checkpoint carries the sequence and the place in it.
        let saved = e.save_state();
        let mut b = QuadEnv::new(n, &cfg, &sim_cfg, lim).unwrap();
        b.load_state(&saved).unwrap();
        for (x, y) in e.slots.iter().zip(&b.slots) {
            assert_eq!((&x.waypoints, x.index), (&y.waypoints, y.index));
            assert_eq!(x.reference.sample(0.3).p, y.reference.sample(0.3).p);
        }
        // Sequences are off by default, with no extra random draw: single goals observe zeros.
        let mut plain = env(6, 6);
        plain.reset_all(&mut obs);
        assert!(plain.slots.iter().all(|s| s.waypoints.is_empty()));
        assert!(obs[..6 * OBS_DIM].chunks(OBS_DIM).all(|o| o[23..27] == [0.0; 4]));
        for (field, set) in [
            ("task.waypoints.share", (|c: &mut TaskConfig| c.waypoints.share = 1.5) as fn(&mut TaskConfig)),
            ("task.waypoints.count_max", |c| c.waypoints.count_max = 1),
            ("task.waypoints.radius_m", |c| c.waypoints.radius_m = f64::NAN),
        ] {
            let mut bad = cfg.clone();
            set(&mut bad);
            assert!(QuadEnv::new(2, &bad, &sim_cfg, lim).err().unwrap().to_string().contains(field), "{field}");
        }
    }

    #[test]
    fn goal_heading_range_draws_a_heading_per_episode_that_observation_and_reward_use() {
        let sim_cfg = sim::SimConfig { randomization: sim::Randomization::off(), ..Default::default() };
        let lim = &pmm::PmmConfig::default();
        let mut cfg = TaskConfig { seed: 3, ..Default::default() };
        cfg.start.goal_heading_range_rad = 1.0;
        let mut e = QuadEnv::new(32, &cfg, &sim_cfg, lim).unwrap();
        let mut obs = vec![0f32; 32 * OBS_DIM];
        e.reset_all(&mut obs);
        let offsets: Vec<f64> = e.slots.iter().map(|s| s.goal_yaw_offset_rad).collect();
        assert!(offsets.iter().all(|o| o.abs() <= 1.0), "{offsets:?}");
        let spread =
            offsets.iter().cloned().fold(f64::MIN, f64::max) - offsets.iter().cloned().fold(f64::MAX, f64::min);
        assert!(spread > 1.0, "goal headings not spread over ±1 rad: {offsets:?}");
        // Observation 18 is the heading relative to this episode's goal heading.
        for (i, (s, q)) in e.slots.iter().zip(&e.quads).enumerate() {
            let want = crate::reward::wrap_pi(q.state.heading_rad() - s.goal_yaw_offset_rad) as f32;
            assert!((obs[i * OBS_DIM + 18] - want).abs() < 1e-5, "slot {i}");
        }
        // The same starts with the goal heading always 0: after one hover step the heading term
        // must differ.
        let mut plain_cfg = cfg.clone();
        plain_cfg.start.goal_heading_range_rad = 0.0;
        let mut plain = QuadEnv::new(32, &plain_cfg, &sim_cfg, lim).unwrap();
        plain.reset_all(&mut obs);
        assert!(plain.slots.iter().all(|s| s.goal_yaw_offset_rad == 0.0));
        // The extra draw comes last, so the starts are those of the run without it.
        for (a, b) in e.slots.iter().zip(&plain.slots) {
            assert_eq!(a.start_pos_world, b.start_pos_world);
        }
        let mut out = StepBuffers::new(32, OBS_DIM);
        e.step(&vec![0f32; 32 * ACT_DIM], &mut out);
        let m: std::collections::HashMap<_, _> = e.take_metrics().into_iter().collect();
        plain.step(&vec![0f32; 32 * ACT_DIM], &mut out);
        let mp: std::collections::HashMap<_, _> = plain.take_metrics().into_iter().collect();
        assert!(m["r_heading"] != mp["r_heading"], "the goal heading did not reach the reward");
        // A checkpoint carries the episode's goal heading.
        let saved = e.save_state();
        let mut b = QuadEnv::new(32, &cfg, &sim_cfg, lim).unwrap();
        b.load_state(&saved).unwrap();
        for (x, y) in e.slots.iter().zip(&b.slots) {
            assert_eq!(x.goal_yaw_offset_rad, y.goal_yaw_offset_rad);
        }
        let mut bad = cfg.clone();
        bad.start.goal_heading_range_rad = f64::NAN;
        let err = QuadEnv::new(2, &bad, &sim_cfg, lim).err().unwrap().to_string();
        assert!(err.contains("goal_heading_range_rad"), "{err}");
    }

    #[test]
    fn invalid_config_is_rejected_naming_the_field() {
        let sim_cfg = sim::SimConfig::default();
        let lim = &pmm::PmmConfig::default();
        let cfg = TaskConfig { bounds_half_extent_m: 10.0, ..Default::default() };
        let e = QuadEnv::new(2, &cfg, &sim_cfg, lim).err().unwrap();
        assert!(e.to_string().contains("bounds_half_extent_m"), "{e}");
        let cfg = TaskConfig { substeps: 0, ..Default::default() };
        assert!(QuadEnv::new(2, &cfg, &sim_cfg, lim).err().unwrap().to_string().contains("substeps"));
        let mut cfg = TaskConfig::default();
        cfg.reward.k_goal = f64::NAN;
        assert!(QuadEnv::new(2, &cfg, &sim_cfg, lim).err().unwrap().to_string().contains("k_goal"));
        assert!(QuadEnv::new(0, &TaskConfig::default(), &sim_cfg, lim).is_err());
    }
}
