//! One vehicle: true parameters, state, rate controller.

use crate::controller::{Ctbr, RateController, RateControllerConfig};
use crate::dynamics::{pack, rk4_step, unpack, Consts};
use crate::{SimError, State, VehicleParams};
use serde::{Deserialize, Serialize};

/// One simulated quadrotor. `Copy` (no heap): cloning is a memcpy of a few hundred bytes, and
/// its serde form holds everything needed to continue it bit for bit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Quadrotor {
    /// The true parameters the dynamics use (possibly randomised).
    pub params: VehicleParams,
    /// The current state.
    pub state: State,
    /// The body-rate controller (gains, its model of the vehicle, its memory).
    pub controller: RateController,
    /// Mean world-frame acceleration over the last step, `(v⁺ − v)/dt` [m/s²] (gravity included:
    /// zero in hover).
    last_accel_world: [f64; 3],
}

impl Quadrotor {
    /// A vehicle with parameters `params`, whose controller (gains `ctrl`) believes in the same
    /// parameters (the nominal model), starting at `state`.
    pub fn new(params: VehicleParams, ctrl: RateControllerConfig, state: State) -> Self {
        Self { params, state, controller: RateController::new(ctrl, params), last_accel_world: [0.0; 3] }
    }

    /// Mean world-frame acceleration over the last step [m/s²].
    pub fn last_accel_world(&self) -> [f64; 3] {
        self.last_accel_world
    }

    /// New state and true parameters for an episode; clears the controller memory and the last
    /// acceleration. The controller's model becomes `params` only if its config has
    /// `use_true_params` (otherwise it keeps the nominal model). No allocation.
    pub fn reset(&mut self, state: State, params: VehicleParams) {
        self.set_params(params);
        self.state = state;
        self.controller.reset();
        self.last_accel_world = [0.0; 3];
    }

    /// Replaces the true parameters (and the controller's model if `use_true_params`), keeping
    /// state and controller memory.
    pub fn set_params(&mut self, params: VehicleParams) {
        self.params = params;
        if self.controller.config.use_true_params {
            self.controller.model = params;
        }
    }

    /// Replaces the controller's model of the vehicle (e.g. a new nominal vehicle).
    pub fn set_controller_model(&mut self, model: VehicleParams) {
        self.controller.model = model;
    }

    /// One RK4 step of `dt_s` [s] with motor speed commands [rad/s] held over it (clamped to the
    /// vehicle's limits). On error the state is unchanged.
    #[inline]
    pub fn step_motor_cmd(&mut self, omega_cmd: [f64; 4], dt_s: f64) -> Result<(), SimError> {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return Err(SimError::NonFinite { field: "dt_s" });
        }
        let c = Consts::new(&self.params);
        let mut x = pack(&self.state);
        let v0 = self.state.vel_world;
        rk4_step(&c, &self.params, &mut x, &omega_cmd, dt_s)?;
        self.state = unpack(&x);
        let inv_dt = 1.0 / dt_s;
        for i in 0..3 {
            self.last_accel_world[i] = (self.state.vel_world[i] - v0[i]) * inv_dt;
        }
        Ok(())
    }

    /// The rate controller for one step, then one RK4 step of `dt_s` [s].
    #[inline]
    pub fn step_ctbr(&mut self, cmd: &Ctbr, dt_s: f64) -> Result<(), SimError> {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return Err(SimError::NonFinite { field: "dt_s" });
        }
        let saved = self.controller.state;
        let u = self.controller.motor_commands(cmd, &self.state, dt_s)?;
        let r = self.step_motor_cmd(u, dt_s);
        if r.is_err() {
            self.controller.state = saved;
        }
        r
    }

    /// `n` steps with the same command; stops at the first error.
    #[inline]
    pub fn step_ctbr_n(&mut self, cmd: &Ctbr, n: usize, dt_s: f64) -> Result<(), SimError> {
        for _ in 0..n {
            self.step_ctbr(cmd, dt_s)?;
        }
        Ok(())
    }
}
