//! The reward terms of the paper (section 3.4, Table 1), one function each.
//!
//! All terms are evaluated once per control step (100 Hz) on the state after the step. The paper's
//! Table 1 prints some penalty scales as positive (K_ω, K_τ, K_c) although the text calls those terms
//! penalties; here every penalty scale is stored as given in the config and the functions apply
//! `-|K|`, so a penalty is negative whatever sign the config (or Table 1) uses. Two terms are not
//! in the paper: the crash penalty and the PMM time to go (`k_pmm_time_to_go`, the PMM proxy in
//! Markov form, which the PPO-only recipe uses in place of the tracking terms). See docs/TASK.md.

use serde::{Deserialize, Serialize};

/// Scales and constants of the reward (the `[task.reward]` table). Defaults: Table 1 of the paper.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RewardConfig {
    /// K_g: distance-to-goal scale [1/step]. Reward `K_g (1 − ‖p − p_g‖/G)`.
    pub k_goal: f64,
    /// G: the convergence radius in the distance term [m]. The paper does not give it; the default
    /// (40 m) keeps `1 − d/G` within about [−0.7, 1] over the ±20 m start cube, so the term is a
    /// gentle pull everywhere rather than a large negative offset.
    pub goal_radius_m: f64,
    /// K_φ: heading penalty scale [1/(rad·step)]; applied as `−|K_φ| |φ − φ_g|`.
    pub k_heading: f64,
    /// K_s: stay-at-goal scale [1/(m²·step)]; reward `K_s (p_t − p_{t−1})·(p_g − p_t)` (see
    /// [`stay_at_goal`]).
    pub k_stay: f64,
    /// K_a: acceleration penalty scale [1/((m/s²)·step)]; applied as `−|K_a| ‖a‖`.
    pub k_acc: f64,
    /// K_ω: angular-velocity penalty scale [1/((rad/s)·step)]; applied as `−|K_ω| ‖ω‖`.
    pub k_omega: f64,
    /// K_τ: thrust-smoothing penalty scale [1/step per unit of normalised action]; `−|K_τ| |τ_t − τ_{t−1}|`.
    pub k_thrust_smooth: f64,
    /// K_c: commanded-rate smoothing penalty scale [1/step per unit of normalised action];
    /// `−|K_c| ‖ω^c_t − ω^c_{t−1}‖`.
    pub k_rate_smooth: f64,
    /// k_p^PMM: PMM position-tracking penalty scale [1/(m·step)]; `−|k_p| ‖p − p_PMM(t)‖`.
    pub k_pmm_pos: f64,
    /// k_v^PMM: PMM velocity-tracking penalty scale [1/((m/s)·step)]; `−|k_v| ‖v − v_PMM(t)‖`.
    pub k_pmm_vel: f64,
    /// k_T^PMM: PMM time-to-go penalty scale [1/(s·step)]; `−|k_T| T_PMM(p_t, v_t)`, with
    /// `T_PMM` the minimum time of the point-mass model from the state after the step to the goal
    /// at rest ([`pmm::state_to_state`]). A Markov form of the proxy: it depends on the state
    /// alone, where the tracking terms depend on the time since the reference started. 0 = the
    /// paper. Added to the `r_pmm` term.
    pub k_pmm_time_to_go: f64,
    /// Reward added once when an episode terminates early (out of bounds or non-finite state)
    /// [reward units]; applied as `−|value|`. Not in the paper: without it, a policy whose step
    /// rewards are mostly negative learns to leave the box early. See docs/TASK.md.
    pub crash_penalty: f64,
    /// Discount of the *continuation* part of the crash penalty [dimensionless, in [0, 1)]; 0 turns
    /// it off. When an episode terminates early with `k` control steps left before its time limit,
    /// it also receives `min(r_t, 0) · (1 − γ_c^k) / (1 − γ_c)`, where `r_t` is the sum of this step's
    /// other terms: the discounted return of staying where it crashed until the time limit. Leaving
    /// the box is then never cheaper than staying at its edge, whatever the size of the step
    /// penalties (a fixed penalty is not enough: far from the PMM reference a step costs −100).
    /// Default 0.99 = the trainer's γ. Not in the paper; see docs/TASK.md.
    pub crash_continuation_discount: f64,
    /// Multiplies the whole step reward (after summing the terms) [dimensionless]. 1 = the paper.
    pub scale: f64,
}

impl Default for RewardConfig {
    fn default() -> Self {
        Self {
            k_goal: 0.2,
            goal_radius_m: 40.0,
            k_heading: -1.0,
            k_stay: 0.2,
            k_acc: -0.15,
            k_omega: 0.25,
            k_thrust_smooth: 0.4,
            k_rate_smooth: 0.35,
            k_pmm_pos: -3.0,
            k_pmm_vel: -0.3,
            k_pmm_time_to_go: 0.0,
            crash_penalty: 500.0,
            crash_continuation_discount: 0.99,
            scale: 1.0,
        }
    }
}

/// Names of the reward terms, in the order of [`RewardTerms::as_array`]; used as metric names.
pub const TERM_NAMES: [&str; 9] =
    ["r_goal", "r_heading", "r_stay", "r_acc", "r_omega", "r_thrust_smooth", "r_rate_smooth", "r_pmm", "r_crash"];

/// The value of every term for one step (already scaled, before `scale`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct RewardTerms {
    /// Distance-to-goal reward.
    pub goal: f64,
    /// Heading penalty.
    pub heading: f64,
    /// Stay-at-goal reward.
    pub stay: f64,
    /// Acceleration penalty.
    pub acc: f64,
    /// Angular-velocity penalty.
    pub omega: f64,
    /// Thrust-smoothing penalty.
    pub thrust_smooth: f64,
    /// Commanded-rate smoothing penalty.
    pub rate_smooth: f64,
    /// PMM position and velocity tracking penalty.
    pub pmm: f64,
    /// Crash penalty with its continuation (0 unless the episode ended early).
    pub crash: f64,
}

impl RewardTerms {
    /// The terms in the order of [`TERM_NAMES`].
    pub fn as_array(&self) -> [f64; 9] {
        [
            self.goal,
            self.heading,
            self.stay,
            self.acc,
            self.omega,
            self.thrust_smooth,
            self.rate_smooth,
            self.pmm,
            self.crash,
        ]
    }

    /// Sum of all terms.
    pub fn total(&self) -> f64 {
        self.as_array().iter().sum()
    }

    /// Sets the crash term (see [`RewardConfig::crash_term`]) when `crashed`.
    fn with_crash(mut self, cfg: &RewardConfig, crashed: bool, steps_left: u32) -> Self {
        if crashed {
            self.crash = 0.0;
            self.crash = cfg.crash_term(self.total(), steps_left);
        }
        self
    }
}

fn norm3(a: [f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

fn sub3(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn dot3(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Wraps an angle to [−π, π].
pub fn wrap_pi(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut x = (a + std::f64::consts::PI).rem_euclid(two_pi) - std::f64::consts::PI;
    if x < -std::f64::consts::PI {
        x += two_pi;
    }
    x
}

/// Distance to goal, `r_g = K_g (1 − (‖p_t − p^g‖ + L) / G)`, with `L` [m] the length of the
/// polyline through the waypoints after the current goal (0 for a single goal, the paper's term).
/// With `L`, the distance measured is the one left to fly along the sequence, so that moving on to
/// the next waypoint never lowers the term (by the triangle inequality), where the distance to the
/// new goal alone would jump up at every switch.
pub fn distance_to_goal(
    k_g: f64,
    g_radius_m: f64,
    pos_world: [f64; 3],
    goal_world: [f64; 3],
    path_after_m: f64,
) -> f64 {
    k_g * (1.0 - (norm3(sub3(pos_world, goal_world)) + path_after_m) / g_radius_m)
}

/// Heading, `r_φ = K_φ |φ_t − φ_g|` with the difference wrapped to [−π, π]; a penalty (−|K_φ|).
pub fn heading(k_phi: f64, yaw_rad: f64, goal_yaw_rad: f64) -> f64 {
    -k_phi.abs() * wrap_pi(yaw_rad - goal_yaw_rad).abs()
}

/// Stay at goal, `r_s = K_s (s_p · s_g)`.
///
/// The paper writes `s_p = ‖p_t − p_{t−1}‖`, `s_g = ‖p_t − p^g‖` (a product of two distances) but
/// describes the term as rewarding alignment of the motion direction with the direction to the
/// goal. We read `·` as the dot product of the two vectors, the motion `p_t − p_{t−1}` and the
/// direction to the goal `p^g − p_t`: positive when moving towards the goal, negative when moving
/// away, zero when still. It equals `−½ Δ(‖p − p^g‖²)` to first order, i.e. potential-based
/// shaping with potential `−½ K_s ‖p − p^g‖²`, which does not change the optimal policy's goal.
pub fn stay_at_goal(k_s: f64, pos_world: [f64; 3], prev_pos_world: [f64; 3], goal_world: [f64; 3]) -> f64 {
    k_s * dot3(sub3(pos_world, prev_pos_world), sub3(goal_world, pos_world))
}

/// Acceleration, `r_a = K_a ‖a_t‖` (a: the vehicle's world-frame linear acceleration [m/s²]); a penalty.
pub fn acceleration(k_a: f64, acc_world: [f64; 3]) -> f64 {
    -k_a.abs() * norm3(acc_world)
}

/// Angular velocity, `r_ω = K_ω ‖ω_t‖` (body rates [rad/s]); a penalty.
pub fn angular_velocity(k_omega: f64, omega_body: [f64; 3]) -> f64 {
    -k_omega.abs() * norm3(omega_body)
}

/// Thrust smoothing, `r_τ = K_τ |τ_t − τ_{t−1}|` on the normalised thrust action; a penalty.
pub fn thrust_smoothing(k_tau: f64, thrust_action: f64, prev_thrust_action: f64) -> f64 {
    -k_tau.abs() * (thrust_action - prev_thrust_action).abs()
}

/// Commanded angular velocity smoothing, `r_c = K_c |ω^c_t − ω^c_{t−1}|` (Euclidean norm of the
/// change of the three normalised rate actions); a penalty.
pub fn rate_smoothing(k_c: f64, rate_action: [f64; 3], prev_rate_action: [f64; 3]) -> f64 {
    -k_c.abs() * norm3(sub3(rate_action, prev_rate_action))
}

/// PMM proxy, `r_PMM = k_p ‖p_t − p_t^PMM‖ + k_v ‖v_t − v_t^PMM‖`; a penalty.
pub fn pmm_proxy(
    k_p: f64,
    k_v: f64,
    pos_world: [f64; 3],
    vel_world: [f64; 3],
    pmm_pos_world: [f64; 3],
    pmm_vel_world: [f64; 3],
) -> f64 {
    -k_p.abs() * norm3(sub3(pos_world, pmm_pos_world)) - k_v.abs() * norm3(sub3(vel_world, pmm_vel_world))
}

/// Everything one step's reward depends on.
#[derive(Debug, Clone, Copy)]
pub struct StepInputs {
    /// Position after the step [m, world frame].
    pub pos_world: [f64; 3],
    /// Position before the step [m, world frame].
    pub prev_pos_world: [f64; 3],
    /// Linear velocity after the step [m/s, world frame].
    pub vel_world: [f64; 3],
    /// Mean acceleration over the step [m/s², world frame].
    pub acc_world: [f64; 3],
    /// Body rates after the step [rad/s, body frame].
    pub omega_body: [f64; 3],
    /// Heading after the step [rad].
    pub yaw_rad: f64,
    /// Goal position [m, world frame].
    pub goal_world: [f64; 3],
    /// Goal heading [rad].
    pub goal_yaw_rad: f64,
    /// Length of the polyline through the waypoints after the current goal [m] (0 for a single
    /// goal or the last waypoint).
    pub path_after_goal_m: f64,
    /// This step's normalised action [thrust, ωx, ωy, ωz] in [−1, 1].
    pub action: [f64; 4],
    /// The previous step's normalised action [thrust, ωx, ωy, ωz] in [−1, 1].
    pub prev_action: [f64; 4],
    /// PMM reference position at this step's time [m, world frame].
    pub pmm_pos_world: [f64; 3],
    /// PMM reference velocity at this step's time [m/s, world frame].
    pub pmm_vel_world: [f64; 3],
    /// PMM minimum time from the state after the step to the goal at rest [s] (0 where
    /// `k_pmm_time_to_go` is 0).
    pub pmm_time_to_go_s: f64,
    /// The episode ended early this step (out of bounds or non-finite).
    pub crashed: bool,
    /// Control steps left before the episode's time limit (for the crash continuation).
    pub steps_left: u32,
}

impl RewardConfig {
    /// Every term for one step.
    pub fn terms(&self, s: &StepInputs) -> RewardTerms {
        RewardTerms {
            goal: distance_to_goal(self.k_goal, self.goal_radius_m, s.pos_world, s.goal_world, s.path_after_goal_m),
            heading: heading(self.k_heading, s.yaw_rad, s.goal_yaw_rad),
            stay: stay_at_goal(self.k_stay, s.pos_world, s.prev_pos_world, s.goal_world),
            acc: acceleration(self.k_acc, s.acc_world),
            omega: angular_velocity(self.k_omega, s.omega_body),
            thrust_smooth: thrust_smoothing(self.k_thrust_smooth, s.action[0], s.prev_action[0]),
            rate_smooth: rate_smoothing(
                self.k_rate_smooth,
                [s.action[1], s.action[2], s.action[3]],
                [s.prev_action[1], s.prev_action[2], s.prev_action[3]],
            ),
            pmm: pmm_proxy(self.k_pmm_pos, self.k_pmm_vel, s.pos_world, s.vel_world, s.pmm_pos_world, s.pmm_vel_world)
                - self.k_pmm_time_to_go.abs() * s.pmm_time_to_go_s,
            crash: 0.0,
        }
        .with_crash(self, s.crashed, s.steps_left)
    }

    /// The crash term for an early termination with `steps_left` control steps to the time limit,
    /// given the sum `other` of the step's other terms: `−|P| + min(other, 0)·(1 − γ_c^k)/(1 − γ_c)`.
    pub fn crash_term(&self, other: f64, steps_left: u32) -> f64 {
        let g = self.crash_continuation_discount;
        let horizon = if g > 0.0 { (1.0 - g.powi(steps_left as i32)) / (1.0 - g) } else { 0.0 };
        -self.crash_penalty.abs() + other.min(0.0) * horizon
    }

    /// Checks every value is finite and the radius positive.
    pub fn validate(&self) -> Result<(), crate::TaskError> {
        let fields = [
            ("task.reward.k_goal", self.k_goal),
            ("task.reward.goal_radius_m", self.goal_radius_m),
            ("task.reward.k_heading", self.k_heading),
            ("task.reward.k_stay", self.k_stay),
            ("task.reward.k_acc", self.k_acc),
            ("task.reward.k_omega", self.k_omega),
            ("task.reward.k_thrust_smooth", self.k_thrust_smooth),
            ("task.reward.k_rate_smooth", self.k_rate_smooth),
            ("task.reward.k_pmm_pos", self.k_pmm_pos),
            ("task.reward.k_pmm_vel", self.k_pmm_vel),
            ("task.reward.k_pmm_time_to_go", self.k_pmm_time_to_go),
            ("task.reward.crash_penalty", self.crash_penalty),
            ("task.reward.crash_continuation_discount", self.crash_continuation_discount),
            ("task.reward.scale", self.scale),
        ];
        for (name, v) in fields {
            if !v.is_finite() {
                return Err(crate::TaskError::Invalid { field: name, reason: format!("must be finite, got {v}") });
            }
        }
        if !(0.0..1.0).contains(&self.crash_continuation_discount) {
            return Err(crate::TaskError::Invalid {
                field: "task.reward.crash_continuation_discount",
                reason: format!("must be in [0, 1), got {}", self.crash_continuation_discount),
            });
        }
        if self.goal_radius_m <= 0.0 {
            return Err(crate::TaskError::Invalid {
                field: "task.reward.goal_radius_m",
                reason: format!("must be > 0, got {}", self.goal_radius_m),
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const EPS: f64 = 1e-12;

    /// Hovering at the origin goal, at rest, level, aligned, with zero actions.
    fn at_rest_at_goal() -> StepInputs {
        StepInputs {
            pos_world: [0.0; 3],
            prev_pos_world: [0.0; 3],
            vel_world: [0.0; 3],
            acc_world: [0.0; 3],
            omega_body: [0.0; 3],
            yaw_rad: 0.0,
            goal_world: [0.0; 3],
            goal_yaw_rad: 0.0,
            path_after_goal_m: 0.0,
            action: [0.0; 4],
            prev_action: [0.0; 4],
            pmm_pos_world: [0.0; 3],
            pmm_vel_world: [0.0; 3],
            pmm_time_to_go_s: 0.0,
            crashed: false,
            steps_left: 0,
        }
    }

    #[test]
    fn distance_term_hand_values() {
        assert!((distance_to_goal(0.2, 40.0, [0.0; 3], [0.0; 3], 0.0) - 0.2).abs() < EPS);
        // 3-4-0 triangle: d = 5, 0.2 (1 - 5/40) = 0.175
        assert!((distance_to_goal(0.2, 40.0, [3.0, 4.0, 0.0], [0.0; 3], 0.0) - 0.175).abs() < EPS);
        // With 5 m of path after the goal: 10 m left to fly.
        assert!((distance_to_goal(0.2, 40.0, [3.0, 4.0, 0.0], [0.0; 3], 5.0) - 0.15).abs() < EPS);
        // Moving on at 1 m from a waypoint never lowers the term: 1 + |w1 − w0| + L ≥ |p − w1| + L.
        let (p, w0, w1) = ([1.0, 0.0, 0.0], [0.0; 3], [-6.0, 8.0, 0.0]);
        let before = distance_to_goal(0.2, 40.0, p, w0, 10.0 + 7.0);
        let after = distance_to_goal(0.2, 40.0, p, w1, 7.0);
        assert!(after >= before, "{after} < {before}");
        assert!((distance_to_goal(0.2, 10.0, [0.0, 0.0, 20.0], [0.0; 3], 0.0) + 0.2).abs() < EPS);
    }

    #[test]
    fn heading_is_a_wrapped_penalty_whatever_the_sign() {
        assert!((heading(-1.0, 0.5, 0.0) + 0.5).abs() < EPS);
        assert!((heading(1.0, 0.5, 0.0) + 0.5).abs() < EPS);
        // 3.0 and -3.0 are 0.283 rad apart across ±π, not 6 rad.
        let d = std::f64::consts::TAU - 6.0;
        assert!((heading(-1.0, 3.0, -3.0) + d).abs() < 1e-9);
        assert!(heading(-1.0, 0.0, 0.0).abs() < EPS);
    }

    #[test]
    fn stay_at_goal_rewards_approach_and_penalises_retreat() {
        let goal = [0.0; 3];
        // Moving from x=2 to x=1.9 towards the goal: (−0.1)·(−1.9) = 0.19, × 0.2 = 0.038.
        let r = stay_at_goal(0.2, [1.9, 0.0, 0.0], [2.0, 0.0, 0.0], goal);
        assert!((r - 0.038).abs() < 1e-12, "{r}");
        assert!(stay_at_goal(0.2, [2.1, 0.0, 0.0], [2.0, 0.0, 0.0], goal) < 0.0);
        // Sideways motion is neither.
        assert!(stay_at_goal(0.2, [2.0, 0.1, 0.0], [2.0, 0.0, 0.0], goal).abs() < 0.01 * 0.2 + EPS);
        assert_eq!(stay_at_goal(0.2, [0.0; 3], [0.0; 3], goal), 0.0);
    }

    #[test]
    fn penalties_are_negative_with_positive_table_scales() {
        assert!((acceleration(-0.15, [3.0, 4.0, 0.0]) + 0.75).abs() < EPS);
        assert!((acceleration(0.15, [3.0, 4.0, 0.0]) + 0.75).abs() < EPS);
        assert!((angular_velocity(0.25, [0.0, 0.0, 2.0]) + 0.5).abs() < EPS);
        assert!((thrust_smoothing(0.4, 0.5, -0.5) + 0.4).abs() < EPS);
        assert!((rate_smoothing(0.35, [0.3, 0.4, 0.0], [0.0; 3]) + 0.175).abs() < EPS);
        let r = pmm_proxy(-3.0, -0.3, [1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0; 3], [0.0; 3]);
        assert!((r + 3.0 + 0.6).abs() < EPS);
    }

    #[test]
    fn time_to_go_is_off_by_default_and_a_penalty_in_seconds() {
        let s = StepInputs { pmm_time_to_go_s: 2.5, ..at_rest_at_goal() };
        assert_eq!(RewardConfig::default().terms(&s).pmm, 0.0);
        for k in [-3.0, 3.0] {
            let cfg = RewardConfig { k_pmm_time_to_go: k, ..RewardConfig::default() };
            assert!((cfg.terms(&s).pmm + 7.5).abs() < EPS);
        }
    }

    #[test]
    fn terms_sum_and_crash() {
        let cfg = RewardConfig::default();
        let s = at_rest_at_goal();
        let t = cfg.terms(&s);
        // Hovering at the goal, at rest, aligned: only the distance term, = K_g.
        assert!((t.total() - 0.2).abs() < EPS, "{t:?}");
        let t2 = cfg.terms(&StepInputs { crashed: true, ..s });
        assert!((t2.crash + 500.0).abs() < EPS);
        // A positive step reward adds no continuation.
        let t3 = cfg.terms(&StepInputs { crashed: true, steps_left: 300, ..s });
        assert!((t3.crash + 500.0).abs() < EPS);
        // 10 m from the PMM reference: the step costs −30 (+ the distance term); crashing with k
        // steps left costs that step's reward for the discounted remainder as well.
        let far = StepInputs {
            crashed: true,
            steps_left: 300,
            pos_world: [10.0, 0.0, 0.0],
            prev_pos_world: [10.0, 0.0, 0.0],
            ..s
        };
        let t4 = cfg.terms(&far);
        let other = t4.total() - t4.crash;
        assert!(other < -29.0);
        let want = -500.0 + other * (1.0 - 0.99f64.powi(300)) / 0.01;
        assert!((t4.crash - want).abs() < 1e-9, "{} vs {want}", t4.crash);
        // Crashing is never better than staying at the same reward until the time limit.
        let stay: f64 = (0..300).map(|i| other * 0.99f64.powi(i)).sum();
        assert!(t4.crash + other < stay);
        // Off: only the fixed part.
        let off = RewardConfig { crash_continuation_discount: 0.0, ..cfg.clone() };
        assert!((off.terms(&far).crash + 500.0).abs() < EPS);
        assert_eq!(TERM_NAMES.len(), t.as_array().len());
    }

    #[test]
    fn wrap_pi_range() {
        for k in -20..20 {
            let a = k as f64 * 0.77;
            let w = wrap_pi(a);
            assert!((-std::f64::consts::PI..=std::f64::consts::PI).contains(&w));
            assert!(((a - w) / std::f64::consts::TAU - ((a - w) / std::f64::consts::TAU).round()).abs() < 1e-9);
        }
    }
}
