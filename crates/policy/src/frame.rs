//! The turn of a world-frame observation into the goal frame, which [`Policy::act`] applies before
//! the network: in f32, value for value what `task::obs::to_goal_frame` computes for training.
//!
//! With `(c, s)` = [`goal_turn`]`(ψ_g)`, every pair `(x, y)` of [`GOAL_TURN_PAIRS`] becomes
//! `(c·x + s·y, c·y − s·x)` (the rotation `R_z(ψ_g)ᵀ`: velocity, the three columns of the attitude
//! matrix, position error, next waypoint relative to the goal) and the heading at [`HEADING_INDEX`] becomes `wrap(ψ − ψ_g)`
//! ([`wrap_pi_f32`]). At ψ_g = 0 the observation is copied unchanged, bit for bit.
//!
//! [`Policy::act`]: crate::Policy::act

use crate::math;
use crate::OBS_DIM;

/// (x index, y index) of the world-frame observation's values that the turn rotates: velocity
/// (0, 1), the columns of the attitude matrix (rows 0 and 1 of `R`: (3, 6), (4, 7), (5, 8)), the
/// position error (12, 13) and the next waypoint relative to the goal (23, 24). The z values
/// (2, 14, 25), the third row of `R`, the body rates, the previous action and the `has_next` flag
/// (26) are not turned.
pub const GOAL_TURN_PAIRS: [(usize, usize); 6] = [(0, 1), (3, 6), (4, 7), (5, 8), (12, 13), (23, 24)];

/// Index of the heading: the world heading in the input, the heading relative to the goal's in
/// what the network sees.
pub const HEADING_INDEX: usize = 18;

/// Largest |goal heading| [rad] the turn accepts, so that `cos` and `sin` are computed exactly as
/// std computes them (their range reduction is exact within 2^20·π/2). A goal heading is an angle of
/// a few turns at most; a larger one is a unit or sign error of the caller.
pub const GOAL_YAW_MAX_RAD: f32 = 1.0e6;

/// `(cos ψ_g, sin ψ_g)` as the turn uses them: computed in f64 from the f32 goal heading and
/// rounded to f32 (the values `(ψ_g as f64).cos() as f32` and `.sin() as f32` of std, which the
/// training side uses).
pub fn goal_turn(goal_yaw_rad: f32) -> (f32, f32) {
    let (s, c) = math::sin_cos(goal_yaw_rad as f64);
    (c as f32, s as f32)
}

/// An angle wrapped to [−π, π] in f32: `d − 2π·round_half_even(d / 2π)` with the f32 constant
/// 2π (ONNX `Round` rounds halves to even too).
pub fn wrap_pi_f32(d: f32) -> f32 {
    let tau = core::f32::consts::TAU;
    d - tau * math::round_ties_even_f32(d / tau)
}

/// Writes the goal-frame observation (what the network takes) for the world-frame observation
/// `obs_world` ([`OBS_DIM`] = 27 values) and the goal heading `goal_yaw_rad` [rad] into
/// `out[..27]`; see the module docs. Both slices must hold at least 27 values.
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
    out[HEADING_INDEX] = wrap_pi_f32(obs_world[HEADING_INDEX] - goal_yaw_rad);
}
