//! One vehicle: true parameters, state, rate controller.

use crate::controller::{
    check_ctbr, motor_commands_lanes, Ctbr, CtrlConsts, CtrlMemory, RateController, RateControllerConfig,
};
use crate::dynamics::{lane_error, lane_of, pack, rk4_lanes, rk4_step, unpack, Consts, ConstsN, N_X};
use crate::lanes::{and, is_set, V};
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
        self.step_ctbr_n(cmd, 1, dt_s)
    }

    /// `n` steps with the same command; stops at the first error.
    #[inline]
    pub fn step_ctbr_n(&mut self, cmd: &Ctbr, n: usize, dt_s: f64) -> Result<(), SimError> {
        let mut status = [Ok(())];
        step_ctbr_lanes::<1>(std::slice::from_mut(self), std::slice::from_ref(cmd), n, dt_s, &mut status);
        let [r] = status;
        r
    }
}

/// `n` controller + RK4 steps of `dt_s` [s] for up to `L` vehicles at once, vehicle `l` in lane
/// `l` of [`V`] (structure of arrays; unused lanes repeat vehicle 0 and are discarded).
/// `status[l]` gets vehicle `l`'s result: as [`Quadrotor::step_ctbr_n`], a vehicle stops at its
/// first error with its state, controller memory and last acceleration as after its last good
/// step. Every lane does exactly the arithmetic of the one-vehicle path (`L = 1`), so results are
/// bit-identical whatever `L` and whichever lane a vehicle lands in.
///
/// The constants of the true parameters and of the controller's model (inverse inertia, mixer
/// inverse, `1/c_f`, lead gain, thrust limits, ...) are computed once per call here rather than
/// once per step.
#[inline(always)]
pub(crate) fn step_ctbr_lanes<const L: usize>(
    qs: &mut [Quadrotor],
    cmds: &[Ctbr],
    n: usize,
    dt_s: f64,
    status: &mut [Result<(), SimError>],
) {
    let nv = qs.len();
    debug_assert!(nv >= 1 && nv <= L && cmds.len() == nv && status.len() == nv);
    if n == 0 {
        status.iter_mut().for_each(|s| *s = Ok(()));
        return;
    }
    if !(dt_s.is_finite() && dt_s > 0.0) {
        status.iter_mut().for_each(|s| *s = Err(SimError::NonFinite { field: "dt_s" }));
        return;
    }
    let mut c = ConstsN::<L>::default();
    let mut k = CtrlConsts::<L>::default();
    let mut mem = CtrlMemory::<L>::default();
    let mut x = [V::<L>::default(); N_X];
    let mut accel = [V::<L>::default(); 3];
    let mut thrust = V::<L>::default();
    let mut rates = [V::<L>::default(); 3];
    let mut alive = [!0u64; L];
    for l in 0..L {
        let src = if l < nv { l } else { 0 };
        let q = &qs[src];
        c.set_lane(l, &q.params);
        k.set_lane(l, &q.controller);
        mem.set_lane(l, &q.controller.state);
        let xs = pack(&q.state);
        for i in 0..N_X {
            x[i].0[l] = xs[i];
        }
        for i in 0..3 {
            accel[i].0[l] = q.last_accel_world[i];
            rates[i].0[l] = cmds[src].rates_body_rad_s[i];
        }
        thrust.0[l] = cmds[src].thrust_mps2;
        if l < nv {
            status[l] = check_ctbr(&cmds[l]);
            if status[l].is_err() {
                alive[l] = 0;
            }
        }
    }
    let inv_dt = 1.0 / dt_s;
    let write_back = |qs: &mut [Quadrotor], x: &[V<L>; N_X], mem: &CtrlMemory<L>, accel: &[V<L>; 3]| {
        for (l, q) in qs.iter_mut().enumerate() {
            q.state = unpack(&lane_of(x, l));
            q.controller.state = mem.lane(l);
            q.last_accel_world = [accel[0].0[l], accel[1].0[l], accel[2].0[l]];
        }
    };

    // Fast path: all `n` steps without per-step checks or selects, then one check. It is exact:
    // a component that turns non-finite stays non-finite (every update is `x + h·(…)`, and the
    // quaternion's rescaling maps inf or NaN to inf or NaN), so a finite final state with finite
    // commands throughout means no step failed and the checked loop below would have produced the
    // same bits. Otherwise (rare) the chunk is redone from its start with per-step checks.
    if alive.iter().all(|a| *a != 0) {
        let (mut xf, mut memf, mut accelf) = (x, mem, accel);
        let mut u_all = [!0u64; L];
        for _ in 0..n {
            let omega = [xf[10], xf[11], xf[12]];
            let motor = [xf[13], xf[14], xf[15], xf[16]];
            let (u, mem_new) = motor_commands_lanes(&k, &memf, thrust, &rates, &omega, &motor, dt_s, inv_dt);
            let (y, u_ok, _) = rk4_lanes(&c, &xf, &u, dt_s);
            u_all = and(u_all, u_ok);
            for i in 0..3 {
                accelf[i] = (y[7 + i] - xf[7 + i]) * inv_dt;
            }
            xf = y;
            memf = mem_new;
        }
        let mut fin = u_all;
        for v in &xf {
            fin = and(fin, v.finite());
        }
        if fin.iter().all(|f| *f != 0) {
            write_back(qs, &xf, &memf, &accelf);
            return;
        }
    }

    // Checked path: each lane commits a step only if it succeeded, and stops at its first error.
    for _ in 0..n {
        if alive.iter().all(|a| *a == 0) {
            break;
        }
        let omega = [x[10], x[11], x[12]];
        let motor = [x[13], x[14], x[15], x[16]];
        let (u, mem_new) = motor_commands_lanes(&k, &mem, thrust, &rates, &omega, &motor, dt_s, inv_dt);
        let (y, u_ok, y_ok) = rk4_lanes(&c, &x, &u, dt_s);
        let good = and(alive, and(u_ok, y_ok));
        if good != alive {
            for l in 0..nv {
                if is_set(&alive, l) && !is_set(&good, l) {
                    status[l] = Err(lane_error(is_set(&u_ok, l), &lane_of(&y, l)));
                }
            }
            alive = good;
        }
        for i in 0..3 {
            accel[i] = V::select(good, (y[7 + i] - x[7 + i]) * inv_dt, accel[i]);
        }
        for i in 0..N_X {
            x[i] = V::select(good, y[i], x[i]);
        }
        mem = CtrlMemory::select(good, &mem_new, &mem);
    }
    write_back(qs, &x, &mem, &accel);
}
