//! The body-rate controller: collective thrust and body rates in, motor speed commands out.
//!
//! It plays PX4's role below the policy. Every sim step:
//! 1. rate error `e = ω_des − ω`; integral `∫e dt` (clamped, anti-windup); derivative on the
//!    measurement (`−Δω/dt`, no kick on command steps);
//! 2. desired angular acceleration `α = kp ⊙ e + ki ⊙ ∫e − kd ⊙ ω̇_meas` and torque
//!    `τ = J α + ω × J ω` (gains are per unit inertia, i.e. the torque gains are `kp·J` etc., as in
//!    the MRS controller; the gyroscopic term cancels the rigid body's own coupling);
//! 3. collective `F = m · thrust_mps2`;
//! 4. allocation by the exact inverse of the mixing matrix (its columns are orthogonal):
//!    `f_i = F/4 + s_x,i τx/(4 l/√2) + s_y,i τy/(4 l/√2) + s_z,i τz/(4κ)` with
//!    `s_x = (1, −1, −1, 1)`, `s_y = (−1, −1, 1, 1)`, `s_z = (1, −1, 1, −1)`;
//! 5. saturation into `[f_min, f_max] = c_f [Ω_min², Ω_max²]` with thrust priority: the roll/pitch
//!    differential is scaled down (direction kept) if its spread exceeds `f_max − f_min`; the
//!    collective `F/4` is clamped into the range and lowered if the differential does not fit above
//!    it, but never raised: at the bottom the differential is scaled down instead; yaw is then
//!    scaled by the largest factor in [0, 1] that fits around the collective. The vehicle never
//!    gets more thrust than commanded;
//! 6. `Ω_des = sqrt(f/c_f)`, then a lead on the motor lag: with `motor_lag_target_s = T > 0` the
//!    command is `Ω_c = Ω + (Ω_des − Ω) k_mot / T`, which turns the motor's first-order lag
//!    `k_mot` into an effective `T` (until the command saturates). It uses the measured motor
//!    speeds (ESC RPM telemetry on a real vehicle) so that it stays right when `k_mot` is
//!    randomised; its gain uses the model's `k_mot`.
//!
//! The model (mass, inertia, arm, κ, c_f, k_mot, limits) is the controller's belief: the nominal
//! vehicle by default, so under domain randomisation it does not know the sampled values
//! (`use_true_params = true` gives it the true ones instead). The motor commands are finally
//! clamped by the simulator to the true vehicle's limits.
//!
//! Tuning (a300, k_mot = 0.05 s): with the lead `T = 0.01 s` the rate loop is
//! `α = kp e` through a 10 ms lag, `T s² + s + kp = 0`; kp = 40 /s gives ωn ≈ 63 rad/s, ζ ≈ 0.8,
//! a 2 rad/s roll step settles within 5 % in 53 ms with 1.7 % overshoot (test
//! `rate_step_settles_within_100_ms`, example `rate_step`, docs/SIM.md).

use crate::lanes::{is_set, M, V};
use crate::{invalid, SimError, State, VehicleParams};
use serde::{Deserialize, Serialize};

/// Collective thrust and body rates: the command the policy gives.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Ctbr {
    /// Mass-normalised collective thrust along +z body [m/s²] (hover: g).
    pub thrust_mps2: f64,
    /// Desired body rates (roll, pitch, yaw about body x, y, z) [rad/s].
    pub rates_body_rad_s: [f64; 3],
}

impl Ctbr {
    /// Thrust `g`, zero rates.
    pub fn hover(params: &VehicleParams) -> Self {
        Self { thrust_mps2: params.gravity_mps2, rates_body_rad_s: [0.0; 3] }
    }
}

/// Gains and options of the rate controller (the `[sim.rate_controller]` table).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RateControllerConfig {
    /// Proportional gain per unit inertia, per body axis [1/s] (torque gain = kp · J).
    pub kp_per_s: [f64; 3],
    /// Integral gain per unit inertia [1/s²].
    pub ki_per_s2: [f64; 3],
    /// Derivative gain per unit inertia (on the measured rate) [-].
    pub kd: [f64; 3],
    /// Clamp on each axis's integral of the rate error [rad].
    pub integral_limit_rad: [f64; 3],
    /// Target effective motor time constant of the lead compensation [s]; 0 turns it off.
    /// Ignored when not below the model's motor time constant.
    pub motor_lag_target_s: f64,
    /// Add the gyroscopic feed-forward `ω × Jω` to the torque.
    pub gyro_feedforward: bool,
    /// Give the controller the true (randomised) parameters instead of the nominal ones.
    pub use_true_params: bool,
}

impl Default for RateControllerConfig {
    fn default() -> Self {
        Self {
            kp_per_s: [40.0, 40.0, 20.0],
            ki_per_s2: [0.0; 3],
            kd: [0.0; 3],
            integral_limit_rad: [0.5; 3],
            motor_lag_target_s: 0.01,
            gyro_feedforward: true,
            use_true_params: false,
        }
    }
}

impl RateControllerConfig {
    /// Checks every value; the error names the field.
    pub fn validate(&self) -> Result<(), SimError> {
        let arrays: [(&str, &[f64; 3]); 4] = [
            ("sim.rate_controller.kp_per_s", &self.kp_per_s),
            ("sim.rate_controller.ki_per_s2", &self.ki_per_s2),
            ("sim.rate_controller.kd", &self.kd),
            ("sim.rate_controller.integral_limit_rad", &self.integral_limit_rad),
        ];
        for (name, a) in arrays {
            for (i, v) in a.iter().enumerate() {
                if !(v.is_finite() && *v >= 0.0) {
                    return Err(invalid(format!("{name}[{i}]"), format!("must be finite and >= 0, got {v}")));
                }
            }
        }
        let t = self.motor_lag_target_s;
        if !(t.is_finite() && t >= 0.0) {
            return Err(invalid("sim.rate_controller.motor_lag_target_s", format!("must be finite and >= 0, got {t}")));
        }
        Ok(())
    }
}

/// The controller's memory (cleared at every reset).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RateControllerState {
    /// Integral of the rate error per body axis [rad].
    pub integral_rad: [f64; 3],
    /// Body rates at the previous call [rad/s] (for the derivative term).
    pub prev_omega_body: [f64; 3],
    /// Whether `prev_omega_body` holds a value (false right after a reset).
    pub has_prev: bool,
}

/// Rate controller: gains, the vehicle model it believes in, and its memory.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RateController {
    /// Gains and options.
    pub config: RateControllerConfig,
    /// The vehicle parameters the controller uses (nominal unless `use_true_params`).
    pub model: VehicleParams,
    /// Integrator and derivative memory.
    pub state: RateControllerState,
}

const SX: [f64; 4] = [1.0, -1.0, -1.0, 1.0];
const SY: [f64; 4] = [-1.0, -1.0, 1.0, 1.0];
const SZ: [f64; 4] = [1.0, -1.0, 1.0, -1.0];

/// Per-motor thrusts [N] for collective `thrust_n` [N] and body torque `torque_nm` [N m], inside
/// `[f_min, f_max]`, with thrust priority: torque demands may lower the collective but never raise
/// it (see the module docs).
#[inline(always)]
pub fn allocate(thrust_n: f64, torque_nm: &[f64; 3], arm_m: f64, kappa_m: f64, f_min: f64, f_max: f64) -> [f64; 4] {
    let inv4a = std::f64::consts::SQRT_2 / (4.0 * arm_m);
    let inv4k = 1.0 / (4.0 * kappa_m);
    let v = |x: f64| V([x]);
    let f = allocate_lanes(v(thrust_n), &torque_nm.map(v), v(inv4a), v(inv4k), v(f_min), v(f_max), v(f_max - f_min));
    f.map(|x| x.0[0])
}

/// [`allocate`] for `L` vehicles, with `inv4a = √2/(4l)`, `inv4k = 1/(4κ)` and
/// `range = f_max − f_min` precomputed. Branches are lane selects; each lane does exactly the
/// scalar arithmetic.
///
/// Thrust priority, per lane:
/// 1. the roll/pitch differential `d` (zero-sum, so `lo ≤ 0 ≤ hi`) is scaled into the range;
/// 2. the collective `c = clamp(F/4, f_min, f_max)`, lowered to `f_max − hi` if the differential
///    does not fit above it (roll/pitch may take thrust at the top);
/// 3. if `c + lo < f_min` the differential is scaled by `(c − f_min)/(−lo)` (the collective is
///    never raised for it: at the bottom, attitude authority gives way);
/// 4. yaw is scaled by the largest `k ∈ [0, 1]` with every `c + d_i + k z_i` in `[f_min, f_max]`.
///
/// So the vehicle never gets more collective thrust than commanded (above `4 f_min`). Why: with an
/// airmode allocation (the collective raised to make room for the torques) a policy learned to
/// hover on zero commanded thrust, lifting with alternating yaw-rate commands (docs/SIM.md,
/// "Allocation").
#[inline(always)]
pub(crate) fn allocate_lanes<const L: usize>(
    thrust_n: V<L>,
    torque_nm: &[V<L>; 3],
    inv4a: V<L>,
    inv4k: V<L>,
    f_min: V<L>,
    f_max: V<L>,
    range: V<L>,
) -> [V<L>; 4] {
    let (tx, ty) = (torque_nm[0] * inv4a, torque_nm[1] * inv4a);
    let mut d = [V::default(); 4];
    for i in 0..4 {
        d[i] = SX[i] * tx + SY[i] * ty;
    }
    let spread = |v: &[V<L>; 4]| {
        let hi = v[0].max(v[1]).max(v[2].max(v[3]));
        let lo = v[0].min(v[1]).min(v[2].min(v[3]));
        (lo, hi)
    };
    let (lo, hi) = spread(&d);
    let wide = (hi - lo).gt(range);
    let s = range / (hi - lo);
    for v in &mut d {
        *v = V::select(wide, *v * s, *v);
    }
    let tz = torque_nm[2] * inv4k;
    let z = [SZ[0] * tz, SZ[1] * tz, SZ[2] * tz, SZ[3] * tz];
    let zero = V::splat(0.0);

    // Thrust priority (see above).
    let (lo, hi) = spread(&d);
    let c_tp = (0.25 * thrust_n).max(f_min).min(f_max).min(f_max - hi);
    let short = f_min.gt(c_tp + lo);
    let s_tp = (c_tp - f_min) / (zero - lo);
    let mut dt = [V::default(); 4];
    for i in 0..4 {
        dt[i] = V::select(short, d[i] * s_tp, d[i]);
    }
    let mut kt = V::splat(1.0);
    for i in 0..4 {
        // z_i > 0 needs c + d_i + k z_i ≤ f_max; z_i < 0 needs c + d_i + k z_i ≥ f_min.
        let up = (f_max - c_tp - dt[i]) / z[i];
        let down = (f_min - c_tp - dt[i]) / z[i];
        kt = V::select(z[i].gt(zero), kt.min(up), kt);
        kt = V::select(zero.gt(z[i]), kt.min(down), kt);
    }
    let kt = kt.max(zero);

    let mut f = [V::default(); 4];
    for i in 0..4 {
        f[i] = (c_tp + dt[i] + kt * z[i]).max(f_min).min(f_max);
    }
    f
}

/// What [`RateController::motor_commands`] needs of the gains and the model, precomputed once
/// per call for `L` controllers (lane `l` = vehicle `l`).
#[derive(Debug, Clone, Copy)]
pub(crate) struct CtrlConsts<const L: usize> {
    kp: [V<L>; 3],
    ki: [V<L>; 3],
    kd: [V<L>; 3],
    integral_limit: [V<L>; 3],
    gyro_ff: M<L>,
    inertia: [V<L>; 3],
    mass: V<L>,
    inv4a: V<L>,
    inv4k: V<L>,
    f_min: V<L>,
    f_max: V<L>,
    range: V<L>,
    inv_cf: V<L>,
    lead: V<L>,
    lo: V<L>,
    hi: V<L>,
}

impl<const L: usize> Default for CtrlConsts<L> {
    fn default() -> Self {
        let z = V::default();
        Self {
            kp: [z; 3],
            ki: [z; 3],
            kd: [z; 3],
            integral_limit: [z; 3],
            gyro_ff: [0; L],
            inertia: [z; 3],
            mass: z,
            inv4a: z,
            inv4k: z,
            f_min: z,
            f_max: z,
            range: z,
            inv_cf: z,
            lead: z,
            lo: z,
            hi: z,
        }
    }
}

impl<const L: usize> CtrlConsts<L> {
    /// Fills lane `l` from controller `c` (the arithmetic of the original per-call code).
    #[inline(always)]
    pub(crate) fn set_lane(&mut self, l: usize, c: &RateController) {
        let g = &c.config;
        let m = &c.model;
        for i in 0..3 {
            self.kp[i].0[l] = g.kp_per_s[i];
            self.ki[i].0[l] = g.ki_per_s2[i];
            self.kd[i].0[l] = g.kd[i];
            self.integral_limit[i].0[l] = g.integral_limit_rad[i];
            self.inertia[i].0[l] = m.inertia_kg_m2[i];
        }
        self.gyro_ff[l] = if g.gyro_feedforward { !0 } else { 0 };
        self.mass.0[l] = m.mass_kg;
        self.inv4a.0[l] = std::f64::consts::SQRT_2 / (4.0 * m.arm_length_m);
        self.inv4k.0[l] = 1.0 / (4.0 * m.torque_coeff_m);
        let cf = m.thrust_coeff_n_per_rad_s2;
        let (lo, hi) = (m.motor_speed_min_rad_s, m.motor_speed_max_rad_s);
        let (f_min, f_max) = (cf * lo * lo, cf * hi * hi);
        self.f_min.0[l] = f_min;
        self.f_max.0[l] = f_max;
        self.range.0[l] = f_max - f_min;
        self.inv_cf.0[l] = 1.0 / cf;
        let t = g.motor_lag_target_s;
        self.lead.0[l] = if t > 0.0 && t < m.motor_time_constant_s { m.motor_time_constant_s / t } else { 1.0 };
        self.lo.0[l] = lo;
        self.hi.0[l] = hi;
    }
}

/// The controller memory of `L` vehicles.
#[derive(Debug, Clone, Copy)]
pub(crate) struct CtrlMemory<const L: usize> {
    pub(crate) integral: [V<L>; 3],
    pub(crate) prev_omega: [V<L>; 3],
    pub(crate) has_prev: M<L>,
}

impl<const L: usize> Default for CtrlMemory<L> {
    fn default() -> Self {
        Self { integral: [V::default(); 3], prev_omega: [V::default(); 3], has_prev: [0; L] }
    }
}

impl<const L: usize> CtrlMemory<L> {
    #[inline(always)]
    pub(crate) fn set_lane(&mut self, l: usize, s: &RateControllerState) {
        for i in 0..3 {
            self.integral[i].0[l] = s.integral_rad[i];
            self.prev_omega[i].0[l] = s.prev_omega_body[i];
        }
        self.has_prev[l] = if s.has_prev { !0 } else { 0 };
    }

    #[inline(always)]
    pub(crate) fn lane(&self, l: usize) -> RateControllerState {
        RateControllerState {
            integral_rad: [0, 1, 2].map(|i| self.integral[i].0[l]),
            prev_omega_body: [0, 1, 2].map(|i| self.prev_omega[i].0[l]),
            has_prev: is_set(&self.has_prev, l),
        }
    }

    /// Lane-wise `if m { a } else { b }`.
    #[inline(always)]
    pub(crate) fn select(m: M<L>, a: &Self, b: &Self) -> Self {
        let mut h = [0; L];
        for l in 0..L {
            h[l] = (a.has_prev[l] & m[l]) | (b.has_prev[l] & !m[l]);
        }
        let mut r = Self { integral: b.integral, prev_omega: b.prev_omega, has_prev: h };
        for i in 0..3 {
            r.integral[i] = V::select(m, a.integral[i], b.integral[i]);
            r.prev_omega[i] = V::select(m, a.prev_omega[i], b.prev_omega[i]);
        }
        r
    }
}

/// The controller for `L` vehicles: motor speed commands [rad/s] and the memory after the step,
/// from commands `thrust_mps2`, `rates` (already checked finite), body rates `omega` and motor
/// speeds `motor` [rad/s]. `inv_dt = 1/dt_s`. Each lane does exactly the arithmetic of
/// [`RateController::motor_commands`].
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(crate) fn motor_commands_lanes<const L: usize>(
    k: &CtrlConsts<L>,
    mem: &CtrlMemory<L>,
    thrust_mps2: V<L>,
    rates: &[V<L>; 3],
    omega: &[V<L>; 3],
    motor: &[V<L>; 4],
    dt_s: f64,
    inv_dt: f64,
) -> ([V<L>; 4], CtrlMemory<L>) {
    let w = omega;
    let j = &k.inertia;
    let mut integral = [V::default(); 3];
    let mut tau = [V::default(); 3];
    for i in 0..3 {
        let e = rates[i] - w[i];
        let lim = k.integral_limit[i];
        integral[i] = (mem.integral[i] + e * dt_s).max(-lim).min(lim);
        let dw = V::select(mem.has_prev, (w[i] - mem.prev_omega[i]) * inv_dt, V::splat(0.0));
        let alpha = k.kp[i] * e + k.ki[i] * integral[i] - k.kd[i] * dw;
        tau[i] = j[i] * alpha;
    }
    let h = [j[0] * w[0], j[1] * w[1], j[2] * w[2]];
    let tau = [
        V::select(k.gyro_ff, tau[0] + (w[1] * h[2] - w[2] * h[1]), tau[0]),
        V::select(k.gyro_ff, tau[1] + (w[2] * h[0] - w[0] * h[2]), tau[1]),
        V::select(k.gyro_ff, tau[2] + (w[0] * h[1] - w[1] * h[0]), tau[2]),
    ];
    let f = allocate_lanes(k.mass * thrust_mps2, &tau, k.inv4a, k.inv4k, k.f_min, k.f_max, k.range);
    let mut out = [V::default(); 4];
    for i in 0..4 {
        let des = (f[i] * k.inv_cf).sqrt();
        let o = motor[i];
        out[i] = (o + (des - o) * k.lead).max(k.lo).min(k.hi);
    }
    (out, CtrlMemory { integral, prev_omega: *w, has_prev: [!0; L] })
}

/// The checks of a CTBR command that precede any arithmetic.
#[inline(always)]
pub(crate) fn check_ctbr(cmd: &Ctbr) -> Result<(), SimError> {
    if !cmd.thrust_mps2.is_finite() {
        return Err(SimError::NonFinite { field: "ctbr.thrust_mps2" });
    }
    if !cmd.rates_body_rad_s.iter().all(|r| r.is_finite()) {
        return Err(SimError::NonFinite { field: "ctbr.rates_body_rad_s" });
    }
    Ok(())
}

impl RateController {
    /// A controller with gains `config` believing in `model`, memory cleared.
    pub fn new(config: RateControllerConfig, model: VehicleParams) -> Self {
        Self { config, model, state: RateControllerState::default() }
    }

    /// Clears the integrator and derivative memory.
    pub fn reset(&mut self) {
        self.state = RateControllerState::default();
    }

    /// Motor speed commands [rad/s] for one sim step of `dt_s` [s] from the current state.
    /// A non-finite command gives an error and leaves the memory unchanged.
    #[inline]
    pub fn motor_commands(&mut self, cmd: &Ctbr, s: &State, dt_s: f64) -> Result<[f64; 4], SimError> {
        check_ctbr(cmd)?;
        let mut k = CtrlConsts::<1>::default();
        k.set_lane(0, self);
        let mut mem = CtrlMemory::<1>::default();
        mem.set_lane(0, &self.state);
        let v = |x: f64| V([x]);
        let (out, mem) = motor_commands_lanes(
            &k,
            &mem,
            v(cmd.thrust_mps2),
            &cmd.rates_body_rad_s.map(v),
            &s.omega_body.map(v),
            &s.motor_speed_rad_s.map(v),
            dt_s,
            1.0 / dt_s,
        );
        self.state = mem.lane(0);
        Ok(out.map(|x| x.0[0]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::torque_from_thrusts;

    #[test]
    fn allocation_inverts_mixing_when_feasible() {
        let p = VehicleParams::a300();
        let (fmin, fmax) = p.motor_thrust_range_n();
        let tau = [0.3, -0.2, 0.02];
        let f = allocate(12.0, &tau, p.arm_length_m, p.torque_coeff_m, fmin, fmax);
        let back = torque_from_thrusts(&f, p.arm_length_m, p.torque_coeff_m);
        for i in 0..3 {
            assert!((back[i] - tau[i]).abs() < 1e-12, "{i}: {back:?}");
        }
        assert!((f.iter().sum::<f64>() - 12.0).abs() < 1e-12);
    }

    #[test]
    fn saturation_keeps_roll_pitch_then_yaw() {
        let p = VehicleParams::a300();
        let (fmin, fmax) = p.motor_thrust_range_n();
        let (a, k) = (p.arm_length_m, p.torque_coeff_m);
        // Huge yaw demand at moderate roll: roll kept exactly, yaw reduced, all within limits.
        let tau = [0.5, 0.0, 5.0];
        let f = allocate(12.0, &tau, a, k, fmin, fmax);
        let back = torque_from_thrusts(&f, a, k);
        assert!((back[0] - 0.5).abs() < 1e-9, "{back:?}");
        assert!(back[1].abs() < 1e-9);
        assert!(back[2] > 0.0 && back[2] < 5.0);
        assert!(f.iter().all(|x| *x >= fmin - 1e-12 && *x <= fmax + 1e-12));
        // Impossible roll: direction kept, magnitude scaled.
        let f = allocate(20.0, &[100.0, 50.0, 0.0], a, k, fmin, fmax);
        let back = torque_from_thrusts(&f, a, k);
        assert!((back[0] / back[1] - 2.0).abs() < 1e-9, "{back:?}");
    }

    #[test]
    fn thrust_priority_never_adds_collective_thrust() {
        let p = VehicleParams::a300();
        let (fmin, fmax) = p.motor_thrust_range_n();
        let (a, k) = (p.arm_length_m, p.torque_coeff_m);
        let sum = |f: &[f64; 4]| f.iter().sum::<f64>();
        // Zero thrust with a large yaw demand: every motor stays at f_min (an allocator that raised
        // the collective to pay for the yaw let a policy lift on yaw-rate commands alone).
        let tau = [0.0, 0.0, 0.5];
        let tp = allocate(0.0, &tau, a, k, fmin, fmax);
        assert!(tp.iter().all(|f| (f - fmin).abs() < 1e-12), "{tp:?}");
        // Low thrust with roll, pitch and yaw demands: never more than commanded, all in range.
        for (t, tau) in [(3.0, [0.3, -0.2, 0.2]), (8.0, [1.0, 0.5, 0.3]), (12.0, [0.2, 0.1, 2.0])] {
            let f = allocate(t, &tau, a, k, fmin, fmax);
            assert!(sum(&f) <= t + 1e-9, "{t}: {f:?}");
            assert!(f.iter().all(|x| *x >= fmin - 1e-12 && *x <= fmax + 1e-12), "{f:?}");
            let back = torque_from_thrusts(&f, a, k);
            // Directions of roll/pitch kept (scaled, not rotated); yaw not reversed.
            assert!((back[0] * tau[1] - back[1] * tau[0]).abs() < 1e-9, "{back:?}");
            assert!(back[2] * tau[2] >= 0.0);
        }
        // Moderate thrust, feasible torques: the exact inverse.
        let tau = [0.3, -0.2, 0.02];
        let f = allocate(12.0, &tau, a, k, fmin, fmax);
        let back = torque_from_thrusts(&f, a, k);
        assert!((0..3).all(|i| (back[i] - tau[i]).abs() < 1e-12), "{back:?}");
        // Full thrust with a roll demand: roll is kept, the collective gives way.
        let f = allocate(4.0 * fmax, &[0.5, 0.0, 0.0], a, k, fmin, fmax);
        let back = torque_from_thrusts(&f, a, k);
        assert!((back[0] - 0.5).abs() < 1e-9, "{back:?}");
        assert!(sum(&f) < 4.0 * fmax);
    }

    #[test]
    fn hover_command_gives_hover_speed() {
        let p = VehicleParams::a300();
        let mut c = RateController::new(RateControllerConfig::default(), p);
        let s = State::hover_at([0.0; 3], &p);
        let o = c.motor_commands(&Ctbr::hover(&p), &s, 0.001).unwrap();
        for x in o {
            assert!((x - p.hover_motor_speed_rad_s()).abs() < 1e-9, "{o:?}");
        }
        let bad = Ctbr { thrust_mps2: f64::NAN, ..Ctbr::hover(&p) };
        assert_eq!(c.motor_commands(&bad, &s, 0.001), Err(SimError::NonFinite { field: "ctbr.thrust_mps2" }));
    }

    #[test]
    fn config_validation_names_field() {
        let mut c = RateControllerConfig::default();
        c.kd[1] = -1.0;
        assert!(c.validate().unwrap_err().to_string().contains("kd[1]"));
    }
}
