//! The paper's rigid-body and motor dynamics (its eqs 1–3) and one RK4 step.
//!
//! ```text
//! ṗ = v
//! q̇ = ½ q ⊗ [0, ω]
//! v̇ = R(q) (f_T + f_D) / m + [0, 0, −g]        f_T = [0, 0, Σ f_i],  f_D = −D ⊙ (Rᵀ v)
//! ω̇ = J⁻¹ (τ − ω × J ω)
//! Ω̇ = (Ω_c − Ω) / k_mot                        f_i = c_f Ω_i²
//! τ = [ l/√2 (f1 − f2 − f3 + f4),  l/√2 (−f1 − f2 + f3 + f4),  κ (f1 − f2 + f3 − f4) ]
//! ```
//!
//! The torque of a thrust `f` at body position `r` is `r × f e_z = (r_y f, −r_x f, 0)`; matching
//! the map above puts motor 1 at (+x, +y) (front-left), 2 at (+x, −y) (front-right), 3 at
//! (−x, −y) (rear-right), 4 at (−x, +y) (rear-left), each at distance `l` from the centre. Motors
//! 1 and 3 give +z reaction torque, so their propellers spin clockwise seen from above; 2 and 4
//! spin counter-clockwise.
//!
//! The step is classic RK4 on the 17 numbers with the motor command held over the step, then the
//! quaternion is renormalised. Hand-written on `[f64; 17]` arrays rather than nalgebra types: the
//! arrays let the compiler keep everything in registers and vectorise the stage updates, and the
//! derivative avoids building full 3×3 products it does not need.

use crate::lanes::{and, is_set, M, V};
use crate::{SimError, State, VehicleParams};

/// Number of scalars in the integrated state.
pub const N_X: usize = 17;

/// Quantities of [`VehicleParams`] the derivative needs, precomputed once per call, for `L`
/// vehicles at once (lane `l` = vehicle `l`). [`Consts`] is the one-vehicle form.
#[derive(Debug, Clone, Copy, Default)]
pub struct ConstsN<const L: usize> {
    inv_mass: V<L>,
    inertia: [V<L>; 3],
    inv_inertia: [V<L>; 3],
    arm_over_sqrt2: V<L>,
    kappa: V<L>,
    cf: V<L>,
    inv_kmot: V<L>,
    drag: [V<L>; 3],
    gravity: V<L>,
    pub(crate) omega_lo: V<L>,
    pub(crate) omega_hi: V<L>,
}

/// The derivative's constants for one vehicle.
pub type Consts = ConstsN<1>;

impl<const L: usize> ConstsN<L> {
    /// Fills lane `l` from `p` (the same arithmetic as the scalar [`Consts::new`]).
    #[inline(always)]
    pub fn set_lane(&mut self, l: usize, p: &VehicleParams) {
        self.inv_mass.0[l] = 1.0 / p.mass_kg;
        for i in 0..3 {
            self.inertia[i].0[l] = p.inertia_kg_m2[i];
            self.inv_inertia[i].0[l] = 1.0 / p.inertia_kg_m2[i];
            self.drag[i].0[l] = p.drag_coeff_body_n_per_mps[i];
        }
        self.arm_over_sqrt2.0[l] = p.arm_length_m * std::f64::consts::FRAC_1_SQRT_2;
        self.kappa.0[l] = p.torque_coeff_m;
        self.cf.0[l] = p.thrust_coeff_n_per_rad_s2;
        self.inv_kmot.0[l] = 1.0 / p.motor_time_constant_s;
        self.gravity.0[l] = p.gravity_mps2;
        self.omega_lo.0[l] = p.motor_speed_min_rad_s;
        self.omega_hi.0[l] = p.motor_speed_max_rad_s;
    }
}

impl Consts {
    /// Precomputes the derivative's constants.
    #[inline(always)]
    pub fn new(p: &VehicleParams) -> Self {
        let mut c = Self::default();
        c.set_lane(0, p);
        c
    }
}

/// Body torque [N m] of four motor thrusts [N] (the paper's X-frame map).
#[inline(always)]
pub fn torque_from_thrusts(f: &[f64; 4], arm_m: f64, kappa_m: f64) -> [f64; 3] {
    let a = arm_m * std::f64::consts::FRAC_1_SQRT_2;
    [a * (f[0] - f[1] - f[2] + f[3]), a * (-f[0] - f[1] + f[2] + f[3]), kappa_m * (f[0] - f[1] + f[2] - f[3])]
}

/// Packs a [`State`] into the integrator's layout `[p, q, v, ω, Ω]`.
#[inline(always)]
pub fn pack(s: &State) -> [f64; N_X] {
    let mut x = [0.0; N_X];
    x[0..3].copy_from_slice(&s.pos_world);
    x[3..7].copy_from_slice(&s.quat_body_to_world);
    x[7..10].copy_from_slice(&s.vel_world);
    x[10..13].copy_from_slice(&s.omega_body);
    x[13..17].copy_from_slice(&s.motor_speed_rad_s);
    x
}

/// Inverse of [`pack`].
#[inline(always)]
pub fn unpack(x: &[f64; N_X]) -> State {
    State {
        pos_world: [x[0], x[1], x[2]],
        quat_body_to_world: [x[3], x[4], x[5], x[6]],
        vel_world: [x[7], x[8], x[9]],
        omega_body: [x[10], x[11], x[12]],
        motor_speed_rad_s: [x[13], x[14], x[15], x[16]],
    }
}

/// Lane `l` of a packed multi-vehicle state.
#[inline(always)]
pub(crate) fn lane_of<const L: usize>(x: &[V<L>; N_X], l: usize) -> [f64; N_X] {
    let mut y = [0.0; N_X];
    for i in 0..N_X {
        y[i] = x[i].0[l];
    }
    y
}

/// Time derivative of the packed state with motor commands `omega_cmd` [rad/s] (already clamped).
#[inline(always)]
pub fn derivative(c: &Consts, x: &[f64; N_X], omega_cmd: &[f64; 4]) -> [f64; N_X] {
    derivative_lanes(c, &x.map(|v| V([v])), &omega_cmd.map(|v| V([v]))).map(|v| v.0[0])
}

/// [`derivative`] for `L` vehicles at once (each lane does exactly the scalar arithmetic).
#[inline(always)]
pub fn derivative_lanes<const L: usize>(c: &ConstsN<L>, x: &[V<L>; N_X], omega_cmd: &[V<L>; 4]) -> [V<L>; N_X] {
    let [vx, vy, vz] = [x[7], x[8], x[9]];
    let [qw, qx, qy, qz] = [x[3], x[4], x[5], x[6]];
    let [wx, wy, wz] = [x[10], x[11], x[12]];
    let o = [x[13], x[14], x[15], x[16]];
    let f = [c.cf * o[0] * o[0], c.cf * o[1] * o[1], c.cf * o[2] * o[2], c.cf * o[3] * o[3]];
    let thrust = (f[0] + f[1]) + (f[2] + f[3]);

    // Rotation body→world (the stage quaternion is within O(dt⁵) of unit; no normalisation here).
    let r00 = 1.0 - 2.0 * (qy * qy + qz * qz);
    let r01 = 2.0 * (qx * qy - qw * qz);
    let r02 = 2.0 * (qx * qz + qw * qy);
    let r10 = 2.0 * (qx * qy + qw * qz);
    let r11 = 1.0 - 2.0 * (qx * qx + qz * qz);
    let r12 = 2.0 * (qy * qz - qw * qx);
    let r20 = 2.0 * (qx * qz - qw * qy);
    let r21 = 2.0 * (qy * qz + qw * qx);
    let r22 = 1.0 - 2.0 * (qx * qx + qy * qy);
    // Body-frame force: thrust along +z and linear drag on the body-frame velocity.
    let vbx = r00 * vx + r10 * vy + r20 * vz;
    let vby = r01 * vx + r11 * vy + r21 * vz;
    let vbz = r02 * vx + r12 * vy + r22 * vz;
    let fbx = -c.drag[0] * vbx;
    let fby = -c.drag[1] * vby;
    let fbz = thrust - c.drag[2] * vbz;
    let ax = (r00 * fbx + r01 * fby + r02 * fbz) * c.inv_mass;
    let ay = (r10 * fbx + r11 * fby + r12 * fbz) * c.inv_mass;
    let az = (r20 * fbx + r21 * fby + r22 * fbz) * c.inv_mass - c.gravity;

    // q̇ = ½ q ⊗ (0, ω)
    let dqw = 0.5 * (-qx * wx - qy * wy - qz * wz);
    let dqx = 0.5 * (qw * wx + qy * wz - qz * wy);
    let dqy = 0.5 * (qw * wy + qz * wx - qx * wz);
    let dqz = 0.5 * (qw * wz + qx * wy - qy * wx);

    // ω̇ = J⁻¹ (τ − ω × Jω)
    let a = c.arm_over_sqrt2;
    let tx = a * ((f[0] - f[1]) - (f[2] - f[3]));
    let ty = a * ((f[2] + f[3]) - (f[0] + f[1]));
    let tz = c.kappa * ((f[0] - f[1]) + (f[2] - f[3]));
    let [jx, jy, jz] = c.inertia;
    let (hx, hy, hz) = (jx * wx, jy * wy, jz * wz);
    let dwx = (tx - (wy * hz - wz * hy)) * c.inv_inertia[0];
    let dwy = (ty - (wz * hx - wx * hz)) * c.inv_inertia[1];
    let dwz = (tz - (wx * hy - wy * hx)) * c.inv_inertia[2];

    let k = c.inv_kmot;
    [
        vx,
        vy,
        vz,
        dqw,
        dqx,
        dqy,
        dqz,
        ax,
        ay,
        az,
        dwx,
        dwy,
        dwz,
        (omega_cmd[0] - o[0]) * k,
        (omega_cmd[1] - o[1]) * k,
        (omega_cmd[2] - o[2]) * k,
        (omega_cmd[3] - o[3]) * k,
    ]
}

#[inline(always)]
fn axpy<const L: usize>(x: &[V<L>; N_X], h: f64, k: &[V<L>; N_X]) -> [V<L>; N_X] {
    let mut y = [V::default(); N_X];
    for i in 0..N_X {
        y[i] = x[i] + h * k[i];
    }
    y
}

const FIELDS: [&str; 5] = ["pos_world", "quat_body_to_world", "vel_world", "omega_body", "motor_speed_rad_s"];

#[inline(always)]
fn field_of(i: usize) -> &'static str {
    match i {
        0..=2 => FIELDS[0],
        3..=6 => FIELDS[1],
        7..=9 => FIELDS[2],
        10..=12 => FIELDS[3],
        _ => FIELDS[4],
    }
}

/// The error of a failed lane of [`rk4_lanes`]: `u_ok` false → the command, else the first
/// non-finite component of the candidate state `y` (the quaternion if all are finite: zero norm).
#[cold]
pub(crate) fn lane_error(u_ok: bool, y: &[f64; N_X]) -> SimError {
    if !u_ok {
        return SimError::NonFinite { field: "omega_cmd" };
    }
    let bad = y.iter().position(|v| !v.is_finite()).unwrap_or(3);
    SimError::NonFinite { field: field_of(bad) }
}

/// One RK4 step of `dt_s` [s] for `L` vehicles: motor commands clamped to each vehicle's
/// `[Ω_min, Ω_max]`, quaternion renormalised. Returns the candidate state and, per lane, whether
/// the (clamped) command was finite and whether the result is finite with a non-zero quaternion.
/// The caller commits a lane only when both hold. Each lane's arithmetic is exactly that of the
/// one-vehicle [`rk4_step`].
#[inline(always)]
pub(crate) fn rk4_lanes<const L: usize>(
    c: &ConstsN<L>,
    x: &[V<L>; N_X],
    omega_cmd: &[V<L>; 4],
    dt_s: f64,
) -> ([V<L>; N_X], M<L>, M<L>) {
    let mut u = [V::default(); 4];
    let mut u_ok = [!0; L];
    for i in 0..4 {
        u_ok = and(u_ok, omega_cmd[i].finite());
        u[i] = omega_cmd[i].max(c.omega_lo).min(c.omega_hi); // max∘min, not clamp: no panic on unvalidated limits
    }
    let k1 = derivative_lanes(c, x, &u);
    let k2 = derivative_lanes(c, &axpy(x, 0.5 * dt_s, &k1), &u);
    let k3 = derivative_lanes(c, &axpy(x, 0.5 * dt_s, &k2), &u);
    let k4 = derivative_lanes(c, &axpy(x, dt_s, &k3), &u);
    let h6 = dt_s / 6.0;
    let mut y = [V::default(); N_X];
    for i in 0..N_X {
        y[i] = x[i] + h6 * ((k1[i] + k4[i]) + 2.0 * (k2[i] + k3[i]));
    }
    let n2 = y[3] * y[3] + y[4] * y[4] + y[5] * y[5] + y[6] * y[6];
    let inv_n = 1.0 / n2.sqrt();
    for v in &mut y[3..7] {
        *v = *v * inv_n;
    }
    // Branch-free finiteness test over all 17 components (vectorises); the component is located
    // only on failure.
    let mut ok = n2.gt(V::splat(0.0));
    for v in &y {
        ok = and(ok, v.finite());
    }
    (y, u_ok, ok)
}

/// One RK4 step of `dt_s` [s] of the packed state with motor commands `omega_cmd` [rad/s]
/// (clamped here to the vehicle's `[Ω_min, Ω_max]`), quaternion renormalised.
///
/// `p` must be the parameters `c` was made from (kept in the signature for callers' clarity).
/// On a non-finite result `x` is left unchanged and the error names the first bad component.
#[inline(always)]
pub fn rk4_step(
    c: &Consts,
    _p: &VehicleParams,
    x: &mut [f64; N_X],
    omega_cmd: &[f64; 4],
    dt_s: f64,
) -> Result<(), SimError> {
    let (y, u_ok, ok) = rk4_lanes(c, &x.map(|v| V([v])), &omega_cmd.map(|v| V([v])), dt_s);
    let y = lane_of(&y, 0);
    if !(is_set(&u_ok, 0) && is_set(&ok, 0)) {
        return Err(lane_error(is_set(&u_ok, 0), &y));
    }
    *x = y;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn torque_map_hand_values() {
        let l = 0.2_f64;
        let k = 0.01;
        let a = l / 2f64.sqrt();
        // Each motor alone.
        let close = |t: [f64; 3], e: [f64; 3]| (0..3).all(|i| (t[i] - e[i]).abs() < 1e-15);
        let t1 = torque_from_thrusts(&[1.0, 0.0, 0.0, 0.0], l, k);
        assert!(close(t1, [a, -a, k]), "{t1:?}");
        let t2 = torque_from_thrusts(&[0.0, 2.0, 0.0, 0.0], l, k);
        assert!(close(t2, [-2.0 * a, -2.0 * a, -2.0 * k]), "{t2:?}");
        let t3 = torque_from_thrusts(&[0.0, 0.0, 3.0, 0.0], l, k);
        assert!(close(t3, [-3.0 * a, 3.0 * a, 3.0 * k]), "{t3:?}");
        let t4 = torque_from_thrusts(&[0.0, 0.0, 0.0, 4.0], l, k);
        assert!(close(t4, [4.0 * a, 4.0 * a, -4.0 * k]), "{t4:?}");
        // A mixed case by hand: f = [1, 2, 3, 4]: τx = a(1−2−3+4) = 0, τy = a(−1−2+3+4) = 4a,
        // τz = k(1−2+3−4) = −2k.
        let t = torque_from_thrusts(&[1.0, 2.0, 3.0, 4.0], l, k);
        assert!(t[0].abs() < 1e-15 && (t[1] - 4.0 * a).abs() < 1e-15 && (t[2] + 2.0 * k).abs() < 1e-15);
        // The derivative uses the same map: motor 1 alone accelerates ω by τ/J.
        let p = VehicleParams { arm_length_m: l, torque_coeff_m: k, ..VehicleParams::a300() };
        let c = Consts::new(&p);
        let s = State {
            motor_speed_rad_s: [(1.0 / p.thrust_coeff_n_per_rad_s2).sqrt(), 0.0, 0.0, 0.0],
            ..State::default()
        };
        let d = derivative(&c, &pack(&s), &s.motor_speed_rad_s);
        for i in 0..3 {
            assert!((d[10 + i] - t1[i] / p.inertia_kg_m2[i]).abs() < 1e-9, "{i}");
        }
    }

    #[test]
    fn pack_unpack_identity() {
        let s = State {
            pos_world: [1.0, 2.0, 3.0],
            quat_body_to_world: [0.5, 0.5, 0.5, 0.5],
            vel_world: [4.0, 5.0, 6.0],
            omega_body: [7.0, 8.0, 9.0],
            motor_speed_rad_s: [10.0, 11.0, 12.0, 13.0],
        };
        assert_eq!(unpack(&pack(&s)), s);
    }

    #[test]
    fn nan_command_is_rejected_and_state_kept() {
        let p = VehicleParams::a300();
        let c = Consts::new(&p);
        let mut x = pack(&State::hover_at([0.0; 3], &p));
        let before = x;
        let e = rk4_step(&c, &p, &mut x, &[f64::NAN, 0.0, 0.0, 0.0], 0.001).unwrap_err();
        assert_eq!(e, SimError::NonFinite { field: "omega_cmd" });
        assert_eq!(x, before);
        // A state that overflows during the step.
        // A state whose gyroscopic term overflows during the step.
        x[10] = 1e200;
        x[12] = 1e200;
        let before = x;
        let e = rk4_step(&c, &p, &mut x, &[500.0; 4], 0.001).unwrap_err();
        assert!(matches!(e, SimError::NonFinite { .. }), "{e:?}");
        assert_eq!(x, before);
    }
}
