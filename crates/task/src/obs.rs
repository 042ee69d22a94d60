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
//! ## Integral of the position error (`[task.obs_integral]`; not in the paper, off by default)
//! With `task.obs_integral.radius_m` > 0 three values follow the 23 (26 in all):
//!
//! | index | values | frame / unit |
//! | --- | --- | --- |
//! | 23..26 | `I / I_max`, the clamped integral of `p − p_goal` ([`PosErrorIntegral`]) | as `p − p_goal`; in [−1, 1] |
//!
//! With `heading_frame = true` the three values are turned into the heading frame (as below) even
//! when the other blocks are in the world frame.
//!
//! `I` starts at 0 with every episode (and every new goal), and each control step
//! `I ← clamp(I + (p − p_goal)·Δt, ±I_max)` per axis while `‖p − p_goal‖ < radius_m`, `I ← 0`
//! beyond it; `I_max = task.obs_integral.limit_m_s` [m·s]. Why: every policy trained on the 23
//! values comes to rest at its own constant point off the goal, a few cm to 0.4 m (docs/TASK.md,
//! "Integral of the position error"). A network that reacts to `I` can remove such an offset as the I term
//! of a PID controller does: at rest `I` stops changing only where `p = p_goal` (or at the clamp).
//! The radius keeps `I` from winding up on the way in; the clamp bounds it if the policy ignores it.
//!
//! ## Frame of the vectors (`task.obs_frame`)
//! - `world` (the paper): `v`, `R` and `p − p_goal` as above.
//! - `heading`: the same three expressed in the vehicle's *heading frame*, the world frame turned
//!   about world z by the vehicle's yaw ψ_h: `v_h = R_z(ψ_h)ᵀ v`, `R_h = R_z(ψ_h)ᵀ R`,
//!   `p_h = R_z(ψ_h)ᵀ (p − p_goal)`. Body rates, the heading error (index 18) and the previous
//!   action are unchanged. ψ_h is the twist of the attitude about world z, `2·atan2(q_z, q_w)`
//!   (swing–twist decomposition `q = q_z(ψ_h) ⊗ q_tilt` with a horizontal tilt axis), which is
//!   defined at any tilt short of upside down; the projected yaw ψ above is undefined when body x
//!   points up or down, which the trained policies reach (tilts of 90–110°) in hard accelerations.
//!
//!   Why: the vehicle's dynamics and every reward term except the heading penalty are unchanged by
//!   a rotation of the whole world about z (up to the PMM planner's per-axis limits). In the world
//!   frame the network must learn the flight separately for every start heading: a policy trained
//!   so (the seventh session's) hovers and turns slowly before it flies when it starts facing
//!   away from the goal heading (90 % success from heading 0, 56 % from |heading| > 90°). In the
//!   heading frame a flight looks the same whatever the heading, and the heading error alone
//!   tells the network which way the goal heading lies. The observation still determines the
//!   world-frame state (ψ from index 18 and the goal heading), so nothing is lost. Measured,
//!   though, it trains *worse* (two seeds: at ±20 m the policies hovered near their starts), so
//!   the default stays `world`; docs/TASK.md has the numbers.

use crate::reward::wrap_pi;
use serde::{Deserialize, Serialize};

/// Number of observation values of the paper's observation (without the integral option).
pub const OBS_DIM: usize = 23;
/// Number of values the integral option adds (indices 23..26).
pub const INTEGRAL_DIM: usize = 3;
/// The layout entry of the integral block (after [`OBS_LAYOUT`] when the option is on).
pub const INTEGRAL_LAYOUT: (&str, usize, usize, &str) = (
    "pos_err_integral",
    OBS_DIM,
    INTEGRAL_DIM,
    "clamped ∫(p − p_goal)dt / I_max, [−1, 1]; frame of pos_rel_goal, or heading with obs_integral.heading_frame",
);

/// The `[task.obs_integral]` table: an observation of the integrated position error (module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ObsIntegralConfig {
    /// The error is integrated while the vehicle is within this distance of the goal, and the
    /// integral is 0 beyond it [m]; 0 turns the option off (23 observations, the paper).
    pub radius_m: f64,
    /// Clamp of each axis of the integral, and its scale in the observation [m·s].
    pub limit_m_s: f64,
    /// Observe the integral in the heading frame even when `task.obs_frame` is `"world"` (false:
    /// in the frame of the position block). Why: a horizontal offset is removed by tilting, i.e.
    /// by body rates, whose direction in the world turns with the heading; in the heading frame
    /// the same integral asks for the same body rates at every heading.
    pub heading_frame: bool,
}

impl Default for ObsIntegralConfig {
    fn default() -> Self {
        Self { radius_m: 0.0, limit_m_s: 0.5, heading_frame: false }
    }
}

impl ObsIntegralConfig {
    /// The frame the integral is observed in, given the observation's `task.obs_frame`.
    pub fn frame(&self, obs_frame: ObsFrame) -> ObsFrame {
        if self.heading_frame {
            ObsFrame::Heading
        } else {
            obs_frame
        }
    }

    /// Whether the three values are observed.
    pub fn enabled(&self) -> bool {
        self.radius_m > 0.0
    }

    /// The observation width with this setting: 23 or 26.
    pub fn obs_dim(&self) -> usize {
        if self.enabled() {
            OBS_DIM + INTEGRAL_DIM
        } else {
            OBS_DIM
        }
    }

    /// Checks both fields, naming the offending one.
    pub fn validate(&self) -> Result<(), crate::TaskError> {
        if !(self.radius_m.is_finite() && self.radius_m >= 0.0) {
            return Err(crate::TaskError::Invalid {
                field: "task.obs_integral.radius_m",
                reason: format!("must be finite and ≥ 0, got {}", self.radius_m),
            });
        }
        if !(self.limit_m_s.is_finite() && self.limit_m_s > 0.0) {
            return Err(crate::TaskError::Invalid {
                field: "task.obs_integral.limit_m_s",
                reason: format!("must be finite and > 0, got {}", self.limit_m_s),
            });
        }
        Ok(())
    }
}

/// The clamped integral of the position error (module docs), one per episode.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct PosErrorIntegral {
    /// `∫(p − p_goal)dt` per world axis, clamped to ±`limit_m_s` [m·s].
    pub value_world_m_s: [f64; 3],
}

impl PosErrorIntegral {
    /// One control step of `dt_s` [s] with the position error `rel_world = p − p_goal` [m].
    pub fn update(&mut self, cfg: &ObsIntegralConfig, rel_world: [f64; 3], dt_s: f64) {
        let d = (rel_world[0] * rel_world[0] + rel_world[1] * rel_world[1] + rel_world[2] * rel_world[2]).sqrt();
        if d < cfg.radius_m {
            for (v, e) in self.value_world_m_s.iter_mut().zip(rel_world) {
                *v = (*v + e * dt_s).clamp(-cfg.limit_m_s, cfg.limit_m_s);
            }
        } else {
            // Also for a non-finite error (NaN fails `d < r`): the integral never turns NaN.
            self.value_world_m_s = [0.0; 3];
        }
    }

    /// Writes the three observed values `I / I_max` into `out` (length [`INTEGRAL_DIM`]), turned
    /// into the heading frame when `frame` is `Heading` (as the position error is).
    pub fn observe(&self, cfg: &ObsIntegralConfig, frame: ObsFrame, quat_body_to_world: [f64; 4], out: &mut [f32]) {
        debug_assert_eq!(out.len(), INTEGRAL_DIM);
        let i = self.value_world_m_s.map(|v| v / cfg.limit_m_s);
        let i = match frame {
            ObsFrame::World => i,
            ObsFrame::Heading => {
                let (sn, c) = heading_twist_rad(quat_body_to_world).sin_cos();
                [c * i[0] + sn * i[1], -sn * i[0] + c * i[1], i[2]]
            }
        };
        for k in 0..INTEGRAL_DIM {
            out[k] = i[k] as f32;
        }
    }
}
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

/// Frame of the observation's vectors (the `task.obs_frame` setting); see the module docs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ObsFrame {
    /// Velocity, attitude and position error in the world frame (the paper).
    #[default]
    World,
    /// The same, turned about world z into the vehicle's heading frame.
    Heading,
}

impl ObsFrame {
    /// The config and metadata name.
    pub fn name(self) -> &'static str {
        match self {
            ObsFrame::World => "world",
            ObsFrame::Heading => "heading",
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
    /// Frame of the velocity, attitude and position blocks.
    pub frame: ObsFrame,
    pub vel_world: [f64; 3],
    pub quat_body_to_world: [f64; 4],
    pub pos_world: [f64; 3],
    pub goal_world: [f64; 3],
    pub goal_yaw_rad: f64,
    pub omega_body: [f64; 3],
    pub prev_action: [f64; 4],
}

/// Writes the 23 values into `out[..OBS_DIM]` (the integral option's values after them are written
/// by [`PosErrorIntegral::observe`]). Non-finite inputs give non-finite values; the environment
/// terminates such episodes before observing (see `env`).
pub fn observe(s: &ObsInputs, out: &mut [f32]) {
    debug_assert!(out.len() >= OBS_DIM);
    let r = rotation_matrix(s.quat_body_to_world);
    let dp = [s.pos_world[0] - s.goal_world[0], s.pos_world[1] - s.goal_world[1], s.pos_world[2] - s.goal_world[2]];
    let (v, p, rf) = match s.frame {
        // The values as they are (no arithmetic: the paper's observation, bit for bit).
        ObsFrame::World => (s.vel_world, dp, r),
        ObsFrame::Heading => {
            let psi = heading_twist_rad(s.quat_body_to_world);
            let (c, sn) = (psi.cos(), psi.sin());
            // R_z(ψ)ᵀ x = (c x + s y, −s x + c y, z).
            let turn = |x: [f64; 3]| [c * x[0] + sn * x[1], -sn * x[0] + c * x[1], x[2]];
            // R_z(ψ)ᵀ R, row by row: rows 0 and 1 mix, row 2 stays.
            let mut rf = r;
            for j in 0..3 {
                rf[0][j] = c * r[0][j] + sn * r[1][j];
                rf[1][j] = -sn * r[0][j] + c * r[1][j];
            }
            (turn(s.vel_world), turn(dp), rf)
        }
    };
    for i in 0..3 {
        for j in 0..3 {
            out[3 + 3 * i + j] = rf[i][j] as f32;
        }
    }
    for k in 0..3 {
        out[k] = v[k] as f32;
        out[12 + k] = p[k] as f32;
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
            frame: ObsFrame::World,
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
    fn integral_accumulates_inside_the_radius_clamps_and_resets_outside() {
        let cfg = ObsIntegralConfig { radius_m: 1.0, limit_m_s: 0.5, heading_frame: false };
        assert_eq!(cfg.frame(ObsFrame::World), ObsFrame::World);
        assert_eq!(ObsIntegralConfig { heading_frame: true, ..cfg.clone() }.frame(ObsFrame::World), ObsFrame::Heading);
        assert!(cfg.enabled() && cfg.obs_dim() == 26 && ObsIntegralConfig::default().obs_dim() == OBS_DIM);
        let mut i = PosErrorIntegral::default();
        for _ in 0..10 {
            i.update(&cfg, [0.2, -0.1, 0.05], 0.01);
        }
        let want = [0.02, -0.01, 0.005];
        for k in 0..3 {
            assert!((i.value_world_m_s[k] - want[k]).abs() < 1e-12, "{:?}", i.value_world_m_s);
        }
        // Clamped per axis at ±limit.
        for _ in 0..1000 {
            i.update(&cfg, [0.6, -0.6, 0.0], 0.01);
        }
        assert_eq!(i.value_world_m_s[0], 0.5);
        assert_eq!(i.value_world_m_s[1], -0.5);
        assert!((i.value_world_m_s[2] - 0.005).abs() < 1e-12);
        let mut o = [0f32; INTEGRAL_DIM];
        i.observe(&cfg, ObsFrame::World, [1.0, 0.0, 0.0, 0.0], &mut o);
        assert_eq!(o, [1.0, -1.0, 0.01]);
        // In the heading frame it turns as the position error does (heading +90°: world x is body −y).
        i.observe(&cfg, ObsFrame::Heading, quat_from_yaw(std::f64::consts::FRAC_PI_2), &mut o);
        assert!((o[0] + 1.0).abs() < 1e-6 && (o[1] + 1.0).abs() < 1e-6 && (o[2] - 0.01).abs() < 1e-6, "{o:?}");
        // Beyond the radius, and for a non-finite error, it is 0.
        i.update(&cfg, [0.8, 0.8, 0.0], 0.01);
        assert_eq!(i.value_world_m_s, [0.0; 3]);
        i.update(&cfg, [0.1, 0.0, 0.0], 0.01);
        i.update(&cfg, [f64::NAN, 0.0, 0.0], 0.01);
        assert_eq!(i.value_world_m_s, [0.0; 3]);
        assert!(ObsIntegralConfig { radius_m: -1.0, ..cfg.clone() }.validate().is_err());
        let e = ObsIntegralConfig { limit_m_s: 0.0, ..cfg }.validate().unwrap_err().to_string();
        assert!(e.contains("task.obs_integral.limit_m_s"), "{e}");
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

    fn inputs(frame: ObsFrame, yaw: f64, turn: f64) -> ObsInputs {
        // A state and goal, all turned about world z by `turn`.
        let rz = |x: [f64; 3]| [turn.cos() * x[0] - turn.sin() * x[1], turn.sin() * x[0] + turn.cos() * x[1], x[2]];
        ObsInputs {
            frame,
            vel_world: rz([3.0, -1.0, 0.5]),
            quat_body_to_world: quat_mul(quat_from_yaw(turn), tilted(yaw)),
            pos_world: rz([5.0, -1.0, 2.0]),
            goal_world: rz([1.0, 1.0, 1.0]),
            goal_yaw_rad: turn,
            omega_body: [0.1, 0.2, 0.3],
            prev_action: [0.5, -0.5, 0.25, -0.25],
        }
    }

    #[test]
    fn heading_frame_is_the_world_frame_at_heading_zero() {
        let mut w = [0f32; OBS_DIM];
        let mut h = [0f32; OBS_DIM];
        let level = ObsInputs { quat_body_to_world: [1.0, 0.0, 0.0, 0.0], ..inputs(ObsFrame::World, 0.0, 0.0) };
        observe(&level, &mut w);
        observe(&ObsInputs { frame: ObsFrame::Heading, ..level }, &mut h);
        assert_eq!(w, h);
    }

    #[test]
    fn heading_frame_observation_is_unchanged_by_turning_the_world_about_z() {
        for yaw in [0.0, 1.0, 2.5, -3.0] {
            let mut base = [0f32; OBS_DIM];
            observe(&inputs(ObsFrame::Heading, yaw, 0.0), &mut base);
            for turn in [0.7, 2.0, -2.9] {
                let mut o = [0f32; OBS_DIM];
                observe(&inputs(ObsFrame::Heading, yaw, turn), &mut o);
                for k in 0..OBS_DIM {
                    assert!((o[k] - base[k]).abs() < 1e-5, "yaw {yaw} turn {turn}: obs[{k}] {} vs {}", o[k], base[k]);
                }
                // The world frame does change (so this test can fail).
                let (mut w0, mut w1) = ([0f32; OBS_DIM], [0f32; OBS_DIM]);
                observe(&inputs(ObsFrame::World, yaw, 0.0), &mut w0);
                observe(&inputs(ObsFrame::World, yaw, turn), &mut w1);
                assert!((0..15).any(|k| (w0[k] - w1[k]).abs() > 0.1));
            }
        }
    }

    #[test]
    fn heading_frame_attitude_has_no_twist_and_keeps_the_tilt() {
        for yaw in [0.3, -2.0, 3.1] {
            let mut o = [0f32; OBS_DIM];
            let s = inputs(ObsFrame::Heading, yaw, 0.0);
            observe(&s, &mut o);
            // R_h = rotation_matrix(q_tilt): the attitude with its twist about z removed.
            let r_tilt = rotation_matrix(tilted(0.0));
            for i in 0..3 {
                for j in 0..3 {
                    assert!((o[3 + 3 * i + j] as f64 - r_tilt[i][j]).abs() < 1e-6, "yaw {yaw} R[{i}][{j}]");
                }
            }
            assert!((heading_twist_rad(s.quat_body_to_world) - yaw).abs() < 1e-9);
            // Position error turned by −yaw: its length and z are kept.
            let n = |v: &[f32]| v.iter().map(|x| (*x as f64).powi(2)).sum::<f64>().sqrt();
            assert!((n(&o[12..15]) - (16.0f64 + 4.0 + 1.0).sqrt()).abs() < 1e-5);
            assert!((o[14] - 1.0).abs() < 1e-6);
        }
        // Defined with body x pointing straight up (pitch −90°), where the projected yaw is not.
        let h = 0.5 * std::f64::consts::FRAC_PI_2;
        let q = quat_mul(quat_from_yaw(0.8), [h.cos(), 0.0, -h.sin(), 0.0]);
        assert!((heading_twist_rad(q) - 0.8).abs() < 1e-9);
    }
}
