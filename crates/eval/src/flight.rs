//! Flying one task in the simulator and judging it (definitions in docs/EVALUATION.md).

use crate::controller::Controller;
use crate::tasks::FlightTask;
use crate::{EvalConfig, EvalError};
use serde::Serialize;
use sim::{Quadrotor, State, VehicleParams};

/// One logged control step.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct LogRow {
    /// Time since the start of the flight [s].
    pub t_s: f64,
    /// Simulator state at `t_s`.
    pub state: State,
    /// Reference position [m, world frame] (NaN when the controller has none).
    pub ref_pos_world: [f64; 3],
    /// Reference velocity [m/s, world frame] (NaN when the controller has none).
    pub ref_vel_world: [f64; 3],
    /// Commanded collective thrust applied from this step on [m/s², mass-normalised].
    pub thrust_mps2: f64,
    /// Commanded body rates applied from this step on [rad/s, body frame].
    pub rates_body_rad_s: [f64; 3],
}

/// The judged outcome of one flight (one entry of RESULTS.json).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FlightResult {
    /// The task's id.
    pub id: String,
    /// Arrived, never out of bounds, no simulator error, settled at the goal over the last
    /// `eval.settle_window_s`, and ended within `eval.heading_tolerance_rad` of the goal heading.
    pub success: bool,
    /// First time within `eval.arrival_radius_m` of the final goal [s].
    pub arrival_time_s: Option<f64>,
    /// The PMM planner's minimum time for the same start, waypoints and goal [s].
    pub pmm_time_s: f64,
    /// `arrival_time_s / pmm_time_s`.
    pub time_ratio: Option<f64>,
    /// Top speed [m/s].
    pub max_speed_mps: f64,
    /// Distance from the goal at the end of the flight [m].
    pub final_position_error_m: f64,
    /// |heading − goal heading| at the end of the flight, wrapped to [0, π] [rad] (heading: the
    /// twist about world z, as in the task's observation, `sim::state::heading_rad`).
    pub final_heading_error_rad: f64,
    /// Left the box around the task's points (grown by `eval.bounds_margin_m`), or the simulation failed.
    pub out_of_bounds: bool,
    /// RMSE of the position to the controller's reference over the flight [m] (null without one).
    pub rmse_to_reference_m: Option<f64>,
    /// Flight duration simulated [s].
    pub duration_s: f64,
    /// First time within each of `eval.approach_radii_m` of the final goal (in that order).
    pub approach: Vec<Approach>,
    /// Per waypoint between the start and the goal (in order; empty for a single goal): how
    /// close the flight came to it.
    pub waypoints: Vec<WaypointPass>,
    /// Simulator or controller error that ended the flight (null if none).
    pub error: Option<String>,
}

/// The closest approach of a flight to one waypoint: the least distance from the waypoint to the
/// flown path over the whole flight, the path taken as straight between control steps.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct WaypointPass {
    /// Least distance [m].
    pub closest_m: f64,
    /// Time of the closest approach [s].
    pub time_s: f64,
    /// Speed there [m/s] (interpolated between the control steps).
    pub speed_mps: f64,
}

impl WaypointPass {
    /// No approach yet.
    pub(crate) fn none() -> Self {
        Self { closest_m: f64::INFINITY, time_s: f64::NAN, speed_mps: f64::NAN }
    }

    /// Takes the step from `a` (at `t_s`) to `b` (`dt_s` later) into account for the waypoint `w`;
    /// `speeds_mps` are the speeds at `a` and at `b`.
    pub(crate) fn update(&mut self, w: [f64; 3], a: [f64; 3], b: [f64; 3], t_s: f64, dt_s: f64, speeds_mps: [f64; 2]) {
        let ab = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let aw = [w[0] - a[0], w[1] - a[1], w[2] - a[2]];
        let len2 = ab[0] * ab[0] + ab[1] * ab[1] + ab[2] * ab[2];
        let u = if len2 > 0.0 { ((aw[0] * ab[0] + aw[1] * ab[1] + aw[2] * ab[2]) / len2).clamp(0.0, 1.0) } else { 0.0 };
        let d = dist([a[0] + u * ab[0], a[1] + u * ab[1], a[2] + u * ab[2]], w);
        if d < self.closest_m {
            *self = Self {
                closest_m: d,
                time_s: t_s + u * dt_s,
                speed_mps: speeds_mps[0] + u * (speeds_mps[1] - speeds_mps[0]),
            };
        }
    }
}

/// When a flight first came within one approach radius of its final goal.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Approach {
    /// The approach radius [m].
    pub radius_m: f64,
    /// First time within `radius_m` [s] (null if never).
    pub time_s: Option<f64>,
    /// `time_s / pmm_time_s` (null if never).
    pub time_ratio: Option<f64>,
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

fn norm(a: [f64; 3]) -> f64 {
    dist(a, [0.0; 3])
}

/// The PMM minimum time of a task with the given limits (rest at the goal).
pub fn pmm_time(task: &FlightTask, limits: &pmm::Limits, pmm_cfg: &pmm::PmmConfig) -> Result<f64, EvalError> {
    Ok(pmm::plan(&task.points(), task.start.velocity, [0.0; 3], limits, pmm_cfg)?.total_time_s())
}

/// How a flight is simulated.
pub struct FlightSetup<'a> {
    /// The true vehicle (possibly randomised).
    pub vehicle: VehicleParams,
    /// Simulator settings (step, integrator, rate controller).
    pub sim_cfg: &'a sim::SimConfig,
    /// Evaluation settings (duration, radii, bounds).
    pub eval_cfg: &'a EvalConfig,
    /// Simulator steps per control step.
    pub substeps: usize,
    /// PMM minimum time of the task [s] (sets the duration and the time ratio).
    pub pmm_time_s: f64,
}

/// Flies `task` with `controller`; returns the judged result and, when `record`, the log.
pub fn fly(
    task: &FlightTask,
    controller: &mut dyn Controller,
    setup: &FlightSetup,
    record: bool,
) -> (FlightResult, Vec<LogRow>) {
    let e = setup.eval_cfg;
    let dt = setup.sim_cfg.dt_s;
    let control_dt = dt * setup.substeps as f64;
    let duration = e.time_factor * setup.pmm_time_s + e.time_margin_s;
    let steps = (duration / control_dt).ceil() as usize;
    let goal = task.goal.position;
    let mut result = FlightResult {
        id: task.id.clone(),
        success: false,
        arrival_time_s: None,
        pmm_time_s: setup.pmm_time_s,
        time_ratio: None,
        max_speed_mps: 0.0,
        final_position_error_m: f64::NAN,
        final_heading_error_rad: f64::NAN,
        out_of_bounds: false,
        rmse_to_reference_m: None,
        duration_s: steps as f64 * control_dt,
        approach: e
            .approach_radii_m
            .iter()
            .map(|&radius_m| Approach { radius_m, time_s: None, time_ratio: None })
            .collect(),
        waypoints: vec![WaypointPass::none(); task.waypoints.len()],
        error: None,
    };
    let mut log = Vec::new();
    let mut state = State::hover_at_yaw(task.start.position, task.start.heading, &setup.vehicle);
    state.vel_world = task.start.velocity;
    let mut quad = match setup.sim_cfg.make_quadrotor(task.start.position) {
        Ok(q) => q,
        Err(err) => {
            result.error = Some(err.to_string());
            return (result, log);
        }
    };
    quad.reset(state, setup.vehicle);
    if let Err(err) = controller.reset(task, &quad.state) {
        result.error = Some(err.to_string());
        return (result, log);
    }
    // Bounds: the box around every point of the task, grown by the margin.
    let pts = task.points();
    let lo = [0, 1, 2].map(|k| pts.iter().map(|p| p[k]).fold(f64::INFINITY, f64::min) - e.bounds_margin_m);
    let hi = [0, 1, 2].map(|k| pts.iter().map(|p| p[k]).fold(f64::NEG_INFINITY, f64::max) + e.bounds_margin_m);
    let settle_steps = (e.settle_window_s / control_dt).round() as usize;
    let mut sq_err = 0.0;
    let mut n_ref = 0usize;
    let mut settled_run = 0usize; // consecutive control steps within the settle limits
    let mut arrival_step = None;
    for k in 0..steps {
        let t = k as f64 * control_dt;
        let cmd = controller.control(t, &quad.state);
        let (pos_before, speed_before) = (quad.state.pos_world, norm(quad.state.vel_world));
        if record {
            let r = controller.reference(t);
            log.push(LogRow {
                t_s: t,
                state: quad.state,
                ref_pos_world: r.map(|s| s.p).unwrap_or([f64::NAN; 3]),
                ref_vel_world: r.map(|s| s.v).unwrap_or([f64::NAN; 3]),
                thrust_mps2: cmd.thrust_mps2,
                rates_body_rad_s: cmd.rates_body_rad_s,
            });
        }
        if let Err(err) = step_n(&mut quad, &cmd, setup.substeps, dt) {
            result.error = Some(err.to_string());
            result.out_of_bounds = true;
            break;
        }
        let s = &quad.state;
        let t1 = t + control_dt;
        let speed = norm(s.vel_world);
        result.max_speed_mps = result.max_speed_mps.max(speed);
        for (pass, w) in result.waypoints.iter_mut().zip(&task.waypoints) {
            pass.update(*w, pos_before, s.pos_world, t, control_dt, [speed_before, speed]);
        }
        let d = dist(s.pos_world, goal);
        if arrival_step.is_none() && d <= e.arrival_radius_m {
            arrival_step = Some(k);
            result.arrival_time_s = Some(t1);
        }
        for a in result.approach.iter_mut().filter(|a| a.time_s.is_none() && d <= a.radius_m) {
            a.time_s = Some(t1);
        }
        if (0..3).any(|i| s.pos_world[i] < lo[i] || s.pos_world[i] > hi[i]) {
            result.out_of_bounds = true;
        }
        if let Some(r) = controller.reference(t1) {
            sq_err += dist(s.pos_world, r.p).powi(2);
            n_ref += 1;
        }
        if d <= e.settle_radius_m && speed < e.settle_speed_mps {
            settled_run += 1;
        } else {
            settled_run = 0;
        }
        result.final_position_error_m = d;
        result.final_heading_error_rad = task::reward::wrap_pi(s.heading_rad() - task.goal.heading).abs();
    }
    if n_ref > 0 {
        result.rmse_to_reference_m = Some((sq_err / n_ref as f64).sqrt());
    }
    let ratio = |t: Option<f64>| t.map(|t| t / setup.pmm_time_s.max(1e-9));
    result.time_ratio = ratio(result.arrival_time_s);
    for a in &mut result.approach {
        a.time_ratio = ratio(a.time_s);
    }
    // Success: arrived, never out of bounds, the whole last `settle_window_s` within the settle
    // radius and under the settle speed, and the final heading within the tolerance.
    result.success = result.error.is_none()
        && result.arrival_time_s.is_some()
        && !result.out_of_bounds
        && settled_run >= settle_steps.max(1)
        && result.final_heading_error_rad <= e.heading_tolerance_rad;
    (result, log)
}

fn step_n(quad: &mut Quadrotor, cmd: &sim::Ctbr, n: usize, dt: f64) -> Result<(), sim::SimError> {
    quad.step_ctbr_n(cmd, n, dt)
}

/// Writes a flight log as CSV: time, flown state, reference and command.
pub fn write_log_csv(path: &std::path::Path, log: &[LogRow]) -> std::io::Result<()> {
    use std::io::Write;
    let mut f = std::io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(f, "t,px,py,pz,qw,qx,qy,qz,vx,vy,vz,wx,wy,wz,ref_px,ref_py,ref_pz,ref_vx,ref_vy,ref_vz,cmd_thrust,cmd_wx,cmd_wy,cmd_wz")?;
    for r in log {
        let s = &r.state;
        let v: Vec<f64> = [r.t_s]
            .iter()
            .chain(&s.pos_world)
            .chain(&s.quat_body_to_world)
            .chain(&s.vel_world)
            .chain(&s.omega_body)
            .chain(&r.ref_pos_world)
            .chain(&r.ref_vel_world)
            .chain(std::iter::once(&r.thrust_mps2))
            .chain(&r.rates_body_rad_s)
            .copied()
            .collect();
        let line: Vec<String> = v.iter().map(|x| format!("{x:.6}")).collect();
        writeln!(f, "{}", line.join(","))?;
    }
    f.flush()
}
