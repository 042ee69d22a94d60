//! The 27-value observation in the goal's frame, its layout and frames: the paper's 23 values
//! (section 3.3) and the waypoint after the current goal.
//!
//! The policy observes the world turned about z by the goal heading ψ_g (the *goal frame*):
//! with `R_g = R_z(ψ_g)ᵀ`, velocity `R_g v`, attitude `R_g R` and position error
//! `R_g (p − p_goal)`. Gravity, the dynamics and every reward term are unchanged by a turn of the
//! world about z, so a policy that flies to a goal at heading 0 flies to every goal heading the
//! same way. At ψ_g = 0 the goal frame is the world frame and the observation is the world-frame
//! observation bit for bit.
//!
//! | index | values | frame / unit |
//! | --- | --- | --- |
//! | 0..3 | linear velocity `v` | goal frame, m/s |
//! | 3..12 | rotation matrix body→goal frame `R_g R`, row-major: `[0][0], [0][1], …, [2][2]` | — |
//! | 12..15 | position relative to the goal `R_g (p − p_goal)` | goal frame, m |
//! | 15..18 | body rates `ω` | body, rad/s |
//! | 18 | heading relative to the goal's, `wrap(ψ − ψ_goal)` to [−π, π] | rad |
//! | 19..23 | previous action (thrust, ωx, ωy, ωz) as applied (sanitised, in [−1, 1]) | normalised |
//! | 23..26 | the next waypoint relative to the current goal `R_g (p_next − p_goal)`; 0 when the goal is the last | goal frame, m |
//! | 26 | 1 when a next waypoint exists, else 0 | — |
//!
//! A single goal is the special case with no next waypoint (values 23..27 all 0), so one network
//! flies both tasks, and a network trained on the first 23 values reads this layout with zero
//! weights on the last four ([`crate::bundle`]). In a waypoint sequence the goal frame is the
//! final goal's heading throughout (waypoints have no heading of their own; docs/TASK.md).
//!
//! The heading ψ is the twist of the attitude about world z ([`heading_rad`]):
//! `ψ = atan2(R[1][0] − R[0][1], R[0][0] + R[1][1]) = 2·atan2(q_z, q_w)`, defined at every attitude
//! short of upside down, where the yaw of the body x axis projected on the horizontal plane is
//! not (body x vertical, which the policies reach in hard accelerations).
//!
//! Deployment computes the observation in two steps that a flight computer cannot mix up: the
//! *world-frame observation* ([`observe_world`], layout [`OBS_WORLD_LAYOUT`]: the same blocks in
//! the world frame, with the world heading ψ at index 18), which needs only the state estimate
//! and the goal position, and then the turn by the goal heading ([`to_goal_frame`]), which the
//! exported ONNX graph and the `policy` crate do themselves. [`observe`] is the composition, in f32
//! as they compute it.

/// Number of observation values.
pub const OBS_DIM: usize = 27;
/// Number of values of the paper's observation (the first blocks of [`OBS_LAYOUT`]), the layout of
/// policies trained without the next waypoint.
pub const OBS_DIM_SINGLE_GOAL: usize = 23;
/// Number of action values.
pub const ACT_DIM: usize = 4;

/// (name, first index, length, frame and unit) of each block of the policy's observation, in order.
pub const OBS_LAYOUT: [(&str, usize, usize, &str); 8] = [
    ("vel_goal", 0, 3, "goal frame (world turned by the goal heading), m/s"),
    ("rot_body_to_goal", 3, 9, "rotation matrix body→goal frame, row-major"),
    ("pos_rel_goal_goal", 12, 3, "p − p_goal, goal frame, m"),
    ("omega_body", 15, 3, "body rates, body frame, rad/s"),
    ("heading_rel_goal", 18, 1, "wrap(heading − goal heading), heading = twist about world z, rad in [−π, π]"),
    ("prev_action", 19, 4, "previous action (thrust, ωx, ωy, ωz), normalised [−1, 1]"),
    ("next_rel_goal_goal", 23, 3, "p_next − p_goal, goal frame, m (0 when the goal is the last)"),
    ("has_next", 26, 1, "1 when a next waypoint exists, else 0"),
];

/// (name, first index, length, frame and unit) of each block of the world-frame observation
/// ([`observe_world`]): the input of the exported graph and of the `policy` crate, with the goal
/// heading beside it.
pub const OBS_WORLD_LAYOUT: [(&str, usize, usize, &str); 8] = [
    ("vel_world", 0, 3, "world frame, m/s"),
    ("rot_body_to_world", 3, 9, "rotation matrix body→world, row-major"),
    ("pos_rel_goal_world", 12, 3, "p − p_goal, world frame, m"),
    ("omega_body", 15, 3, "body rates, body frame, rad/s"),
    ("heading_world", 18, 1, "heading = twist about world z, atan2(R10 − R01, R00 + R11), rad in [−π, π]"),
    ("prev_action", 19, 4, "previous action (thrust, ωx, ωy, ωz), normalised [−1, 1]"),
    ("next_rel_goal_world", 23, 3, "p_next − p_goal, world frame, m (0 when the goal is the last)"),
    ("has_next", 26, 1, "1 when a next waypoint exists, else 0"),
];

/// (x index, y index) of the values the goal-frame turn rotates by `R_z(ψ_g)ᵀ`
/// (`x' = c x + s y`, `y' = c y − s x`): the velocity, the three columns of the attitude matrix
/// (rows 0 and 1 of `R`), the position error and the next waypoint.
pub const GOAL_TURN_PAIRS: [(usize, usize); 6] = [(0, 1), (3, 6), (4, 7), (5, 8), (12, 13), (23, 24)];

/// A world-frame vector in the goal frame: `R_z(ψ_g)ᵀ v` (unchanged, bit for bit, at ψ_g = 0).
pub fn turn_to_goal(v: [f64; 3], goal_yaw_rad: f64) -> [f64; 3] {
    if goal_yaw_rad == 0.0 {
        return v;
    }
    let (s, c) = goal_yaw_rad.sin_cos();
    [c * v[0] + s * v[1], c * v[1] - s * v[0], v[2]]
}

/// A goal-frame vector in the world frame: `R_z(ψ_g) v` (unchanged, bit for bit, at ψ_g = 0).
pub fn turn_to_world(v: [f64; 3], goal_yaw_rad: f64) -> [f64; 3] {
    turn_to_goal(v, -goal_yaw_rad)
}

/// Rotation matrix body→world (row-major) of a unit quaternion `[w, x, y, z]`.
pub fn rotation_matrix(q: [f64; 4]) -> [[f64; 3]; 3] {
    let [w, x, y, z] = q;
    [
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
        [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
        [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
    ]
}

/// Yaw of the body x axis projected on the horizontal plane [rad] (undefined with body x
/// vertical; the observation uses [`heading_rad`]).
pub fn yaw_of(r: &[[f64; 3]; 3]) -> f64 {
    r[1][0].atan2(r[0][0])
}

/// Unit quaternion `[w, x, y, z]` of a pure yaw rotation.
pub fn quat_from_yaw(yaw_rad: f64) -> [f64; 4] {
    let h = 0.5 * yaw_rad;
    [h.cos(), 0.0, 0.0, h.sin()]
}

/// Frame of the policy's observation, as a policy file names it; see the module docs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ObsFrame {
    /// Velocity, attitude and position error in the goal frame (the world turned about z by the
    /// goal heading).
    #[default]
    Goal,
}

impl ObsFrame {
    /// The name in policy files and their metadata.
    pub fn name(self) -> &'static str {
        match self {
            ObsFrame::Goal => "goal",
        }
    }
}

pub use sim::state::heading_rad;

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
    /// Goal heading [rad] (in a waypoint sequence, the final goal's).
    pub goal_yaw_rad: f64,
    /// The waypoint after the current goal [m, world], if any.
    pub next_world: Option<[f64; 3]>,
    /// Body rates [rad/s, body frame].
    pub omega_body: [f64; 3],
    /// Previous action as applied (thrust, ωx, ωy, ωz) [normalised, in [−1, 1]].
    pub prev_action: [f64; 4],
}

/// Writes the world-frame observation ([`OBS_WORLD_LAYOUT`]) into `out[..OBS_DIM]`; the goal
/// heading is not used. Non-finite inputs give non-finite values.
pub fn observe_world(s: &ObsInputs, out: &mut [f32]) {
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
    out[18] = heading_rad(s.quat_body_to_world) as f32;
    for k in 0..4 {
        out[19 + k] = s.prev_action[k] as f32;
    }
    match s.next_world {
        Some(n) => {
            for k in 0..3 {
                out[23 + k] = (n[k] - s.goal_world[k]) as f32;
            }
            out[26] = 1.0;
        }
        None => out[23..27].fill(0.0),
    }
}

/// `cos ψ_g` and `sin ψ_g` as the turn uses them: computed in f64 from the f32 goal heading and
/// rounded to f32 (the `policy` crate does the same; an ONNX runtime's f32 `Cos`/`Sin` may differ
/// in the last bit).
pub fn goal_turn(goal_yaw_rad: f32) -> (f32, f32) {
    let g = goal_yaw_rad as f64;
    (g.cos() as f32, g.sin() as f32)
}

/// Wraps an angle to [−π, π] in f32: `d − 2π·round_half_even(d / 2π)` (ONNX `Round` rounds half to
/// even too).
pub fn wrap_pi_f32(d: f32) -> f32 {
    d - std::f32::consts::TAU * (d / std::f32::consts::TAU).round_ties_even()
}

/// Turns a world-frame observation ([`observe_world`]) into the policy's observation for a goal at
/// heading `goal_yaw_rad` [rad], in f32: every pair of [`GOAL_TURN_PAIRS`] rotated by
/// `R_z(ψ_g)ᵀ` and the heading made relative, `wrap(ψ − ψ_g)` ([`wrap_pi_f32`]). At ψ_g = 0 the
/// values are copied unchanged (bit for bit, signed zeros included).
pub fn to_goal_frame(obs_world: &[f32], goal_yaw_rad: f32, out: &mut [f32]) {
    out[..OBS_DIM].copy_from_slice(&obs_world[..OBS_DIM]);
    if goal_yaw_rad == 0.0 {
        return;
    }
    let (c, s) = goal_turn(goal_yaw_rad);
    for (ix, iy) in GOAL_TURN_PAIRS {
        let (x, y) = (obs_world[ix], obs_world[iy]);
        out[ix] = c * x + s * y;
        out[iy] = c * y - s * x;
    }
    out[18] = wrap_pi_f32(obs_world[18] - goal_yaw_rad);
}

/// Writes the policy's 27 values ([`OBS_LAYOUT`], goal frame) into `out[..OBS_DIM]`:
/// [`observe_world`] then [`to_goal_frame`]. Non-finite inputs give non-finite values; the
/// environment terminates such episodes before observing (see `env`).
pub fn observe(s: &ObsInputs, out: &mut [f32]) {
    let mut world = [0f32; OBS_DIM];
    observe_world(s, &mut world);
    to_goal_frame(&world, s.goal_yaw_rad as f32, out);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reward::wrap_pi;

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
            next_world: Some([2.0, 3.0, 0.0]),
            omega_body: [0.1, 0.2, 0.3],
            prev_action: [0.5, -0.5, 0.25, -0.25],
        };
        let mut o = [0f32; OBS_DIM];
        observe_world(&s, &mut o);
        assert!((o[18] - std::f32::consts::FRAC_PI_2).abs() < 1e-6, "world heading {}", o[18]);
        let mut w = o;
        w[18] = wrap_pi_f32(o[18] - s.goal_yaw_rad as f32);
        let o = w;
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
        // The goal frame: the world turned by −90°, so world x is goal-frame y and world y is
        // goal-frame −x.
        let mut g = [0f32; OBS_DIM];
        observe(&ObsInputs { goal_yaw_rad: -std::f64::consts::FRAC_PI_2, ..s }, &mut g);
        let near = |a: &[f32], b: &[f32]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-6);
        assert!(near(&g[0..3], &[-2.0, 1.0, 3.0]), "{:?}", &g[0..3]);
        assert!(near(&g[12..15], &[2.0, 4.0, 1.0]), "{:?}", &g[12..15]);
        // Body x (world +y) points along goal-frame −x: R_g = [[-1,0,0],[0,-1,0],[0,0,1]].
        assert!(near(&g[3..12], &[-1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0]), "{:?}", &g[3..12]);
        assert!((g[18].abs() - std::f32::consts::PI).abs() < 1e-5);
        assert_eq!(&g[15..18], &o[15..18]);
        assert_eq!(&g[19..23], &o[19..23]);
        assert_eq!(&o[19..23], &[0.5, -0.5, 0.25, -0.25]);
        assert_eq!(&o[23..27], &[1.0, 2.0, -1.0, 1.0]);
        assert!(near(&g[23..27], &[-2.0, 1.0, -1.0, 1.0]), "{:?}", &g[23..27]);
        // The last waypoint: no next one, four zeros.
        observe(&ObsInputs { next_world: None, ..s }, &mut g);
        assert_eq!(&g[23..27], &[0.0; 4]);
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
    fn heading_is_the_yaw_and_is_defined_with_body_x_vertical() {
        for yaw in [0.3, -2.0, 3.1] {
            assert!((heading_rad(tilted(yaw)) - yaw).abs() < 1e-9, "{yaw}");
            assert!((heading_rad(quat_from_yaw(yaw)) - yaw).abs() < 1e-9, "{yaw}");
            // The matrix form of the deployment contract.
            let r = rotation_matrix(tilted(yaw));
            assert!(((r[1][0] - r[0][1]).atan2(r[0][0] + r[1][1]) - yaw).abs() < 1e-9);
            // q and −q are one attitude.
            let q = tilted(yaw).map(|x| -x);
            assert!(wrap_pi(heading_rad(q) - yaw).abs() < 1e-9);
        }
        // Defined with body x pointing straight up (pitch −90°), where the projected yaw is not.
        let h = 0.5 * std::f64::consts::FRAC_PI_2;
        let q = quat_mul(quat_from_yaw(0.8), [h.cos(), 0.0, -h.sin(), 0.0]);
        assert!((heading_rad(q) - 0.8).abs() < 1e-9);
        let s = sim::State { quat_body_to_world: q, ..Default::default() };
        assert_eq!(s.heading_rad(), heading_rad(q));
    }

    fn inputs(k: u64) -> ObsInputs {
        // Deterministic, varied inputs (tilted attitudes, any heading).
        let u = |i: u64| ((k * 7919 + i * 104_729) % 1000) as f64 / 1000.0;
        let q = quat_mul(quat_from_yaw(6.0 * u(1) - 3.0), {
            let h = 0.5 * (2.5 * u(2));
            let a = std::f64::consts::TAU * u(3);
            [h.cos(), a.cos() * h.sin(), a.sin() * h.sin(), 0.0]
        });
        ObsInputs {
            vel_world: [10.0 * u(4) - 5.0, 10.0 * u(5) - 5.0, 4.0 * u(6) - 2.0],
            quat_body_to_world: q,
            pos_world: [40.0 * u(7) - 20.0, 40.0 * u(8) - 20.0, 40.0 * u(9) - 20.0],
            goal_world: [6.0 * u(10) - 3.0, 2.0 * u(11), -1.0],
            goal_yaw_rad: 0.0,
            next_world: if k.is_multiple_of(3) {
                None
            } else {
                Some([30.0 * u(17) - 15.0, 30.0 * u(18) - 15.0, 4.0 * u(19)])
            },
            omega_body: [u(12) - 0.5, 2.0 * u(13), -u(14)],
            prev_action: [u(15), -u(16), 0.5, -0.25],
        }
    }

    #[test]
    fn at_goal_heading_zero_the_observation_is_the_world_frame_one_bit_for_bit() {
        for k in 0..50 {
            let s = inputs(k);
            let (mut a, mut b) = ([0f32; OBS_DIM], [0f32; OBS_DIM]);
            observe(&s, &mut a);
            observe_world(&s, &mut b);
            assert_eq!(a.map(f32::to_bits), b.map(f32::to_bits), "inputs {k}");
            observe(&ObsInputs { goal_yaw_rad: -0.0, ..s }, &mut a);
            assert_eq!(a.map(f32::to_bits), b.map(f32::to_bits), "inputs {k}, ψ_g = −0");
        }
    }

    fn turn_about_z(s: &ObsInputs, alpha: f64) -> ObsInputs {
        let (sa, ca) = alpha.sin_cos();
        let t = |v: [f64; 3]| [ca * v[0] - sa * v[1], sa * v[0] + ca * v[1], v[2]];
        ObsInputs {
            vel_world: t(s.vel_world),
            quat_body_to_world: quat_mul(quat_from_yaw(alpha), s.quat_body_to_world),
            pos_world: t(s.pos_world),
            goal_world: t(s.goal_world),
            goal_yaw_rad: s.goal_yaw_rad + alpha,
            next_world: s.next_world.map(t),
            ..*s
        }
    }

    /// Turning the whole scene (vehicle, goal and goal heading) about world z leaves the
    /// observation unchanged: one policy serves every goal heading.
    #[test]
    fn observation_is_invariant_under_a_turn_of_the_world_about_z() {
        for k in 0..200 {
            let s = inputs(k);
            let (mut a, mut b) = ([0f32; OBS_DIM], [0f32; OBS_DIM]);
            observe(&s, &mut a);
            for alpha in [0.7, -2.9, 3.1, std::f64::consts::PI] {
                observe(&turn_about_z(&s, alpha), &mut b);
                for j in 0..OBS_DIM {
                    // Angles near ±π may wrap to the other end.
                    let d = if j == 18 { wrap_pi((a[j] - b[j]) as f64) as f32 } else { a[j] - b[j] };
                    assert!(d.abs() < 2e-5 * (1.0 + a[j].abs()), "inputs {k}, α {alpha}, index {j}: {a:?} {b:?}");
                }
            }
        }
    }

    #[test]
    fn f32_wrap_is_in_range_and_a_whole_turn_away() {
        for k in -40..40 {
            let d = k as f32 * 0.37;
            let w = wrap_pi_f32(d);
            assert!(w.abs() <= std::f32::consts::PI + 1e-6, "{d} → {w}");
            let turns = (d - w) / std::f32::consts::TAU;
            assert!((turns - turns.round()).abs() < 1e-5);
        }
        assert_eq!(wrap_pi_f32(1.0), 1.0);
    }
}
