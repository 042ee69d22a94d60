//! The simulator state `x = [p, q, v, ω, Ω]`.

use crate::VehicleParams;
use serde::{Deserialize, Serialize};

/// Heading [rad] of an attitude (unit quaternion body→world `[w, x, y, z]`): the twist about
/// world z, ψ in `q = q_z(ψ) ⊗ q_tilt` with `q_tilt` a rotation about a horizontal axis,
/// `2·atan2(q_z, q_w)` wrapped to [−π, π]. Equals [`State::yaw_rad`] when level; unlike it,
/// defined at every attitude short of upside down (`q_w = q_z = 0`), including body x vertical.
pub fn heading_rad(q_body_to_world: [f64; 4]) -> f64 {
    let [w, _, _, z] = q_body_to_world;
    let h = 2.0 * z.atan2(w);
    if h > std::f64::consts::PI {
        h - std::f64::consts::TAU
    } else if h < -std::f64::consts::PI {
        h + std::f64::consts::TAU
    } else {
        h
    }
}

/// State of one quadrotor.
///
/// World frame: z up (ENU-like). Body frame: x forward, y left, z up (thrust along +z body).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct State {
    /// Position of the centre of mass in the world frame [m].
    pub pos_world: [f64; 3],
    /// Unit quaternion rotating body-frame vectors into the world frame, (w, x, y, z).
    pub quat_body_to_world: [f64; 4],
    /// Velocity in the world frame [m/s].
    pub vel_world: [f64; 3],
    /// Angular velocity of the body relative to the world, in body coordinates [rad/s].
    pub omega_body: [f64; 3],
    /// Speeds of motors 1–4 [rad/s] (numbering in the crate overview).
    pub motor_speed_rad_s: [f64; 4],
}

impl Default for State {
    fn default() -> Self {
        Self {
            pos_world: [0.0; 3],
            quat_body_to_world: [1.0, 0.0, 0.0, 0.0],
            vel_world: [0.0; 3],
            omega_body: [0.0; 3],
            motor_speed_rad_s: [0.0; 4],
        }
    }
}

impl State {
    /// At rest at `pos_world` [m], level, yaw 0, motors at hover speed.
    pub fn hover_at(pos_world: [f64; 3], params: &VehicleParams) -> Self {
        Self { pos_world, motor_speed_rad_s: [params.hover_motor_speed_rad_s(); 4], ..Self::default() }
    }

    /// As [`State::hover_at`] but with heading `yaw_rad` (rotation about world z).
    pub fn hover_at_yaw(pos_world: [f64; 3], yaw_rad: f64, params: &VehicleParams) -> Self {
        let (s, c) = (0.5 * yaw_rad).sin_cos();
        Self { quat_body_to_world: [c, 0.0, 0.0, s], ..Self::hover_at(pos_world, params) }
    }

    /// Rotation matrix body→world, row-major: `v_world[i] = Σ_j R[i][j] v_body[j]`. Its columns
    /// are the body axes in world coordinates (column 2 is the thrust direction).
    pub fn rotation_matrix(&self) -> [[f64; 3]; 3] {
        quat_to_rotation(&self.quat_body_to_world)
    }

    /// Heading [rad]: [`heading_rad`] of the attitude.
    pub fn heading_rad(&self) -> f64 {
        heading_rad(self.quat_body_to_world)
    }

    /// Yaw [rad]: the angle of the body x axis projected on the world xy plane, in (−π, π];
    /// undefined with body x vertical (see [`State::heading_rad`]).
    pub fn yaw_rad(&self) -> f64 {
        let r = self.rotation_matrix();
        r[1][0].atan2(r[0][0])
    }

    /// Velocity in body coordinates [m/s]: `Rᵀ v_world`.
    pub fn vel_body(&self) -> [f64; 3] {
        let r = self.rotation_matrix();
        let v = self.vel_world;
        [
            r[0][0] * v[0] + r[1][0] * v[1] + r[2][0] * v[2],
            r[0][1] * v[0] + r[1][1] * v[1] + r[2][1] * v[2],
            r[0][2] * v[0] + r[1][2] * v[1] + r[2][2] * v[2],
        ]
    }

    /// True when every component is finite.
    pub fn is_finite(&self) -> bool {
        self.pos_world
            .iter()
            .chain(&self.quat_body_to_world)
            .chain(&self.vel_world)
            .chain(&self.omega_body)
            .chain(&self.motor_speed_rad_s)
            .all(|x| x.is_finite())
    }
}

/// Rotation matrix of a unit quaternion (w, x, y, z), row-major.
#[inline(always)]
pub fn quat_to_rotation(q: &[f64; 4]) -> [[f64; 3]; 3] {
    let [w, x, y, z] = *q;
    [
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
        [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
        [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yaw_quaternion_rotates_x_to_y() {
        let p = VehicleParams::a300();
        let s = State::hover_at_yaw([0.0; 3], std::f64::consts::FRAC_PI_2, &p);
        let r = s.rotation_matrix();
        // body x → world y
        assert!((r[1][0] - 1.0).abs() < 1e-12 && r[0][0].abs() < 1e-12);
        assert!((s.yaw_rad() - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        let mut s2 = s;
        s2.vel_world = [0.0, 3.0, 0.0];
        let vb = s2.vel_body();
        assert!((vb[0] - 3.0).abs() < 1e-12 && vb[1].abs() < 1e-12);
    }
}
