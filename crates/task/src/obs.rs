//! The 23-value observation (paper section 3.3), its layout and frames.
//!
//! | index | values | frame / unit |
//! | --- | --- | --- |
//! | 0..3 | linear velocity `v` | world, m/s |
//! | 3..12 | rotation matrix `R` (body→world), row-major: `R[0][0], R[0][1], …, R[2][2]` | — |
//! | 12..15 | position relative to the goal `p − p_goal` | world, m |
//! | 15..18 | body rates `ω` | body, rad/s |
//! | 18 | heading relative to the goal's, `wrap(ψ − ψ_goal)` to [−π, π] | rad |
//! | 19..23 | previous action (thrust, ωx, ωy, ωz) as applied (sanitised, in [−1, 1]) | normalised |
//!
//! The heading ψ is the yaw of the body x axis projected on the world x–y plane:
//! `ψ = atan2(R[1][0], R[0][0])`.
//!
//! The vectors are in the world frame (the paper). [`heading_twist_rad`] is a heading defined at
//! any tilt short of upside down, where the projected yaw above is undefined (body x pointing up or
//! down, which the trained policies reach in hard accelerations).

use crate::reward::wrap_pi;

/// Number of observation values.
pub const OBS_DIM: usize = 23;
/// Number of action values.
pub const ACT_DIM: usize = 4;

/// (name, first index, length, frame and unit) of each observation block, in order.
pub const OBS_LAYOUT: [(&str, usize, usize, &str); 6] = [
    ("vel_world", 0, 3, "world frame, m/s"),
    ("rot_body_to_world", 3, 9, "rotation matrix body→world, row-major"),
    ("pos_rel_goal_world", 12, 3, "p − p_goal, world frame, m"),
    ("omega_body", 15, 3, "body rates, body frame, rad/s"),
    ("heading_rel_goal", 18, 1, "wrap(yaw − goal yaw), rad in [−π, π]"),
    ("prev_action", 19, 4, "previous action (thrust, ωx, ωy, ωz), normalised [−1, 1]"),
];

/// Rotation matrix body→world (row-major) of a unit quaternion `[w, x, y, z]`.
pub fn rotation_matrix(q: [f64; 4]) -> [[f64; 3]; 3] {
    let [w, x, y, z] = q;
    [
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
        [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
        [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
    ]
}

/// Yaw (heading) of a body→world rotation matrix [rad].
pub fn yaw_of(r: &[[f64; 3]; 3]) -> f64 {
    r[1][0].atan2(r[0][0])
}

/// Unit quaternion `[w, x, y, z]` of a pure yaw rotation.
pub fn quat_from_yaw(yaw_rad: f64) -> [f64; 4] {
    let h = 0.5 * yaw_rad;
    [h.cos(), 0.0, 0.0, h.sin()]
}

/// Frame of the observation's vectors, as a policy file names it; see the module docs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ObsFrame {
    /// Velocity, attitude and position error in the world frame (the paper).
    #[default]
    World,
}

impl ObsFrame {
    /// The name in policy files and their metadata.
    pub fn name(self) -> &'static str {
        match self {
            ObsFrame::World => "world",
        }
    }
}

/// Twist of the attitude about world z [rad]: ψ_h with `q = q_z(ψ_h) ⊗ q_tilt`, q_tilt about a
/// horizontal axis. `2·atan2(q_z, q_w)` wrapped to [−π, π]; equals the yaw for a level attitude.
pub fn heading_twist_rad(q_body_to_world: [f64; 4]) -> f64 {
    let [w, _, _, z] = q_body_to_world;
    wrap_pi(2.0 * z.atan2(w))
}

/// What the observation is built from.
#[derive(Debug, Clone, Copy)]
pub struct ObsInputs {
    /// Linear velocity [m/s, world frame].
    pub vel_world: [f64; 3],
    /// Attitude: unit quaternion body→world `[w, x, y, z]`.
    pub quat_body_to_world: [f64; 4],
    /// Position [m, world frame].
    pub pos_world: [f64; 3],
    /// Goal position [m, world frame].
    pub goal_world: [f64; 3],
    /// Goal heading [rad].
    pub goal_yaw_rad: f64,
    /// Body rates [rad/s, body frame].
    pub omega_body: [f64; 3],
    /// Previous action as applied (thrust, ωx, ωy, ωz) [normalised, in [−1, 1]].
    pub prev_action: [f64; 4],
}

/// Writes the 23 values into `out[..OBS_DIM]`. Non-finite inputs give non-finite values; the
/// environment terminates such episodes before observing (see `env`).
pub fn observe(s: &ObsInputs, out: &mut [f32]) {
    debug_assert!(out.len() >= OBS_DIM);
    let r = rotation_matrix(s.quat_body_to_world);
    let dp = [s.pos_world[0] - s.goal_world[0], s.pos_world[1] - s.goal_world[1], s.pos_world[2] - s.goal_world[2]];
    for i in 0..3 {
        for j in 0..3 {
            out[3 + 3 * i + j] = r[i][j] as f32;
        }
    }
    for k in 0..3 {
        out[k] = s.vel_world[k] as f32;
        out[12 + k] = dp[k] as f32;
        out[15 + k] = s.omega_body[k] as f32;
    }
    out[18] = wrap_pi(yaw_of(&r) - s.goal_yaw_rad) as f32;
    for k in 0..4 {
        out[19 + k] = s.prev_action[k] as f32;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_is_contiguous_and_complete() {
        let mut next = 0;
        for (_, start, len, _) in OBS_LAYOUT {
            assert_eq!(start, next);
            next += len;
        }
        assert_eq!(next, OBS_DIM);
    }

    #[test]
    fn values_land_in_their_slots_with_their_frames() {
        // Yawed by +90°: body x points along world y.
        let s = ObsInputs {
            vel_world: [1.0, 2.0, 3.0],
            quat_body_to_world: quat_from_yaw(std::f64::consts::FRAC_PI_2),
            pos_world: [5.0, -1.0, 2.0],
            goal_world: [1.0, 1.0, 1.0],
            goal_yaw_rad: -std::f64::consts::FRAC_PI_2,
            omega_body: [0.1, 0.2, 0.3],
            prev_action: [0.5, -0.5, 0.25, -0.25],
        };
        let mut o = [0f32; OBS_DIM];
        observe(&s, &mut o);
        assert_eq!(&o[0..3], &[1.0, 2.0, 3.0]);
        // R for yaw 90°: [[0,-1,0],[1,0,0],[0,0,1]] row-major.
        let r = [0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0];
        for k in 0..9 {
            assert!((o[3 + k] - r[k]).abs() < 1e-6, "R[{k}] = {}", o[3 + k]);
        }
        assert_eq!(&o[12..15], &[4.0, -2.0, 1.0]);
        assert_eq!(&o[15..18], &[0.1, 0.2, 0.3]);
        // 90° − (−90°) = 180° → wraps to ±π.
        assert!((o[18].abs() - std::f32::consts::PI).abs() < 1e-5, "{}", o[18]);
        assert_eq!(&o[19..23], &[0.5, -0.5, 0.25, -0.25]);
    }

    #[test]
    fn rotation_matrix_rotates_body_x_and_yaw_round_trips() {
        for k in -6..=6 {
            let yaw = k as f64 * 0.5;
            let r = rotation_matrix(quat_from_yaw(yaw));
            assert!((wrap_pi(yaw_of(&r) - yaw)).abs() < 1e-12);
            assert!((r[0][0] - yaw.cos()).abs() < 1e-12 && (r[1][0] - yaw.sin()).abs() < 1e-12);
        }
    }

    fn quat_mul(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
        [
            a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
            a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
            a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
            a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
        ]
    }

    fn tilted(yaw: f64) -> [f64; 4] {
        // A 70° tilt about a horizontal axis, then the yaw.
        let (a, b) = (0.6f64, 0.8f64);
        let h = 0.5 * 70f64.to_radians();
        quat_mul(quat_from_yaw(yaw), [h.cos(), a * h.sin(), b * h.sin(), 0.0])
    }

    #[test]
    fn heading_twist_is_the_yaw_and_is_defined_with_body_x_vertical() {
        for yaw in [0.3, -2.0, 3.1] {
            assert!((heading_twist_rad(tilted(yaw)) - yaw).abs() < 1e-9, "{yaw}");
            assert!((heading_twist_rad(quat_from_yaw(yaw)) - yaw).abs() < 1e-9, "{yaw}");
        }
        // Defined with body x pointing straight up (pitch −90°), where the projected yaw is not.
        let h = 0.5 * std::f64::consts::FRAC_PI_2;
        let q = quat_mul(quat_from_yaw(0.8), [h.cos(), 0.0, -h.sin(), 0.0]);
        assert!((heading_twist_rad(q) - 0.8).abs() < 1e-9);
    }
}
