//! The controller's model: a collective-thrust-and-body-rate (CTBR) quadrotor with a first-order
//! rate loop and linear body-frame drag, its RK4 discretisation and the exact Jacobians of it.
//!
//! State `x` (13, [`NX`]): `[p_world (m), q_body_to_world (w, x, y, z), v_world (m/s),
//! ω_body (rad/s)]`. Input `u` (4, [`NU`]): `[c (mass-normalised collective thrust, m/s²),
//! ω_cmd_body (rad/s, 3)]`. World frame z up, gravity `g = (0, 0, −gravity_mps2)`.
//!
//! ```text
//! ṗ = v
//! q̇ = ½ q ⊗ [0, ω]
//! v̇ = R(q) (c e_z − D Rᵀ(q) v / m) + g          D = diag(drag_body_n_per_mps)
//! ω̇ = (ω_cmd − ω) / τ_rate
//! ```
//!
//! `R(q)` is evaluated as the quadratic rotation formula divided by `‖q‖²`, so it is invariant to
//! the scale of `q`: a quaternion that drifts off unit norm inside a QP step cannot create thrust
//! (with the plain quadratic formula, scaling `q` by `s` scales `R` by `s²`, a free thrust
//! direction the optimiser would exploit). `q̇` preserves `‖q‖` exactly; RK4 nearly so, and the
//! NMPC renormalises outside the QP.

use crate::dual::{Dual, Scalar};
use crate::MpcError;
use serde::{Deserialize, Serialize};

/// Number of state components.
pub const NX: usize = 13;
/// Number of input components.
pub const NU: usize = 4;
/// Tangent directions of the Jacobian pass (`NX + NU`).
const ND: usize = NX + NU;

/// What the controller believes about the vehicle.
///
/// Defaults: mass and linear drag from CTU's `lol_nmpc` (1.2 kg, [0.26, 0.28, 0.42] N/(m/s));
/// `rate_time_constant_s` = 0.04 s, between the 0.03 s (lol_nmpc) and 0.05 s (MRS `a300`) motor time
/// constants, which dominate the lag of a well-tuned rate loop; thrust 5–45 m/s² (the public PMM
/// planner plans up to 34.32 m/s², so the tracker keeps ~30 % headroom; the `a300` motors reach
/// ~68 m/s²; the floor of 5 m/s² keeps motor room for attitude torques, which the simulator's
/// default thrust-priority allocator never buys with extra collective, and stays below what a
/// vehicle 30 % lighter than the model needs to hover (0.7 g = 6.9 m/s²): with 1 m/s² the NMPC
/// pitched at minimum thrust without authority (200 random tasks: median time ratio 1.730 instead
/// of 0.956); with 8 m/s² the lightest randomised vehicles could not come down (report: 75 % success);
/// with 5 m/s² both are fine (docs/MPC.md)); body-rate limits [10, 10, 4] rad/s (lol_nmpc uses
/// [6, 6, 3]; the faster roll/pitch limit lets the tracker flip a 2 g thrust vector within ~0.15 s).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MpcModel {
    /// Vehicle mass (kg).
    pub mass_kg: f64,
    /// Linear drag coefficients on the body-frame velocity, per body axis (N/(m/s)).
    pub drag_body_n_per_mps: [f64; 3],
    /// Time constant of the first-order roll- and pitch-rate response to the commanded rates (s).
    pub rate_time_constant_s: f64,
    /// Time constant of the first-order yaw-rate response (s). The yaw torque is a small share of
    /// the roll and pitch torques (`κ` against `l/√2`: 0.0032 m against 0.106 m on the a300), so
    /// the yaw rate follows a step as a saturated, acceleration-limited ramp: +2 rad/s settles in
    /// 830 ms (docs/SIM.md), a first-order lag of ≈ 0.28 s. Modelled as fast as roll and pitch,
    /// the NMPC asked for yaw rates the vehicle reached a second late and overshot the goal
    /// heading by up to 1.4 rad (90 % success on 100 random tasks with random goal headings).
    pub yaw_rate_time_constant_s: f64,
    /// Lowest mass-normalised collective thrust the controller may command (m/s²).
    pub thrust_min_mps2: f64,
    /// Highest mass-normalised collective thrust the controller may command (m/s²).
    pub thrust_max_mps2: f64,
    /// Largest commanded body rate magnitude per body axis (rad/s).
    pub rate_max_body_rad_s: [f64; 3],
    /// Magnitude of gravity, acting along −z of the world frame (m/s²).
    pub gravity_mps2: f64,
}

impl Default for MpcModel {
    fn default() -> Self {
        Self {
            mass_kg: 1.2,
            drag_body_n_per_mps: [0.26, 0.28, 0.42],
            rate_time_constant_s: 0.04,
            yaw_rate_time_constant_s: 0.28,
            thrust_min_mps2: 5.0,
            thrust_max_mps2: 45.0,
            rate_max_body_rad_s: [10.0, 10.0, 4.0],
            gravity_mps2: 9.8066,
        }
    }
}

fn positive(field: &'static str, v: f64) -> Result<(), MpcError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(MpcError::InvalidConfig { field, reason: format!("must be finite and > 0, got {v}") })
    }
}

fn non_negative(field: &'static str, v: f64) -> Result<(), MpcError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(MpcError::InvalidConfig { field, reason: format!("must be finite and >= 0, got {v}") })
    }
}

impl MpcModel {
    /// Checks every parameter; the error names the offending field (`model.<field>`).
    pub fn validate(&self) -> Result<(), MpcError> {
        positive("model.mass_kg", self.mass_kg)?;
        for &d in &self.drag_body_n_per_mps {
            non_negative("model.drag_body_n_per_mps", d)?;
        }
        positive("model.rate_time_constant_s", self.rate_time_constant_s)?;
        positive("model.yaw_rate_time_constant_s", self.yaw_rate_time_constant_s)?;
        non_negative("model.thrust_min_mps2", self.thrust_min_mps2)?;
        positive("model.thrust_max_mps2", self.thrust_max_mps2)?;
        if self.thrust_max_mps2 <= self.thrust_min_mps2 {
            return Err(MpcError::InvalidConfig {
                field: "model.thrust_max_mps2",
                reason: format!("must exceed thrust_min_mps2 ({}), got {}", self.thrust_min_mps2, self.thrust_max_mps2),
            });
        }
        for &r in &self.rate_max_body_rad_s {
            positive("model.rate_max_body_rad_s", r)?;
        }
        positive("model.gravity_mps2", self.gravity_mps2)?;
        Ok(())
    }

    /// Lower input bounds `[c_min, −ω_max]`.
    pub fn input_min(&self) -> [f64; NU] {
        let r = self.rate_max_body_rad_s;
        [self.thrust_min_mps2, -r[0], -r[1], -r[2]]
    }

    /// Upper input bounds `[c_max, ω_max]`.
    pub fn input_max(&self) -> [f64; NU] {
        let r = self.rate_max_body_rad_s;
        [self.thrust_max_mps2, r[0], r[1], r[2]]
    }

    /// Continuous-time dynamics `ẋ = f(x, u)`.
    pub fn derivative<S: Scalar>(&self, x: &[S; NX], u: &[S; NU]) -> [S; NX] {
        let (qw, qx, qy, qz) = (x[3], x[4], x[5], x[6]);
        let (wx, wy, wz) = (x[10], x[11], x[12]);
        let inv_n = S::cst(1.0) / (qw * qw + qx * qx + qy * qy + qz * qz);
        // Rotation body → world, row-major, scaled by 1/‖q‖².
        let r = [
            (qw * qw + qx * qx - qy * qy - qz * qz) * inv_n,
            (qx * qy - qw * qz) * inv_n * 2.0,
            (qx * qz + qw * qy) * inv_n * 2.0,
            (qx * qy + qw * qz) * inv_n * 2.0,
            (qw * qw - qx * qx + qy * qy - qz * qz) * inv_n,
            (qy * qz - qw * qx) * inv_n * 2.0,
            (qx * qz - qw * qy) * inv_n * 2.0,
            (qy * qz + qw * qx) * inv_n * 2.0,
            (qw * qw - qx * qx - qy * qy + qz * qz) * inv_n,
        ];
        let (vx, vy, vz) = (x[7], x[8], x[9]);
        // Body velocity Rᵀ v, then the body-frame specific force c e_z − D v_b / m.
        let inv_m = 1.0 / self.mass_kg;
        let d = self.drag_body_n_per_mps;
        let vb =
            [r[0] * vx + r[3] * vy + r[6] * vz, r[1] * vx + r[4] * vy + r[7] * vz, r[2] * vx + r[5] * vy + r[8] * vz];
        let fb = [vb[0] * (-d[0] * inv_m), vb[1] * (-d[1] * inv_m), u[0] - vb[2] * (d[2] * inv_m)];
        let inv_tau = 1.0 / self.rate_time_constant_s;
        let inv_tau_yaw = 1.0 / self.yaw_rate_time_constant_s;
        [
            vx,
            vy,
            vz,
            (qx * wx + qy * wy + qz * wz) * -0.5,
            (qw * wx + qy * wz - qz * wy) * 0.5,
            (qw * wy - qx * wz + qz * wx) * 0.5,
            (qw * wz + qx * wy - qy * wx) * 0.5,
            r[0] * fb[0] + r[1] * fb[1] + r[2] * fb[2],
            r[3] * fb[0] + r[4] * fb[1] + r[5] * fb[2],
            r[6] * fb[0] + r[7] * fb[1] + r[8] * fb[2] + (-self.gravity_mps2),
            (u[1] - wx) * inv_tau,
            (u[2] - wy) * inv_tau,
            (u[3] - wz) * inv_tau_yaw,
        ]
    }

    /// One classical RK4 step of length `dt_s` with the input held constant.
    pub fn rk4_step<S: Scalar>(&self, x: &[S; NX], u: &[S; NU], dt_s: f64) -> [S; NX] {
        let add = |a: &[S; NX], k: &[S; NX], h: f64| -> [S; NX] { core::array::from_fn(|i| a[i] + k[i] * h) };
        let k1 = self.derivative(x, u);
        let k2 = self.derivative(&add(x, &k1, 0.5 * dt_s), u);
        let k3 = self.derivative(&add(x, &k2, 0.5 * dt_s), u);
        let k4 = self.derivative(&add(x, &k3, dt_s), u);
        let h6 = dt_s / 6.0;
        core::array::from_fn(|i| x[i] + (k1[i] + (k2[i] + k3[i]) * 2.0 + k4[i]) * h6)
    }

    /// The discrete map `f_d`: `substeps` RK4 steps covering `dt_s` in total.
    pub fn discrete_step<S: Scalar>(&self, x: &[S; NX], u: &[S; NU], dt_s: f64, substeps: usize) -> [S; NX] {
        let n = substeps.max(1);
        let h = dt_s / n as f64;
        let mut y = *x;
        for _ in 0..n {
            y = self.rk4_step(&y, u, h);
        }
        y
    }

    /// `f_d(x, u)` and its Jacobians `A = ∂f_d/∂x` (row-major `NX×NX`) and `B = ∂f_d/∂u`
    /// (row-major `NX×NU`), exact to rounding (forward-mode dual numbers through the RK4 steps).
    pub fn discrete_jacobians(
        &self,
        x: &[f64; NX],
        u: &[f64; NU],
        dt_s: f64,
        substeps: usize,
    ) -> ([f64; NX], [[f64; NX]; NX], [[f64; NU]; NX]) {
        let xd: [Dual<ND>; NX] = core::array::from_fn(|i| Dual::var(x[i], i));
        let ud: [Dual<ND>; NU] = core::array::from_fn(|j| Dual::var(u[j], NX + j));
        let y = self.discrete_step(&xd, &ud, dt_s, substeps);
        let f = core::array::from_fn(|i| y[i].v);
        let a = core::array::from_fn(|i| core::array::from_fn(|j| y[i].d[j]));
        let b = core::array::from_fn(|i| core::array::from_fn(|j| y[i].d[NX + j]));
        (f, a, b)
    }
}

/// A full state of the controller's model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MpcState {
    /// Position in the world frame (m).
    pub pos_world: [f64; 3],
    /// Attitude quaternion body → world, `[w, x, y, z]`.
    pub quat_body_to_world: [f64; 4],
    /// Velocity in the world frame (m/s).
    pub vel_world: [f64; 3],
    /// Body angular rates (rad/s).
    pub omega_body_rad_s: [f64; 3],
}

impl MpcState {
    /// At rest at `pos_world`, level, heading along +x.
    pub fn hover_at(pos_world: [f64; 3]) -> Self {
        Self { pos_world, quat_body_to_world: [1.0, 0.0, 0.0, 0.0], vel_world: [0.0; 3], omega_body_rad_s: [0.0; 3] }
    }

    /// The packed state vector `[p, q, v, ω]`.
    pub fn to_array(&self) -> [f64; NX] {
        let (p, q, v, w) = (self.pos_world, self.quat_body_to_world, self.vel_world, self.omega_body_rad_s);
        [p[0], p[1], p[2], q[0], q[1], q[2], q[3], v[0], v[1], v[2], w[0], w[1], w[2]]
    }

    /// From a packed state vector `[p, q, v, ω]`.
    pub fn from_array(x: &[f64; NX]) -> Self {
        Self {
            pos_world: [x[0], x[1], x[2]],
            quat_body_to_world: [x[3], x[4], x[5], x[6]],
            vel_world: [x[7], x[8], x[9]],
            omega_body_rad_s: [x[10], x[11], x[12]],
        }
    }

    /// True when every component is finite.
    pub fn is_finite(&self) -> bool {
        self.to_array().iter().all(|v| v.is_finite())
    }
}

/// Scales the quaternion part of a packed state to unit norm (leaves a zero quaternion alone).
pub fn normalize_quat(x: &mut [f64; NX]) {
    let n = (x[3] * x[3] + x[4] * x[4] + x[5] * x[5] + x[6] * x[6]).sqrt();
    if n > 1e-12 && n.is_finite() {
        for v in &mut x[3..7] {
            *v /= n;
        }
    }
}

/// Structural sparsity of `A = ∂f_d/∂x`: `true` where an entry may be non-zero for some state.
/// Position columns only feed themselves (identity), the rate rows only depend on the rates
/// (diagonal), the quaternion rows do not depend on position or velocity, velocity rows not on
/// position. Checked against the dual-number Jacobians in a test.
pub fn a_pattern(r: usize, c: usize) -> bool {
    let blk = |i: usize| match i {
        0..=2 => 0,
        3..=6 => 1,
        7..=9 => 2,
        _ => 3,
    };
    match (blk(r), blk(c)) {
        (_, 0) => r == c,
        (0, _) => true,
        (1, 1) | (1, 3) => true,
        (1, _) => false,
        (2, 1) | (2, 2) | (2, 3) => true,
        (3, 3) => r == c,
        _ => false,
    }
}

/// Structural sparsity of `B = ∂f_d/∂u` (input `[c, ω_cmd]`): thrust drives position and velocity,
/// the rate commands everything but the other rates.
pub fn b_pattern(r: usize, c: usize) -> bool {
    match r {
        0..=2 | 7..=9 => true,
        3..=6 => c >= 1,
        _ => c >= 1 && r - 10 == c - 1,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn generic_point() -> ([f64; NX], [f64; NU]) {
        let mut x = [0.3, -1.2, 2.0, 0.9, 0.2, -0.3, 0.25, 4.0, -2.5, 1.5, 0.8, -0.6, 0.4];
        normalize_quat(&mut x);
        (x, [14.0, 1.5, -2.0, 0.7])
    }

    #[test]
    fn jacobians_match_central_differences() {
        let m = MpcModel::default();
        let (x, u) = generic_point();
        let (dt, sub) = (0.05, 2);
        let (f, a, b) = m.discrete_jacobians(&x, &u, dt, sub);
        let f0 = m.discrete_step(&x, &u, dt, sub);
        for i in 0..NX {
            assert!((f[i] - f0[i]).abs() < 1e-13, "dual primal differs from f64 at {i}");
        }
        let h = 1e-6;
        let mut worst: f64 = 0.0;
        for j in 0..NX + NU {
            let (mut xp, mut xm, mut up, mut um) = (x, x, u, u);
            if j < NX {
                xp[j] += h;
                xm[j] -= h;
            } else {
                up[j - NX] += h;
                um[j - NX] -= h;
            }
            let fp = m.discrete_step(&xp, &up, dt, sub);
            let fm = m.discrete_step(&xm, &um, dt, sub);
            for i in 0..NX {
                let fd = (fp[i] - fm[i]) / (2.0 * h);
                let an = if j < NX { a[i][j] } else { b[i][j - NX] };
                let err = (fd - an).abs() / (1.0 + an.abs());
                worst = worst.max(err);
                assert!(err < 1e-6, "d f[{i}] / d z[{j}]: dual {an}, finite difference {fd}");
            }
        }
        assert!(worst > 0.0, "differences were never compared");
    }

    #[test]
    fn jacobian_zeros_follow_the_declared_pattern() {
        let m = MpcModel::default();
        let (x, u) = generic_point();
        let (_, a, b) = m.discrete_jacobians(&x, &u, 0.05, 2);
        let mut nonzero = 0;
        for i in 0..NX {
            for j in 0..NX {
                if !a_pattern(i, j) {
                    assert_eq!(a[i][j], 0.0, "A[{i}][{j}] outside the pattern");
                } else if a[i][j] != 0.0 {
                    nonzero += 1;
                }
            }
            for j in 0..NU {
                if !b_pattern(i, j) {
                    assert_eq!(b[i][j], 0.0, "B[{i}][{j}] outside the pattern");
                }
            }
        }
        assert!(nonzero > 80, "pattern entries mostly zero: {nonzero}");
    }

    #[test]
    fn hover_thrust_is_an_equilibrium() {
        let m = MpcModel::default();
        let x = MpcState::hover_at([1.0, 2.0, 3.0]).to_array();
        let y = m.discrete_step(&x, &[m.gravity_mps2, 0.0, 0.0, 0.0], 0.05, 2);
        for i in 0..NX {
            assert!((y[i] - x[i]).abs() < 1e-14, "component {i} moved: {} -> {}", x[i], y[i]);
        }
        // 1 m/s² of excess thrust against linear drag k = d_z/m: z(t) = (t − (1 − e^{−kt})/k)/k.
        let y = m.discrete_step(&x, &[m.gravity_mps2 + 1.0, 0.0, 0.0, 0.0], 1.0, 100);
        let k = m.drag_body_n_per_mps[2] / m.mass_kg;
        let climb = (1.0 - (1.0 - (-k).exp()) / k) / k;
        assert!((y[2] - 3.0 - climb).abs() < 1e-8, "climb {} vs analytic {climb}", y[2] - 3.0);
    }

    #[test]
    fn quaternion_norm_is_nearly_preserved() {
        let m = MpcModel::default();
        let (x, u) = generic_point();
        let y = m.discrete_step(&x, &u, 0.05, 2);
        let n: f64 = y[3..7].iter().map(|v| v * v).sum::<f64>().sqrt();
        assert!((n - 1.0).abs() < 1e-5, "norm {n}");
    }

    #[test]
    fn invalid_model_names_field() {
        let m = MpcModel { rate_time_constant_s: 0.0, ..MpcModel::default() };
        let e = m.validate().unwrap_err().to_string();
        assert!(e.contains("rate_time_constant_s"), "{e}");
        let m = MpcModel { thrust_max_mps2: 0.5, ..MpcModel::default() };
        assert!(m.validate().unwrap_err().to_string().contains("thrust_max_mps2"));
    }
}
