//! Controllers behind one interface: the NMPC tracking a PMM plan, and the learned policy flying
//! waypoint to waypoint.

use crate::tasks::FlightTask;
use crate::EvalError;
use sim::{Ctbr, State, VehicleParams};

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
pub struct NmpcController {
    nmpc: mpc::Nmpc,
    limits: pmm::Limits,
    pmm_cfg: pmm::PmmConfig,
    plan: Option<pmm::Trajectory>,
    yaw_rad: f64,
}

impl NmpcController {
    /// `limits`: the PMM limits of the plan (lower `max_vel_mps` for the paper's reduced-velocity
    /// variant); `model`: what the NMPC believes (see [`mpc_model_for`]).
    pub fn new(cfg: &mpc::MpcConfig, model: mpc::MpcModel, limits: pmm::Limits, pmm_cfg: pmm::PmmConfig) -> Result<Self, EvalError> {
        Ok(Self { nmpc: mpc::Nmpc::new(cfg, model)?, limits, pmm_cfg, plan: None, yaw_rad: 0.0 })
    }

}

fn ref_point(plan: Option<&pmm::Trajectory>, yaw_rad: f64, t: f64) -> mpc::RefPoint {
    let s = plan.map(|p| p.sample(t)).unwrap_or_default();
    mpc::RefPoint { pos_world: s.p, vel_world: s.v, acc_world: s.a, yaw_rad }
}

impl Controller for NmpcController {
    fn name(&self) -> &str {
        "nmpc"
    }

    fn reset(&mut self, task: &FlightTask, _state: &State) -> Result<(), EvalError> {
        let plan = pmm::plan(&task.points(), task.start.velocity, [0.0; 3], &self.limits, &self.pmm_cfg)?;
        self.plan = Some(plan);
        self.yaw_rad = task.goal.heading;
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
        let (plan, yaw) = (&self.plan, self.yaw_rad);
        let f = |t: f64| ref_point(plan.as_ref(), yaw, t);
        let out = self.nmpc.control(&x, &f, t_s);
        Ctbr { thrust_mps2: out.thrust_mps2, rates_body_rad_s: out.rates_body_rad_s }
    }

    fn reference(&self, t_s: f64) -> Option<pmm::Sample> {
        self.plan.as_ref().map(|p| p.sample(t_s))
    }

    fn solve_stats(&self) -> Option<mpc::SolveStats> {
        Some(self.nmpc.stats())
    }
}

/// The learned policy: observes the current target waypoint as its goal and switches to the next
/// one when within `switch_radius_m` (the last is the task's goal, never switched away from).
pub struct PolicyController {
    policy: std::sync::Arc<nn::GaussianPolicy>,
    action_map: task::ActionMap,
    switch_radius_m: f64,
    goals: Vec<[f64; 3]>,
    goal_yaw_rad: f64,
    index: usize,
    prev_action: [f64; 4],
    obs: [f32; task::OBS_DIM],
    act: [f32; task::ACT_DIM],
}

impl PolicyController {
    pub fn new(policy: std::sync::Arc<nn::GaussianPolicy>, action_map: task::ActionMap, switch_radius_m: f64) -> Result<Self, EvalError> {
        if policy.obs_dim() != task::OBS_DIM || policy.act_dim() != task::ACT_DIM {
            return Err(EvalError::Policy(format!(
                "policy maps {} observations to {} actions; the task needs {} → {}",
                policy.obs_dim(),
                policy.act_dim(),
                task::OBS_DIM,
                task::ACT_DIM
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
            obs: [0.0; task::OBS_DIM],
            act: [0.0; task::ACT_DIM],
        })
    }

    /// The waypoint the policy is flying to.
    pub fn current_goal(&self) -> [f64; 3] {
        self.goals[self.index]
    }
}

impl Controller for PolicyController {
    fn name(&self) -> &str {
        "policy"
    }

    fn reset(&mut self, task: &FlightTask, _state: &State) -> Result<(), EvalError> {
        self.goals = task.points()[1..].to_vec();
        self.goal_yaw_rad = task.goal.heading;
        self.index = 0;
        self.prev_action = [0.0; 4];
        Ok(())
    }

    fn control(&mut self, _t_s: f64, state: &State) -> Ctbr {
        let p = state.pos_world;
        let g = self.goals[self.index];
        let d = ((p[0] - g[0]).powi(2) + (p[1] - g[1]).powi(2) + (p[2] - g[2]).powi(2)).sqrt();
        if d < self.switch_radius_m && self.index + 1 < self.goals.len() {
            self.index += 1;
        }
        task::obs::observe(
            &task::obs::ObsInputs {
                vel_world: state.vel_world,
                quat_body_to_world: state.quat_body_to_world,
                pos_world: p,
                goal_world: self.goals[self.index],
                goal_yaw_rad: self.goal_yaw_rad,
                omega_body: state.omega_body,
                prev_action: self.prev_action,
            },
            &mut self.obs,
        );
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
