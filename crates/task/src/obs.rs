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

/// What the observation is built from.
#[derive(Debug, Clone, Copy)]
pub struct ObsInputs {
    pub vel_world: [f64; 3],
    pub quat_body_to_world: [f64; 4],
    pub pos_world: [f64; 3],
    pub goal_world: [f64; 3],
    pub goal_yaw_rad: f64,
    pub omega_body: [f64; 3],
    pub prev_action: [f64; 4],
}

/// Writes the observation into `out` (length [`OBS_DIM`]). Non-finite inputs give non-finite values;
/// the environment terminates such episodes before observing (see `env`).
pub fn observe(s: &ObsInputs, out: &mut [f32]) {
    debug_assert_eq!(out.len(), OBS_DIM);
    let r = rotation_matrix(s.quat_body_to_world);
    out[0] = s.vel_world[0] as f32;
    out[1] = s.vel_world[1] as f32;
    out[2] = s.vel_world[2] as f32;
    for i in 0..3 {
        for j in 0..3 {
            out[3 + 3 * i + j] = r[i][j] as f32;
        }
    }
    for k in 0..3 {
        out[12 + k] = (s.pos_world[k] - s.goal_world[k]) as f32;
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
}
