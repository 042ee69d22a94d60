//! The passing frame (docs/TASK.md, "Flying through waypoints: the passing frame"): how a hover
//! policy flies through a waypoint at speed. [`PassingFrame`] is the frame of one control step;
//! [`PassingTracker`] filters it from step to step and holds it over a leg's last moments, as
//! `fly`, `eval` and `imitate` fly the legs before the last (`eval.passing_*`).

/// On a leg whose waypoint the path turns at by at most `max_turn_rad`, the policy observes the
/// world in the frame that moves with the velocity `v_p` at which the PMM plan from the present
/// state through the remaining waypoints passes the current one (times `speed_scale`). Its goal is
/// the point `p_wp − v_p·τ` (τ the PMM time from the state to the waypoint at `v_p`) and its
/// velocity `v − v_p`, so a hover at that moving point is a pass of the waypoint at `v_p` (only
/// the drag differs between the frames). Re-planned at every control step; off on the last leg,
/// so single goals fly exactly as without it.
#[derive(Debug, Clone, PartialEq)]
pub struct PassingFrame {
    /// Factor on the PMM passing velocity (dimensionless, > 0).
    pub speed_scale: f64,
    /// Largest turn of the path at the waypoint, between the leg that reaches it (from the start or
    /// the previous waypoint) and the leg that leaves it, at which the frame is used [rad].
    pub max_turn_rad: f64,
    /// Time constant of the first-order filter on the frame between control steps [s] (0: none):
    /// the frame re-planned at each step from the measured state jumps where the plan's passing
    /// velocity changes quickly, and the hover policy answers each jump as a new start.
    pub filter_s: f64,
    /// Once the PMM time to the waypoint in the (filtered) frame is below this [s], the frame is
    /// held (moved on at its velocity, no longer re-planned) until the waypoint is switched away
    /// from or passed (0: never held): near the waypoint the plan from a state slightly off the
    /// path turns sharply.
    pub hold_s: f64,
    /// The planner's limits.
    pub limits: pmm::Limits,
    /// The planner's settings.
    pub pmm_cfg: pmm::PmmConfig,
}

impl PassingFrame {
    /// The frame with `speed_scale`, `max_turn_rad`, `filter_s` and `hold_s` (fields above) and
    /// the planner `pmm_cfg` (its own limits).
    pub fn new(speed_scale: f64, max_turn_rad: f64, filter_s: f64, hold_s: f64, pmm_cfg: &pmm::PmmConfig) -> Self {
        Self {
            speed_scale,
            max_turn_rad,
            filter_s,
            hold_s,
            limits: pmm::Limits::from_config(pmm_cfg),
            pmm_cfg: pmm_cfg.clone(),
        }
    }

    /// The moving goal and the frame's velocity `(p_wp − v_p·τ, v_p)` [m, m/s; world] for a
    /// vehicle at `pos_world` with `vel_world`, coming from `prev_world` (the start or the
    /// previous waypoint) to the waypoint `remaining[0]`, with `remaining[1..]` after it; `None`
    /// (fly to the waypoint itself) with fewer than two points left, at a sharper turn than
    /// `max_turn_rad`, or where the planner finds no plan.
    pub fn moving_goal(
        &self,
        pos_world: [f64; 3],
        vel_world: [f64; 3],
        prev_world: [f64; 3],
        remaining: &[[f64; 3]],
    ) -> Option<([f64; 3], [f64; 3])> {
        let (&wp, &next) = (remaining.first()?, remaining.get(1)?);
        if turn_angle_rad(prev_world, wp, next).is_none_or(|a| a > self.max_turn_rad) {
            return None;
        }
        let mut pts = Vec::with_capacity(remaining.len() + 1);
        pts.push(pos_world);
        pts.extend_from_slice(remaining);
        let plan = pmm::plan(&pts, vel_world, [0.0; 3], &self.limits, &self.pmm_cfg).ok()?;
        let vp = plan.waypoint_velocities().get(1)?.map(|x| x * self.speed_scale);
        let tau_s =
            pmm::segment_scanned(pos_world, vel_world, wp, vp, &self.limits, &self.pmm_cfg.ltd()).ok()?.duration_s();
        let goal = [wp[0] - vp[0] * tau_s, wp[1] - vp[1] * tau_s, wp[2] - vp[2] * tau_s];
        goal.iter().all(|x| x.is_finite()).then_some((goal, vp))
    }
}

/// The frame of the leg being flown, as the last control step left it.
#[derive(Debug, Clone, Copy, PartialEq)]
struct LegFrame {
    /// Index of the leg's waypoint in the flight's waypoints.
    index: usize,
    /// Time of the frame's goal and velocity [s]; for a held frame, the time it was held at.
    t_s: f64,
    goal_world: [f64; 3],
    vel_world: [f64; 3],
    held: bool,
    /// The vehicle passed the waypoint without switching (outside the switch radius): the frame is
    /// re-planned, and not held again, for the rest of the leg.
    passed: bool,
}

/// The passing frame from control step to control step: [`PassingFrame::moving_goal`] at each step,
/// filtered with time constant `filter_s` on each leg and held once the waypoint is less than
/// `hold_s` ahead (both [`PassingFrame`]). One per flight; [`PassingTracker::reset`] before the next.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PassingTracker {
    leg: Option<LegFrame>,
}

impl PassingTracker {
    /// Forgets the last leg (a new flight).
    pub fn reset(&mut self) {
        self.leg = None;
    }

    /// The moving goal and the frame's velocity `(goal_world, v_p_world)` [m, m/s] at `t_s` [s] for
    /// the leg to `remaining[0]` (index `index` in the flight's waypoints), with the arguments of
    /// [`PassingFrame::moving_goal`]; `None` where that leg is flown to the waypoint itself.
    #[allow(clippy::too_many_arguments)]
    pub fn moving_goal(
        &mut self,
        frame: &PassingFrame,
        t_s: f64,
        index: usize,
        pos_world: [f64; 3],
        vel_world: [f64; 3],
        prev_world: [f64; 3],
        remaining: &[[f64; 3]],
    ) -> Option<([f64; 3], [f64; 3])> {
        let Some(&wp) = remaining.first() else {
            self.leg = None;
            return None;
        };
        let mut last = self.leg.filter(|l| l.index == index);
        if let Some(l) = last.as_mut().filter(|l| l.held) {
            let dt = t_s - l.t_s;
            let ahead: f64 = (0..3).map(|k| (pos_world[k] - wp[k]) * l.vel_world[k]).sum();
            if ahead < 0.0 {
                return Some((std::array::from_fn(|k| l.goal_world[k] + l.vel_world[k] * dt), l.vel_world));
            }
            // Passed outside the switch radius: re-planned from here on, from the held frame's
            // present goal.
            l.goal_world = std::array::from_fn(|k| l.goal_world[k] + l.vel_world[k] * dt);
            l.t_s = t_s;
            l.held = false;
            l.passed = true;
        }
        let Some((fresh_goal, fresh_vel)) = frame.moving_goal(pos_world, vel_world, prev_world, remaining) else {
            self.leg = None;
            return None;
        };
        let (goal_world, vel_world, passed) = match last {
            Some(l) if frame.filter_s > 0.0 && t_s - l.t_s < frame.filter_s => {
                let dt = t_s - l.t_s;
                let a = dt / frame.filter_s;
                let predicted: [f64; 3] = std::array::from_fn(|k| l.goal_world[k] + l.vel_world[k] * dt);
                (
                    std::array::from_fn(|k| predicted[k] + a * (fresh_goal[k] - predicted[k])),
                    std::array::from_fn(|k| l.vel_world[k] + a * (fresh_vel[k] - l.vel_world[k])),
                    l.passed,
                )
            }
            // No filter, or the last frame older than its time constant: the frame itself.
            Some(l) => (fresh_goal, fresh_vel, l.passed),
            None => (fresh_goal, fresh_vel, false),
        };
        let speed = norm3(vel_world);
        let offset = norm3(std::array::from_fn(|k| wp[k] - goal_world[k]));
        let held = !passed && speed > 0.0 && offset < frame.hold_s * speed;
        self.leg = Some(LegFrame { index, t_s, goal_world, vel_world, held, passed });
        Some((goal_world, vel_world))
    }
}

/// The angle between the legs `a → b` and `b → c` [rad, in [0, π]]; `None` where a leg has no
/// length.
fn turn_angle_rad(a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> Option<f64> {
    let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let w = [c[0] - b[0], c[1] - b[1], c[2] - b[2]];
    let (nu, nw) = (norm3(u), norm3(w));
    if nu == 0.0 || nw == 0.0 {
        return None;
    }
    Some(((u[0] * w[0] + u[1] * w[1] + u[2] * w[2]) / (nu * nw)).clamp(-1.0, 1.0).acos())
}

fn norm3(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

#[cfg(test)]
mod tests {
    use super::{PassingFrame, PassingTracker};

    fn frame(filter_s: f64, hold_s: f64) -> PassingFrame {
        PassingFrame::new(0.9, std::f64::consts::FRAC_PI_4, filter_s, hold_s, &pmm::PmmConfig::default())
    }

    /// A vehicle on the x axis flying along a straight line through a waypoint at 10 m to the goal
    /// at 20 m, at `speed` m/s, at `t` s from `x0`.
    fn state(x0: f64, speed: f64, t: f64) -> ([f64; 3], [f64; 3]) {
        ([x0 + speed * t, 0.1, 0.0], [speed, 0.0, 0.0])
    }

    const LINE: [[f64; 3]; 2] = [[10.0, 0.0, 0.0], [20.0, 0.0, 0.0]];

    #[test]
    fn without_filter_and_hold_the_tracker_is_the_frame_of_each_step() {
        let f = frame(0.0, 0.0);
        let mut tr = PassingTracker::default();
        for i in 0..50 {
            let t = 0.01 * i as f64;
            let (p, v) = state(0.0, 8.0, t);
            let want = f.moving_goal(p, v, [0.0; 3], &LINE);
            assert!(want.is_some());
            assert_eq!(tr.moving_goal(&f, t, 0, p, v, [0.0; 3], &LINE), want, "step {i}");
        }
    }

    #[test]
    fn the_filter_follows_a_jump_of_the_frame_at_dt_over_its_time_constant() {
        let f = frame(0.2, 0.0);
        let mut tr = PassingTracker::default();
        // The first step of a leg: the frame itself.
        let (p0, v0) = state(0.0, 0.0, 0.0);
        let first = tr.moving_goal(&f, 0.0, 0, p0, v0, [0.0; 3], &LINE).unwrap();
        assert_eq!(Some(first), f.moving_goal(p0, v0, [0.0; 3], &LINE));
        // The vehicle jumps to 12 m/s: the fresh frame changes; the filtered one moves a tenth
        // of the way (dt 0.02 s over 0.2 s) from its prediction to it.
        let (p1, v1) = ([1.0, 0.1, 0.0], [12.0, 0.0, 0.0]);
        let fresh = f.moving_goal(p1, v1, [0.0; 3], &LINE).unwrap();
        let (g, vp) = tr.moving_goal(&f, 0.02, 0, p1, v1, [0.0; 3], &LINE).unwrap();
        for k in 0..3 {
            let predicted = first.0[k] + first.1[k] * 0.02;
            assert!((g[k] - (predicted + 0.1 * (fresh.0[k] - predicted))).abs() < 1e-12, "goal {k}");
            assert!((vp[k] - (first.1[k] + 0.1 * (fresh.1[k] - first.1[k]))).abs() < 1e-12, "velocity {k}");
        }
        assert!((vp[0] - fresh.1[0]).abs() > 0.1, "the jump is filtered: {vp:?} vs {:?}", fresh.1);
        // A new leg (the next waypoint's index) starts from its own frame again.
        let next = tr.moving_goal(&f, 0.04, 1, p1, v1, [0.0; 3], &LINE);
        assert_eq!(next, Some(fresh));
        // The last leg has no frame.
        assert_eq!(tr.moving_goal(&f, 0.06, 2, p1, v1, LINE[0], &LINE[1..]), None);
    }

    #[test]
    fn the_frame_is_held_near_the_waypoint_until_it_is_passed() {
        let f = frame(0.0, 0.3);
        let mut tr = PassingTracker::default();
        let speed = 15.0;
        let (mut held_at, mut held_frame) = (None, None);
        for i in 0..60 {
            let t = 0.01 * i as f64;
            let (p, v) = state(2.0, speed, t);
            let got = tr.moving_goal(&f, t, 0, p, v, [0.0; 3], &LINE).unwrap();
            match (held_at, held_frame) {
                (None, _) => {
                    let offset = ((LINE[0][0] - got.0[0]).powi(2) + got.0[1].powi(2) + got.0[2].powi(2)).sqrt();
                    let s = (got.1[0].powi(2) + got.1[1].powi(2) + got.1[2].powi(2)).sqrt();
                    if offset < 0.3 * s {
                        (held_at, held_frame) = (Some(t), Some(got));
                    } else {
                        assert_eq!(Some(got), f.moving_goal(p, v, [0.0; 3], &LINE), "step {i}: re-planned");
                    }
                }
                (Some(t0), Some((g0, v0))) if p[0] < LINE[0][0] => {
                    // Held: moved on at its velocity, whatever the vehicle does.
                    let want: [f64; 3] = std::array::from_fn(|k| g0[k] + v0[k] * (t - t0));
                    assert_eq!(got, (want, v0), "step {i}: held");
                }
                _ => {
                    // Passed without a switch: re-planned (from the held goal, no filter here).
                    assert_eq!(Some(got), f.moving_goal(p, v, [0.0; 3], &LINE), "step {i}: after the pass");
                }
            }
        }
        let t0 = held_at.expect("held before the waypoint");
        assert!(t0 > 0.05 && t0 < 0.53, "held at {t0} s (re-planned before; the waypoint at 0.53 s)");
    }
}
