//! Controllers behind one interface: the NMPC tracking a PMM plan, the NMPC re-planning its PMM
//! reference at every call, and the learned policy flying waypoint to waypoint.

use crate::tasks::FlightTask;
use crate::EvalError;
use sim::{Ctbr, State, VehicleParams};
pub use task::{PassingFrame, PassingTracker};

/// Something that flies a task: called at the control rate with the true state.
pub trait Controller: Send {
    /// Short name for results (`nmpc`, `policy`).
    fn name(&self) -> &str;
    /// Prepares a flight of `task` from `state` (plans, clears memory).
    fn reset(&mut self, task: &FlightTask, state: &State) -> Result<(), EvalError>;
    /// The command for time `t_s` since the start and the current state.
    fn control(&mut self, t_s: f64, state: &State) -> Ctbr;
    /// The reference the controller tracks at `t_s` (position, velocity), if it has one.
    fn reference(&self, t_s: f64) -> Option<pmm::Sample>;
    /// Solver statistics (controllers that solve an optimisation).
    fn solve_stats(&self) -> Option<mpc::SolveStats> {
        None
    }
}

/// The NMPC's model of a vehicle: mass and drag from its parameters, thrust limits from its
/// motors (90 % of the maximum, leaving room for attitude control), rate limits and the rate
/// loop's time constant from `[mpc.model]`. The thrust limit is deliberately *not* capped at
/// `base.thrust_max_mps2`: the PMM reference jumps to full acceleration at t = 0, the vehicle
/// lags while it tilts, and the catch-up needs the thrust above the PMM's 34.32 m/s² (measured:
/// a 45 m/s² cap raised the line's RMSE from 0.14 m to 1.7 m, the zigzag's to 2.3 m).
pub fn mpc_model_for(vehicle: &VehicleParams, base: &mpc::MpcModel, gravity_mps2: f64) -> mpc::MpcModel {
    let (f_min, f_max) = vehicle.motor_thrust_range_n();
    mpc::MpcModel {
        mass_kg: vehicle.mass_kg,
        drag_body_n_per_mps: vehicle.drag_coeff_body_n_per_mps,
        thrust_min_mps2: (4.0 * f_min / vehicle.mass_kg).max(base.thrust_min_mps2),
        thrust_max_mps2: 0.9 * 4.0 * f_max / vehicle.mass_kg,
        gravity_mps2,
        ..base.clone()
    }
}

/// The paper's baseline: a PMM minimum-time plan through the task's points, tracked by the NMPC.
///
/// Two things are added to the bare PMM plan before the NMPC sees it (docs/EVALUATION.md):
/// - **No long inverted thrust.** The PMM planner bounds only the norm of the thrust acceleration,
///   so a descent may ask for a vertical acceleration below −g, i.e. thrust pointing down (−36 m/s²
///   for 0.6 s on a 20 m drop from rest). The NMPC then flips the vehicle upside down and back,
///   lags the plan by several metres and overshoots the goal: the two failures of the random-task
///   evaluation (r0103, r0106 of seed 1) left the bounds box that way. When the plan asks for more
///   than [`INVERTED_EXCESS_MPS`] of downward speed beyond free fall, and the flight starts at rest,
///   it is slowed uniformly in time, `p(λt)` (velocities × λ, accelerations × λ²), with the largest
///   `λ < 1` that keeps `a_z + g ≥ INVERTED_MARGIN · g` everywhere. Other plans (the paper shapes
///   included) are unchanged (λ = 1). Slowing every plan that asks for any inverted thrust was
///   tried first: it also slowed the semicircle (arrival 4.37 s for a 2.48 s plan) and most random
///   tasks (median time ratio 1.68 instead of 0.92).
/// - **A heading profile** (see [`HeadingProfile`]): from the vehicle's heading at the start to the
///   goal heading, the short way round, instead of the goal heading from t = 0.
pub struct NmpcController {
    nmpc: mpc::Nmpc,
    limits: pmm::Limits,
    pmm_cfg: pmm::PmmConfig,
    plan: Option<pmm::Trajectory>,
    heading: HeadingProfile,
    /// Time scale of the plan (1 = as planned; < 1 slows it, see the type's docs).
    time_scale: f64,
}

/// Lowest vertical thrust acceleration the NMPC's reference may ask for, as a fraction of g
/// (dimensionless): `a_z + g ≥ INVERTED_MARGIN · g` keeps the reference thrust pointing up.
pub const INVERTED_MARGIN: f64 = 0.1;

/// Downward speed (m/s) beyond free fall that a plan may ask for before it is slowed: the integral
/// `∫ max(0, −(a_z + g)) dt`. Measured on PMM plans: the paper's semicircle (a 5 m climb and descent,
/// tracked with 0.06 m RMSE as planned) asks for 7.8 m/s; the 20 m drop of task r0103 (seed 1),
/// which the NMPC could only follow by flipping over and missed by up to 8.8 m, 15.4 m/s.
pub const INVERTED_EXCESS_MPS: f64 = 10.0;

/// The time scale `λ ∈ (0, 1]` for `plan` (sampled every millisecond): 1 unless the plan asks for
/// more than [`INVERTED_EXCESS_MPS`] of downward speed beyond free fall; then the `λ` that keeps
/// `λ² a_z + g ≥ INVERTED_MARGIN · g` everywhere.
pub fn upright_time_scale(plan: &pmm::Trajectory, g_mps2: f64) -> f64 {
    let total = plan.total_time_s();
    if !(total.is_finite() && total > 0.0) {
        return 1.0;
    }
    let steps = ((total / 1e-3).ceil() as usize).clamp(1, 1_000_000);
    let dt = total / steps as f64;
    let (mut max_down, mut excess): (f64, f64) = (0.0, 0.0);
    for i in 0..=steps {
        let az = plan.sample(dt * i as f64).a[2];
        max_down = max_down.max(-az);
        if i < steps {
            excess += (-(az + g_mps2)).max(0.0) * dt;
        }
    }
    let allowed = (1.0 - INVERTED_MARGIN) * g_mps2;
    if excess > INVERTED_EXCESS_MPS && max_down.is_finite() && max_down > allowed {
        (allowed / max_down).sqrt()
    } else {
        1.0
    }
}

impl NmpcController {
    /// `limits`: the PMM limits of the plan (lower `max_vel_mps` for the paper's reduced-velocity
    /// variant); `model`: what the NMPC believes (see [`mpc_model_for`]).
    pub fn new(
        cfg: &mpc::MpcConfig,
        model: mpc::MpcModel,
        limits: pmm::Limits,
        pmm_cfg: pmm::PmmConfig,
    ) -> Result<Self, EvalError> {
        Ok(Self {
            nmpc: mpc::Nmpc::new(cfg, model)?,
            limits,
            pmm_cfg,
            plan: None,
            heading: HeadingProfile::constant(0.0),
            time_scale: 1.0,
        })
    }

    /// The time scale applied to the current plan (1 = unchanged; see the type's docs).
    pub fn time_scale(&self) -> f64 {
        self.time_scale
    }

    /// The heading the NMPC is asked for at `t_s` (rad).
    pub fn reference_yaw_rad(&self, t_s: f64) -> f64 {
        self.heading.at(t_s)
    }
}

/// The NMPC's reference heading over time: `yaw(t) = yaw_start + Δ·s(t/T)`, with `Δ` the goal
/// heading minus the start heading wrapped to (−π, π] (the short way round), the smoothstep
/// `s(τ) = 3τ² − 2τ³` (zero yaw rate at both ends, peak rate `1.5 Δ/T`) and
/// `T = max(plan duration, 1.5 |Δ| / (½ yaw-rate limit))`: the turn takes the whole plan, and never
/// asks for more than half the NMPC's yaw-rate limit, leaving the rest for tracking.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadingProfile {
    /// Heading at t = 0 (rad).
    pub start_rad: f64,
    /// Signed turn from the start to the goal heading, in (−π, π] (rad).
    pub turn_rad: f64,
    /// Duration of the turn (s); the heading is constant after it.
    pub duration_s: f64,
}

impl HeadingProfile {
    /// A constant heading.
    pub fn constant(yaw_rad: f64) -> Self {
        Self { start_rad: yaw_rad, turn_rad: 0.0, duration_s: 0.0 }
    }

    /// From `start_rad` to `goal_rad` over at least `plan_s`, with a peak yaw rate of at most half
    /// of `yaw_rate_max_rad_s`.
    pub fn new(start_rad: f64, goal_rad: f64, plan_s: f64, yaw_rate_max_rad_s: f64) -> Self {
        let tau = std::f64::consts::TAU;
        let mut turn = (goal_rad - start_rad).rem_euclid(tau);
        if turn > std::f64::consts::PI {
            turn -= tau;
        }
        if !(turn.is_finite() && start_rad.is_finite()) {
            return Self::constant(if goal_rad.is_finite() { goal_rad } else { 0.0 });
        }
        let rate_budget = 0.5 * yaw_rate_max_rad_s.max(1e-3);
        let duration_s = plan_s.max(0.0).max(1.5 * turn.abs() / rate_budget);
        Self { start_rad, turn_rad: turn, duration_s }
    }

    /// The heading at `t_s` (rad; not wrapped, continuous in time).
    pub fn at(&self, t_s: f64) -> f64 {
        if !(self.duration_s > 0.0) || t_s >= self.duration_s {
            return self.start_rad + self.turn_rad;
        }
        let tau = (t_s / self.duration_s).max(0.0);
        self.start_rad + self.turn_rad * tau * tau * (3.0 - 2.0 * tau)
    }
}

/// Heading of the body x axis projected on the world xy plane (rad), from a body→world quaternion
/// `[w, x, y, z]`.
fn yaw_of(q: &[f64; 4]) -> f64 {
    let (w, x, y, z) = (q[0], q[1], q[2], q[3]);
    (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
}

/// The plan at time `t` slowed by `scale` (λ): `p(λt)`, `λ v(λt)`, `λ² a(λt)`.
fn scaled_sample(plan: Option<&pmm::Trajectory>, scale: f64, t: f64) -> pmm::Sample {
    let s = plan.map(|p| p.sample(scale * t)).unwrap_or_default();
    pmm::Sample { p: s.p, v: s.v.map(|v| v * scale), a: s.a.map(|a| a * scale * scale) }
}

fn ref_point(plan: Option<&pmm::Trajectory>, scale: f64, yaw_rad: f64, t: f64) -> mpc::RefPoint {
    let s = scaled_sample(plan, scale, t);
    mpc::RefPoint { pos_world: s.p, vel_world: s.v, acc_world: s.a, yaw_rad }
}

impl Controller for NmpcController {
    fn name(&self) -> &str {
        "nmpc"
    }

    fn reset(&mut self, task: &FlightTask, state: &State) -> Result<(), EvalError> {
        let plan = pmm::plan(&task.points(), task.start.velocity, [0.0; 3], &self.limits, &self.pmm_cfg)?;
        let at_rest = task.start.velocity.iter().all(|v| *v == 0.0);
        self.time_scale = if at_rest { upright_time_scale(&plan, self.limits.g_mps2) } else { 1.0 };
        let yaw_rate_max = self.nmpc.model().rate_max_body_rad_s[2];
        let plan_s = plan.total_time_s() / self.time_scale;
        self.heading = HeadingProfile::new(yaw_of(&state.quat_body_to_world), task.goal.heading, plan_s, yaw_rate_max);
        self.plan = Some(plan);
        self.nmpc.reset();
        Ok(())
    }

    fn control(&mut self, t_s: f64, state: &State) -> Ctbr {
        let x = mpc::MpcState {
            pos_world: state.pos_world,
            quat_body_to_world: state.quat_body_to_world,
            vel_world: state.vel_world,
            omega_body_rad_s: state.omega_body,
        };
        // Disjoint borrows: the reference reads `plan` while `nmpc` is used mutably.
        let (plan, heading, scale) = (&self.plan, self.heading, self.time_scale);
        let f = |t: f64| ref_point(plan.as_ref(), scale, heading.at(t), t);
        let out = self.nmpc.control(&x, &f, t_s);
        Ctbr { thrust_mps2: out.thrust_mps2, rates_body_rad_s: out.rates_body_rad_s }
    }

    fn reference(&self, t_s: f64) -> Option<pmm::Sample> {
        self.plan.as_ref().map(|_| scaled_sample(self.plan.as_ref(), self.time_scale, t_s))
    }

    fn solve_stats(&self) -> Option<mpc::SolveStats> {
        Some(self.nmpc.stats())
    }
}

/// NMPC tracking a PMM reference that is **re-planned from the measured state at every control
/// call** to the goal at rest (the training environment's reference, `pmm::state_to_state`),
/// timed from now, with a heading profile ([`HeadingProfile`]) from the present heading to the goal
/// heading over the new plan. Waypoints are switched as the policy switches them (within
/// `switch_radius_m`).
///
/// **Through waypoints** (more than one left) it follows a plan made at the start or at the last
/// switch, from the vehicle's state then through the remaining waypoints (`pmm::plan`, as the
/// training environment re-plans at a switch): at every call the reference starts at the point of
/// that plan nearest to the vehicle, searched forward from the previous one over
/// [`PATH_SEARCH_S`]; a vehicle farther than [`PATH_DEVIATION_M`] from that point gets a new plan
/// through the remaining waypoints from where it is. A plan re-made at every call must pass
/// exactly through the next waypoint from wherever the vehicle is, and from a state shortly before
/// it the planner finds a plan that overshoots and returns, even from a state on its own optimal
/// plan (docs/PMM.md, "Two solutions"): that expert flew the paper's shapes in 2.14 / 5.02 / 3.12 s (line, zigzag, semicircle;
/// with the planner before its gap-edge candidates, docs/PMM.md), where this one takes
/// 2.14 / 4.10 / 2.62 s and the plan-once [`NmpcController`] 2.04 / 3.93 / 2.28 s.
///
/// Why: [`NmpcController`] tracks one plan timed from the start, so its command depends on the
/// elapsed time as well as the state; this one's command depends on the state (and its warm
/// start, and through waypoints on the state at the last switch) only, like a policy's. That makes
/// it the expert of `aerodash imitate` (its labels are a function of what the policy observes),
/// and a baseline of its own. The upright time scaling of [`NmpcController`] is not applied (a plan
/// from a moving state is not at rest at its start).
pub struct ReplanningNmpc {
    nmpc: mpc::Nmpc,
    limits: pmm::Limits,
    pmm_cfg: pmm::PmmConfig,
    switch_radius_m: f64,
    goals: Vec<[f64; 3]>,
    goal_yaw_rad: f64,
    index: usize,
    /// The latest plan, its start time [s] and heading profile.
    plan: Plan,
    plan_t0_s: f64,
    heading: HeadingProfile,
    /// Through waypoints: the index of the waypoint the followed plan was made for, and the time
    /// on that plan of the point nearest to the vehicle at the last call [s].
    path: Option<(usize, f64)>,
}

/// How far ahead along the followed plan [`ReplanningNmpc`] looks for the point nearest to the
/// vehicle at each call (s of plan time; 2 ms steps). A call covers 10 ms of flight; 0.1 s lets the
/// projection run ahead of the clock where the vehicle is ahead of the plan.
pub const PATH_SEARCH_S: f64 = 0.1;

/// Farthest the vehicle may be from the followed plan's nearest point before [`ReplanningNmpc`]
/// re-plans through the remaining waypoints from where it is (m). The expert's own flights stay
/// within it; a network flown in its place (DAgger) strays farther, and a label that pulls it back
/// to a plan made at the last switch depends on that switch's state, which the network does not
/// observe (docs/IMITATION.md).
pub const PATH_DEVIATION_M: f64 = 1.0;

/// A re-made plan: one segment to the current waypoint at rest, or a trajectory through the
/// remaining waypoints.
#[derive(Debug, Clone)]
enum Plan {
    Segment(pmm::Segment3),
    Trajectory(pmm::Trajectory),
}

impl Plan {
    fn sample(&self, t_s: f64) -> pmm::Sample {
        match self {
            Plan::Segment(s) => s.sample(t_s),
            Plan::Trajectory(t) => t.sample(t_s),
        }
    }

    fn duration_s(&self) -> f64 {
        match self {
            Plan::Segment(s) => s.duration_s(),
            Plan::Trajectory(t) => t.total_time_s(),
        }
    }
}

impl ReplanningNmpc {
    /// `model`: what the NMPC believes (see [`mpc_model_for`]); `limits` and `pmm_cfg`: those of
    /// the plans.
    pub fn new(
        cfg: &mpc::MpcConfig,
        model: mpc::MpcModel,
        limits: pmm::Limits,
        pmm_cfg: &pmm::PmmConfig,
        switch_radius_m: f64,
    ) -> Result<Self, EvalError> {
        Ok(Self {
            nmpc: mpc::Nmpc::new(cfg, model)?,
            limits,
            pmm_cfg: pmm_cfg.clone(),
            switch_radius_m,
            goals: vec![],
            goal_yaw_rad: 0.0,
            index: 0,
            plan: Plan::Segment(pmm::Segment3::default()),
            plan_t0_s: 0.0,
            heading: HeadingProfile::constant(0.0),
            path: None,
        })
    }

    /// The waypoint being flown to.
    pub fn current_goal(&self) -> [f64; 3] {
        self.goals[self.index]
    }

    /// A plan from the present state to the current waypoint at rest, timed from `t_s`.
    fn replan(&mut self, t_s: f64, state: &State) {
        let g = self.goals[self.index];
        // The planner accepts every finite state for validated limits; should it still fail, the
        // previous plan is kept (a diverged state makes the NMPC report `ok = false` anyway).
        if let Ok(seg) = pmm::state_to_state(state.pos_world, state.vel_world, g, &self.limits) {
            self.set_plan(t_s, state, Plan::Segment(seg));
        }
    }

    /// Through waypoints: a plan from the present state through the remaining ones when the
    /// current waypoint is new, else the followed plan's time moved to the point nearest to the
    /// vehicle. False where the planner refuses the state (a start faster than its per-axis speed
    /// limit); the caller then re-plans to the current waypoint.
    fn follow(&mut self, t_s: f64, state: &State) -> bool {
        let p = state.pos_world;
        match self.path {
            Some((index, tau)) if index == self.index => {
                let dist2 = |t: f64| {
                    let q = self.plan.sample(t).p;
                    (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2) + (q[2] - p[2]).powi(2)
                };
                let steps = (PATH_SEARCH_S / 0.002).round() as usize;
                let mut best = (dist2(tau), tau);
                for k in 1..=steps {
                    let t = tau + k as f64 * 0.002;
                    let d = dist2(t);
                    if d < best.0 {
                        best = (d, t);
                    }
                }
                if best.0 <= PATH_DEVIATION_M * PATH_DEVIATION_M {
                    self.path = Some((index, best.1));
                    self.plan_t0_s = t_s - best.1;
                    return true;
                }
                self.path = None;
                self.follow(t_s, state)
            }
            _ => {
                let mut pts = Vec::with_capacity(self.goals.len() - self.index + 1);
                pts.push(p);
                pts.extend_from_slice(&self.goals[self.index..]);
                match pmm::plan(&pts, state.vel_world, [0.0; 3], &self.limits, &self.pmm_cfg) {
                    Ok(tr) => {
                        self.set_plan(t_s, state, Plan::Trajectory(tr));
                        self.path = Some((self.index, 0.0));
                        true
                    }
                    Err(_) => false,
                }
            }
        }
    }

    fn set_plan(&mut self, t_s: f64, state: &State, plan: Plan) {
        self.plan_t0_s = t_s;
        let yaw_rate_max = self.nmpc.model().rate_max_body_rad_s[2];
        self.heading =
            HeadingProfile::new(yaw_of(&state.quat_body_to_world), self.goal_yaw_rad, plan.duration_s(), yaw_rate_max);
        self.plan = plan;
    }
}

impl Controller for ReplanningNmpc {
    fn name(&self) -> &str {
        "nmpc-replan"
    }

    fn reset(&mut self, task: &FlightTask, state: &State) -> Result<(), EvalError> {
        self.goals = task.points()[1..].to_vec();
        self.goal_yaw_rad = task.goal.heading;
        self.index = 0;
        self.path = None;
        self.nmpc.reset();
        self.plan = Plan::Segment(pmm::Segment3::default());
        if !(self.goals.len() > 1 && self.follow(0.0, state)) {
            self.replan(0.0, state);
        }
        Ok(())
    }

    fn control(&mut self, t_s: f64, state: &State) -> Ctbr {
        let p = state.pos_world;
        let g = self.goals[self.index];
        let d = ((p[0] - g[0]).powi(2) + (p[1] - g[1]).powi(2) + (p[2] - g[2]).powi(2)).sqrt();
        if d < self.switch_radius_m && self.index + 1 < self.goals.len() {
            self.index += 1;
        }
        if !(self.index + 1 < self.goals.len() && self.follow(t_s, state)) {
            self.path = None;
            self.replan(t_s, state);
        }
        let x = mpc::MpcState {
            pos_world: state.pos_world,
            quat_body_to_world: state.quat_body_to_world,
            vel_world: state.vel_world,
            omega_body_rad_s: state.omega_body,
        };
        let (plan, t0, heading) = (&self.plan, self.plan_t0_s, self.heading);
        let f = |t: f64| {
            let s = plan.sample(t - t0);
            mpc::RefPoint { pos_world: s.p, vel_world: s.v, acc_world: s.a, yaw_rad: heading.at(t - t0) }
        };
        let out = self.nmpc.control(&x, &f, t_s);
        Ctbr { thrust_mps2: out.thrust_mps2, rates_body_rad_s: out.rates_body_rad_s }
    }

    /// None: a plan re-made from the present state every call has no meaningful tracking error.
    fn reference(&self, _t_s: f64) -> Option<pmm::Sample> {
        None
    }

    fn solve_stats(&self) -> Option<mpc::SolveStats> {
        Some(self.nmpc.stats())
    }
}

/// The passing frame `eval_cfg` asks for (`eval.passing_speed_scale`, `eval.passing_max_turn_rad`,
/// `eval.passing_filter_s`, `eval.passing_hold_s`) with the planner `pmm_cfg` (its own limits);
/// `None` when `eval.passing_speed_scale` is 0.
pub fn passing_frame(eval_cfg: &crate::EvalConfig, pmm_cfg: &pmm::PmmConfig) -> Option<PassingFrame> {
    (eval_cfg.passing_speed_scale > 0.0).then(|| {
        PassingFrame::new(
            eval_cfg.passing_speed_scale,
            eval_cfg.passing_max_turn_rad,
            eval_cfg.passing_filter_s,
            eval_cfg.passing_hold_s,
            pmm_cfg,
        )
    })
}

/// The learned policy: observes the current target waypoint as its goal, and the waypoint after it
/// (observation 23..27), and switches to the next one when within `switch_radius_m` (the last is
/// the task's goal, never switched away from); with a [`PassingFrame`], the legs before the last
/// are observed in that frame.
pub struct PolicyController {
    policy: std::sync::Arc<nn::GaussianPolicy>,
    action_map: task::ActionMap,
    switch_radius_m: f64,
    goals: Vec<[f64; 3]>,
    goal_yaw_rad: f64,
    index: usize,
    prev_action: [f64; 4],
    obs: Vec<f32>,
    act: [f32; task::ACT_DIM],
    start_world: [f64; 3],
    passing: Option<PassingFrame>,
    tracker: PassingTracker,
}

impl PolicyController {
    /// The policy's input and output widths must be the task's ([`task::OBS_DIM`] → [`task::ACT_DIM`]).
    pub fn new(
        policy: std::sync::Arc<nn::GaussianPolicy>,
        action_map: task::ActionMap,
        switch_radius_m: f64,
    ) -> Result<Self, EvalError> {
        let od = task::OBS_DIM;
        if policy.obs_dim() != od || policy.act_dim() != task::ACT_DIM {
            return Err(EvalError::Policy(format!(
                "policy maps {} observations to {} actions; the task needs {} → {}",
                policy.obs_dim(),
                policy.act_dim(),
                od,
                task::ACT_DIM,
            )));
        }
        Ok(Self {
            policy,
            action_map,
            switch_radius_m,
            goals: vec![],
            goal_yaw_rad: 0.0,
            index: 0,
            prev_action: [0.0; 4],
            obs: vec![0.0; od],
            act: [0.0; task::ACT_DIM],
            start_world: [0.0; 3],
            passing: None,
            tracker: PassingTracker::default(),
        })
    }

    /// Flies the legs before the last in `frame` (`None`: never).
    pub fn with_passing_frame(mut self, frame: Option<PassingFrame>) -> Self {
        self.passing = frame;
        self
    }

    /// The waypoint the policy is flying to.
    pub fn current_goal(&self) -> [f64; 3] {
        self.goals[self.index]
    }

    /// Advances the controller's memory to the control call at `t_s` (the waypoint switch) and
    /// returns the observation the policy sees there; [`Controller::control`] is this, the
    /// policy's mean action and [`PolicyController::set_applied_action`] with its sanitised action.
    /// `aerodash imitate` calls the parts itself, to apply another controller's command instead.
    pub fn observe(&mut self, t_s: f64, state: &State) -> &[f32] {
        let p = state.pos_world;
        let g = self.goals[self.index];
        let rel = [p[0] - g[0], p[1] - g[1], p[2] - g[2]];
        let d = (rel[0].powi(2) + rel[1].powi(2) + rel[2].powi(2)).sqrt();
        if d < self.switch_radius_m && self.index + 1 < self.goals.len() {
            self.index += 1;
        }
        let v = state.vel_world;
        let prev = if self.index == 0 { self.start_world } else { self.goals[self.index - 1] };
        let moving = match &self.passing {
            Some(f) => self.tracker.moving_goal(f, t_s, self.index, p, v, prev, &self.goals[self.index..]),
            None => None,
        };
        let (goal_world, vel_world) = match moving {
            Some((g, vp)) => (g, [v[0] - vp[0], v[1] - vp[1], v[2] - vp[2]]),
            None => (self.goals[self.index], v),
        };
        task::obs::observe(
            &task::obs::ObsInputs {
                vel_world,
                quat_body_to_world: state.quat_body_to_world,
                pos_world: p,
                goal_world,
                goal_yaw_rad: self.goal_yaw_rad,
                next_world: self.goals.get(self.index + 1).copied(),
                omega_body: state.omega_body,
                prev_action: self.prev_action,
            },
            &mut self.obs,
        );
        &self.obs
    }

    /// The action (sanitised, in [−1, 1]) applied after the latest [`PolicyController::observe`]:
    /// the next observation's "previous action".
    pub fn set_applied_action(&mut self, applied: [f64; 4]) {
        self.prev_action = applied;
    }

    /// The policy's action map (action ↔ thrust and body rates).
    pub fn action_map(&self) -> &task::ActionMap {
        &self.action_map
    }

    /// The policy.
    pub fn policy(&self) -> &nn::GaussianPolicy {
        &self.policy
    }
}

impl Controller for PolicyController {
    fn name(&self) -> &str {
        "policy"
    }

    fn reset(&mut self, task: &FlightTask, _state: &State) -> Result<(), EvalError> {
        self.start_world = task.points()[0];
        self.goals = task.points()[1..].to_vec();
        self.goal_yaw_rad = task.goal.heading;
        self.index = 0;
        self.prev_action = [0.0; 4];
        self.tracker.reset();
        Ok(())
    }

    fn control(&mut self, t_s: f64, state: &State) -> Ctbr {
        self.observe(t_s, state);
        self.policy.act_deterministic(&self.obs, &mut self.act);
        let raw = self.act.map(|a| a as f64);
        let (thrust, rates, applied) = self.action_map.map(raw);
        self.prev_action = applied;
        Ctbr { thrust_mps2: thrust, rates_body_rad_s: rates }
    }

    fn reference(&self, _t_s: f64) -> Option<pmm::Sample> {
        None
    }
}

#[cfg(test)]
mod nmpc_heading_tests {
    use super::{yaw_of, HeadingProfile};
    use std::f64::consts::PI;

    #[test]
    fn heading_profile_turns_the_short_way_within_the_rate_budget() {
        // From 3.0 rad to −3.0 rad is 0.28 rad the short way (through ±π), not 6 rad.
        let h = HeadingProfile::new(3.0, -3.0, 2.0, 4.0);
        assert!((h.turn_rad - (2.0 * PI - 6.0)).abs() < 1e-12, "turn {}", h.turn_rad);
        assert_eq!(h.at(0.0), 3.0);
        assert!((h.at(2.0) - (3.0 + h.turn_rad)).abs() < 1e-12);
        assert!((h.at(1.0) - (3.0 + 0.5 * h.turn_rad)).abs() < 1e-12, "smoothstep midpoint");
        // A half turn on a short plan is stretched so the peak rate stays at half the limit.
        let h = HeadingProfile::new(-PI + 0.01, 0.0, 0.5, 4.0);
        let mut peak: f64 = 0.0;
        let dt = 1e-3;
        let mut t = 0.0;
        while t < h.duration_s + 0.1 {
            peak = peak.max((h.at(t + dt) - h.at(t)).abs() / dt);
            t += dt;
        }
        assert!(peak <= 2.0 + 1e-6 && peak > 1.9, "peak yaw rate {peak} rad/s");
        assert!((h.at(10.0) - 0.0).abs() < 1e-12, "ends at the goal heading");
        // No turn: constant.
        let h = HeadingProfile::new(0.5, 0.5 + 2.0 * PI, 2.0, 4.0);
        assert!(h.turn_rad.abs() < 1e-12 && (h.at(1.0) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn descents_are_slowed_until_the_thrust_points_up() {
        use super::{scaled_sample, upright_time_scale, INVERTED_MARGIN};
        let (limits, cfg) = (pmm::Limits::default(), pmm::PmmConfig::default());
        let g = limits.g_mps2;
        // The r0103 drop of seed 1: 20 m down and 19 m sideways from rest.
        let plan = pmm::plan(&[[3.5, -19.0, 19.8], [0.0; 3]], [0.0; 3], [0.0; 3], &limits, &cfg).unwrap();
        let raw_min_fz =
            (0..=2000).map(|i| plan.sample(plan.total_time_s() * i as f64 / 2000.0).a[2] + g).fold(f64::MAX, f64::min);
        assert!(raw_min_fz < 0.0, "the plan should ask for inverted thrust, min a_z + g = {raw_min_fz}");
        let lam = upright_time_scale(&plan, g);
        assert!(lam > 0.3 && lam < 1.0, "λ = {lam}");
        let dur = plan.total_time_s() / lam;
        let mut min_fz = f64::MAX;
        for i in 0..=4000 {
            let t = dur * i as f64 / 4000.0;
            min_fz = min_fz.min(scaled_sample(Some(&plan), lam, t).a[2] + g);
        }
        assert!(min_fz >= INVERTED_MARGIN * g - 1e-9, "slowed plan still asks a_z + g = {min_fz}");
        // Still ends at the goal, and at rest.
        let end = scaled_sample(Some(&plan), lam, dur + 0.01);
        assert!(end.p.iter().all(|v| v.abs() < 1e-9) && end.v.iter().all(|v| v.abs() < 1e-9), "{end:?}");
        // A horizontal plan is not touched, nor the paper's semicircle (short inverted phases).
        let flat = pmm::plan(&[[0.0; 3], [40.0, 0.0, 0.0]], [0.0; 3], [0.0; 3], &limits, &cfg).unwrap();
        assert_eq!(upright_time_scale(&flat, g), 1.0);
        let semi = [
            [10.0, 0.0, 0.0],
            [8.6602540378, 4.3301270189, 2.5],
            [5.0, 7.5, 4.3301270189],
            [0.0, 8.6602540378, 5.0],
            [-5.0, 7.5, 4.3301270189],
            [-8.6602540378, 4.3301270189, 2.5],
            [-10.0, 0.0, 0.0],
        ];
        let semi = pmm::plan(&semi, [0.0; 3], [0.0; 3], &limits, &cfg).unwrap();
        assert_eq!(upright_time_scale(&semi, g), 1.0);
    }

    #[test]
    fn yaw_is_read_from_the_quaternion() {
        for yaw in [-3.0, -1.0, 0.0, 0.7, 3.1] {
            let (s, c) = (0.5f64 * yaw).sin_cos();
            assert!((yaw_of(&[c, 0.0, 0.0, s]) - yaw).abs() < 1e-12, "yaw {yaw}");
        }
    }
}

#[cfg(test)]
mod policy_controller_tests {
    use super::{Controller, PassingFrame, PolicyController};
    use std::sync::Arc;

    fn controller(obs_dim: usize) -> Result<PolicyController, crate::EvalError> {
        let actor = nn::Mlp::new(&[obs_dim, 4], nn::Activation::Relu).unwrap();
        let policy = nn::GaussianPolicy { actor, log_std: vec![0.0; 4], obs_norm: nn::RunningNorm::new(obs_dim, 10.0) };
        let map = task::ActionMap::new(&task::ActionConfig::default(), 40.0, 9.81).unwrap();
        PolicyController::new(Arc::new(policy), map, 1.0)
    }

    #[test]
    fn policy_controller_checks_the_width_and_switches_waypoints_within_the_radius() {
        let e = controller(26).err().expect("a 26-wide policy").to_string();
        assert!(e.contains("26 observations"), "{e}");
        let mut c = controller(task::OBS_DIM).unwrap();
        let params = sim::VehicleParams::default();
        // Start 0.2 m / 0.1 m off a waypoint at the origin; the goal is 5 m away.
        let task = crate::tasks::from_waypoints("t", &[[0.2, 0.1, 0.0], [0.0; 3], [5.0, 0.0, 0.0]]).unwrap();
        let mut s = sim::State::hover_at([0.2, 0.1, 0.0], &params);
        c.reset(&task, &s).unwrap();
        // 5.2 m from waypoint 0: no switch; the observed position error is to waypoint 0.
        s.pos_world = [5.2, 0.1, 0.0];
        let o = c.observe(0.0, &s).to_vec();
        assert_eq!(c.current_goal(), [0.0; 3]);
        // The next waypoint (the goal) is observed relative to the current one.
        assert_eq!(&o[23..27], &[5.0f32, 0.0, 0.0, 1.0]);
        let _ = c.control(0.0, &s);
        // 0.2 m from waypoint 0, within its 1 m switch radius: switches to the goal and observes it.
        s.pos_world = [0.2, 0.1, 0.0];
        let o = c.observe(0.01, &s).to_vec();
        assert_eq!(c.current_goal(), [5.0, 0.0, 0.0]);
        assert_eq!(&o[12..15], &[-4.8f32, 0.1, 0.0]);
        // The goal is the last: no next waypoint.
        assert_eq!(&o[23..27], &[0.0f32; 4]);
        // The last waypoint is never switched away from; a reset starts at waypoint 0 again.
        let _ = c.control(0.02, &sim::State::hover_at([5.0, 0.0, 0.0], &params));
        assert_eq!(c.current_goal(), [5.0, 0.0, 0.0]);
        c.reset(&task, &s).unwrap();
        assert_eq!(c.current_goal(), [0.0; 3]);
    }

    fn frame(max_turn_rad: f64) -> PassingFrame {
        let cfg = crate::EvalConfig { passing_max_turn_rad: max_turn_rad, ..Default::default() };
        super::passing_frame(&cfg, &pmm::PmmConfig::default()).expect("on by default")
    }

    #[test]
    fn passing_frame_moves_the_goal_back_along_the_passing_velocity_on_straight_legs_only() {
        let f = frame(std::f64::consts::FRAC_PI_4);
        // At rest at the origin, a waypoint 10 m ahead on a straight line to a goal 20 m away.
        let (g, vp) = f.moving_goal([0.0; 3], [0.0; 3], [0.0; 3], &[[10.0, 0.0, 0.0], [20.0, 0.0, 0.0]]).unwrap();
        assert!(vp[0] > 5.0 && vp[1].abs() < 1e-6 && vp[2].abs() < 1e-6, "{vp:?}");
        // The moving goal lies behind the waypoint by v_p·τ, with τ the PMM time to the waypoint at v_p.
        let tau = pmm::segment_scanned([0.0; 3], [0.0; 3], [10.0, 0.0, 0.0], vp, &f.limits, &f.pmm_cfg.ltd())
            .unwrap()
            .duration_s();
        assert!((g[0] - (10.0 - vp[0] * tau)).abs() < 1e-9 && g[0] < 10.0, "{g:?}");
        // The same speed scaled by `speed_scale` of the plan's own passing velocity.
        let limits = pmm::Limits::default();
        let plan = pmm::plan(&[[0.0; 3], [10.0, 0.0, 0.0], [20.0, 0.0, 0.0]], [0.0; 3], [0.0; 3], &limits, &f.pmm_cfg)
            .unwrap();
        assert!((vp[0] - 0.9 * plan.waypoint_velocities()[1][0]).abs() < 1e-9);
        // A right-angle turn at the waypoint: no frame (fly to the waypoint itself) unless allowed.
        let turn = [[10.0, 0.0, 0.0], [10.0, 10.0, 0.0]];
        assert!(f.moving_goal([0.0; 3], [0.0; 3], [0.0; 3], &turn).is_none());
        assert!(frame(std::f64::consts::PI).moving_goal([0.0; 3], [0.0; 3], [0.0; 3], &turn).is_some());
        // The last waypoint (the goal): no frame.
        assert!(f.moving_goal([0.0; 3], [0.0; 3], [0.0; 3], &[[10.0, 0.0, 0.0]]).is_none());
        // Off when the scale is 0.
        let off = crate::EvalConfig { passing_speed_scale: 0.0, ..Default::default() };
        assert!(super::passing_frame(&off, &pmm::PmmConfig::default()).is_none());
    }

    #[test]
    fn policy_controller_observes_straight_legs_in_the_passing_frame_and_single_goals_as_without_it() {
        let params = sim::VehicleParams::default();
        let s = sim::State::hover_at([0.0; 3], &params);
        let observe = |points: &[[f64; 3]], with: bool| {
            let mut c = controller(task::OBS_DIM).unwrap().with_passing_frame(with.then(|| frame(0.5)));
            let task = crate::tasks::from_waypoints("t", points).unwrap();
            c.reset(&task, &s).unwrap();
            c.observe(0.0, &s).to_vec()
        };
        // A single goal: the same observation, bit for bit.
        let single = [[0.0; 3], [8.0, -3.0, 2.0]];
        assert_eq!(observe(&single, true), observe(&single, false));
        // A straight line through a waypoint: the observed velocity is −v_p (the vehicle is at
        // rest, the frame moves forward) and the goal is the moving one, behind the waypoint
        // (here behind the start too: v_p·τ is longer than the 10 m to the waypoint).
        let line = [[0.0; 3], [10.0, 0.0, 0.0], [20.0, 0.0, 0.0]];
        let (with, without) = (observe(&line, true), observe(&line, false));
        assert_eq!(&without[0..3], &[0.0f32; 3]);
        assert!(with[0] < -5.0, "{:?}", &with[0..3]);
        assert_eq!(without[12], -10.0);
        let (g, vp) = frame(0.5).moving_goal([0.0; 3], [0.0; 3], [0.0; 3], &line[1..]).unwrap();
        assert_eq!((with[0], with[12]), (-vp[0] as f32, -g[0] as f32));
        assert!(g[0] < 10.0, "{g:?}");
        // A sharp turn at the waypoint (90° > 0.5 rad): flown to the waypoint itself.
        let turn = [[0.0; 3], [10.0, 0.0, 0.0], [10.0, 10.0, 0.0]];
        assert_eq!(observe(&turn, true), observe(&turn, false));
    }

    #[test]
    fn passing_frame_settings_out_of_range_are_refused_naming_the_field() {
        for (scale, turn, field) in [
            (-0.1, 0.5, "eval.passing_speed_scale"),
            (f64::NAN, 0.5, "eval.passing_speed_scale"),
            (0.9, 4.0, "eval.passing_max_turn_rad"),
            (0.9, f64::INFINITY, "eval.passing_max_turn_rad"),
        ] {
            let cfg =
                crate::EvalConfig { passing_speed_scale: scale, passing_max_turn_rad: turn, ..Default::default() };
            let e = cfg.validate().expect_err("out of range").to_string();
            assert!(e.contains(field), "{e}");
        }
        assert!(crate::EvalConfig { passing_speed_scale: 0.0, ..Default::default() }.validate().is_ok());
    }
}
