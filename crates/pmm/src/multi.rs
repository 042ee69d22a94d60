//! Many waypoints: waypoint velocities by gradient descent on the total time.
//!
//! The total time is the sum of the segment durations, and each segment's duration depends only
//! on its two boundary velocities, so the descent works one waypoint at a time (a "sweep" visits
//! every interior waypoint once): the gradient of the two neighbouring segments' durations with
//! respect to the waypoint's velocity ([`crate::segment`] gives it), a step of `α` against it,
//! clipped to the per-axis speed limit, kept only if the two durations' sum shrinks; otherwise
//! that waypoint's `α` is multiplied by the reduction factor and the step retried, until `α` falls
//! below its minimum; after a successful step it is doubled. A run ends after its sweep budget or when a sweep gains less than
//! `dt_precision_s`.
//!
//! Run 1 solves the segments in the fixed equal-acceleration box (cheap); run 2 re-decomposes the
//! thrust (LTD) of every segment it touches, warm-started from that segment's last box.
//!
//! Initial velocities: at each interior waypoint and per axis, zero if the incoming and outgoing
//! legs move in opposite directions on that axis, otherwise the leg direction times
//! `min(√(a |d_in|), √(a |d_out|))` (`a` the equal-box acceleration, `d` the legs' axis lengths;
//! √(a d) is the peak speed of a rest-to-rest leg of length d), clipped to `max_vel`.
//!
//! Consecutive duplicate waypoints are merged before planning and given back as zero-duration
//! segments, so the result has one segment per input leg.

use crate::segment::{self, check_vec, check_vel, equal_box, Segment3, Solved};
use crate::{Limits, PmmConfig, PmmError, Sample};

/// A planned multi-waypoint trajectory.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    segments: Vec<Segment3>,
    /// Start time of each segment (s), plus the total at the end.
    starts_s: Vec<f64>,
    segment_times_s: Vec<f64>,
    waypoint_velocities: Vec<[f64; 3]>,
}

impl Trajectory {
    /// Total duration (s).
    pub fn total_time_s(&self) -> f64 {
        *self.starts_s.last().unwrap_or(&0.0)
    }

    /// Duration of each segment (s), one per consecutive waypoint pair.
    pub fn segment_times_s(&self) -> &[f64] {
        &self.segment_times_s
    }

    /// Velocity at each waypoint (m/s, world), the start and end included.
    pub fn waypoint_velocities(&self) -> &[[f64; 3]] {
        &self.waypoint_velocities
    }

    /// The segments.
    pub fn segments(&self) -> &[Segment3] {
        &self.segments
    }

    /// State at `t_s` seconds after the start (O(log n) segment look-up, then constant time).
    /// Before 0: the start state; at or after the end: the end state with zero acceleration.
    pub fn sample(&self, t_s: f64) -> Sample {
        let n = self.segments.len();
        if t_s >= self.total_time_s() {
            return self.segments[n - 1].sample(f64::INFINITY);
        }
        // Last segment whose start is <= t (skipping zero-length segments naturally).
        let idx = self.starts_s[..n].partition_point(|&s| s <= t_s).saturating_sub(1);
        self.segments[idx].sample(t_s - self.starts_s[idx])
    }
}

/// Checks the inputs of [`plan`].
fn validate(
    waypoints: &[[f64; 3]],
    start_vel: &[f64; 3],
    end_vel: &[f64; 3],
    limits: &Limits,
    opts: &PmmConfig,
) -> Result<(), PmmError> {
    limits.validate()?;
    opts.validate()?;
    if waypoints.len() < 2 {
        return Err(PmmError::Invalid { field: "waypoints", reason: "needs at least two waypoints (start and end)" });
    }
    for (i, w) in waypoints.iter().enumerate() {
        if !w.iter().all(|x| x.is_finite()) {
            return Err(PmmError::InvalidAt { field: "waypoints", index: i, reason: "must be finite" });
        }
    }
    check_vec(start_vel, "start_velocity")?;
    check_vec(end_vel, "end_velocity")?;
    check_vel(start_vel, "start_velocity", limits)?;
    check_vel(end_vel, "end_velocity", limits)?;
    Ok(())
}

/// Plans a minimum-time trajectory through `waypoints` (start and end included) from `start_vel`
/// to `end_vel` (which may be non-zero).
pub fn plan(
    waypoints: &[[f64; 3]],
    start_vel: [f64; 3],
    end_vel: [f64; 3],
    limits: &Limits,
    opts: &PmmConfig,
) -> Result<Trajectory, PmmError> {
    validate(waypoints, &start_vel, &end_vel, limits, opts)?;
    // Merge consecutive duplicates (keep at least two points).
    let mut pts: Vec<[f64; 3]> = Vec::with_capacity(waypoints.len());
    let mut map: Vec<usize> = Vec::with_capacity(waypoints.len()); // input index -> merged index
    for w in waypoints {
        if pts.last() != Some(w) {
            pts.push(*w);
        }
        map.push(pts.len() - 1);
    }
    if pts.len() == 1 {
        pts.push(pts[0]);
        let last = map.len() - 1;
        map[last] = 1;
    }
    let n = pts.len();
    let ltd = opts.ltd();
    let box0 = equal_box(limits);

    let mut vel = initial_velocities(&pts, &start_vel, &end_vel, limits, &box0);
    let solve_seg = |i: usize, vel: &[[f64; 3]], boxu: &[f64; 3], with_ltd: bool| -> Result<Solved, PmmError> {
        segment::solve(
            &pts[i],
            &vel[i],
            &pts[i + 1],
            &vel[i + 1],
            limits,
            boxu,
            if with_ltd { Some(&ltd) } else { None },
        )
    };
    let mut segs: Vec<Solved> = (0..n - 1).map(|i| solve_seg(i, &vel, &box0, false)).collect::<Result<_, _>>()?;
    if n > 2 {
        let run1 = Run {
            alpha: opts.run1_alpha,
            reduction: opts.run1_reduction,
            min_alpha: opts.run1_min_alpha,
            sweeps: opts.run1_sweeps,
        };
        descend(
            &mut vel,
            &mut segs,
            &run1,
            false,
            opts.dt_precision_s,
            limits,
            &|i, v, b| solve_seg(i, v, b, false),
            &box0,
        )?;
    }
    // Run 2: LTD on every segment, then descend.
    for (i, s) in segs.iter_mut().enumerate() {
        *s = solve_seg(i, &vel, &box0, true)?;
    }
    if n > 2 {
        let run2 = Run {
            alpha: opts.run2_alpha,
            reduction: opts.run2_reduction,
            min_alpha: opts.run2_min_alpha,
            sweeps: opts.run2_sweeps,
        };
        descend(
            &mut vel,
            &mut segs,
            &run2,
            true,
            opts.dt_precision_s,
            limits,
            &|i, v, b| solve_seg(i, v, b, true),
            &box0,
        )?;
    }

    // Expand back to the input's waypoint list.
    let mut segments = Vec::with_capacity(waypoints.len() - 1);
    let mut waypoint_velocities = Vec::with_capacity(waypoints.len());
    for &m in &map {
        waypoint_velocities.push(vel[m]);
    }
    for j in 0..waypoints.len() - 1 {
        let (a, b) = (map[j], map[j + 1]);
        if a == b {
            // Zero-length leg: a zero-duration segment holding the waypoint and its velocity.
            let mut s = Segment3::default();
            for i in 0..3 {
                s.axes[i] = crate::axis::AxisProfile {
                    p0: pts[a][i],
                    v0: vel[a][i],
                    p1: pts[a][i],
                    v1: vel[a][i],
                    ..Default::default()
                };
            }
            segments.push(s);
        } else {
            segments.push(segs[a].seg);
        }
    }
    // A start equal to the end at rest: the padding point stands for the same waypoint.
    let segment_times_s: Vec<f64> = segments.iter().map(|s| s.duration_s()).collect();
    let mut starts_s = Vec::with_capacity(segments.len() + 1);
    let mut acc = 0.0;
    starts_s.push(0.0);
    for t in &segment_times_s {
        acc += t;
        starts_s.push(acc);
    }
    Ok(Trajectory { segments, starts_s, segment_times_s, waypoint_velocities })
}

fn initial_velocities(
    pts: &[[f64; 3]],
    v0: &[f64; 3],
    v1: &[f64; 3],
    limits: &Limits,
    box0: &[f64; 3],
) -> Vec<[f64; 3]> {
    let n = pts.len();
    let mut vel = vec![[0.0; 3]; n];
    vel[0] = *v0;
    vel[n - 1] = *v1;
    let acc = [box0[0], box0[1], box0[2] - limits.g_mps2];
    for j in 1..n.saturating_sub(1) {
        for i in 0..3 {
            let din = pts[j][i] - pts[j - 1][i];
            let dout = pts[j + 1][i] - pts[j][i];
            if din * dout > 0.0 {
                let s = (acc[i] * din.abs()).sqrt().min((acc[i] * dout.abs()).sqrt()).min(limits.max_vel_mps);
                vel[j][i] = din.signum() * s;
            }
            // No slower than braking from the previous waypoint's velocity allows: a fast start
            // (a plan re-made in flight) cannot stop at the first waypoint, and the descent below
            // does not climb out of the overshoot-and-return profile that such a guess starts in
            // (5.3 m to a waypoint at 21.7 m/s: 2.95 s through the remaining waypoints of the line
            // instead of 1.5 s).
            let prev = vel[j - 1][i];
            if prev * din > 0.0 {
                let floor = (prev * prev - 2.0 * acc[i] * din.abs()).max(0.0).sqrt().min(limits.max_vel_mps);
                if vel[j][i].abs() < floor {
                    vel[j][i] = din.signum() * floor;
                }
            }
        }
    }
    vel
}

/// Factor on a waypoint's step after a successful step. Not in the reference (whose steps only
/// shrink). Measured during development (before the finite-difference retry existed): S_line
/// 2.3192 s without it, 2.2132 s with it (reference 2.3001 s); see docs/PMM.md.
const GROWTH: f64 = 2.0;

struct Run {
    alpha: f64,
    reduction: f64,
    min_alpha: f64,
    sweeps: u32,
}

/// Solves segment `i` with the given waypoint velocities and start acceleration box.
type SolveFn<'a> = dyn Fn(usize, &[[f64; 3]], &[f64; 3]) -> Result<Solved, PmmError> + 'a;

#[allow(clippy::too_many_arguments)]
fn descend(
    vel: &mut [[f64; 3]],
    segs: &mut [Solved],
    run: &Run,
    ltd: bool,
    dt_precision_s: f64,
    limits: &Limits,
    solve: &SolveFn<'_>,
    box0: &[f64; 3],
) -> Result<(), PmmError> {
    let n = vel.len();
    let vmax = limits.max_vel_mps;
    let mut alpha = vec![run.alpha; n];
    let mut trial = vel.to_vec();
    // Each segment's duration gradient, computed when first needed and kept until the segment is
    // replaced (a waypoint whose step failed leaves its segments, and so their gradients, as
    // they were for its neighbours).
    let mut grads: Vec<Option<([f64; 3], [f64; 3])>> = vec![None; n - 1];
    let gradient = |grads: &mut [Option<([f64; 3], [f64; 3])>], k: usize, segs: &[Solved]| {
        *grads[k].get_or_insert_with(|| segs[k].gradient(limits, ltd, [k > 0, k + 2 < n]))
    };
    for _sweep in 0..run.sweeps {
        let mut gain = 0.0;
        let mut active = false;
        for j in 1..n - 1 {
            if alpha[j] < run.min_alpha {
                continue;
            }
            active = true;
            let mut grad = {
                let (_, g_in) = gradient(&mut grads, j - 1, segs);
                let (g_out, _) = gradient(&mut grads, j, segs);
                [g_in[0] + g_out[0], g_in[1] + g_out[1], g_in[2] + g_out[2]]
            };
            // An axis at rest on which neither neighbouring leg moves stays at rest: moving it can
            // only cost thrust, and any "gain" would come from the LTD tolerance (this keeps
            // planar problems planar).
            let mut idle = [false; 3];
            for (i, flag) in idle.iter_mut().enumerate() {
                let (a, b) = (&segs[j - 1].seg.axes[i], &segs[j].seg.axes[i]);
                *flag = a.p0 == a.p1 && b.p0 == b.p1 && a.v0 == 0.0 && b.v1 == 0.0 && vel[j][i] == 0.0;
                if *flag {
                    grad[i] = 0.0;
                }
            }
            if grad.iter().all(|&x| x == 0.0) {
                alpha[j] = 0.0;
                continue;
            }
            let old = segs[j - 1].seg.duration_s() + segs[j].seg.duration_s();
            let mut fd_used = !ltd;
            while alpha[j] >= run.min_alpha {
                let mut v = vel[j];
                for i in 0..3 {
                    v[i] = (v[i] - alpha[j] * grad[i]).clamp(-vmax, vmax);
                }
                trial[j - 1] = vel[j - 1];
                trial[j] = v;
                trial[j + 1] = vel[j + 1];
                let b_in = if ltd { segs[j - 1].boxu } else { *box0 };
                let b_out = if ltd { segs[j].boxu } else { *box0 };
                let a = solve(j - 1, &trial, &b_in)?;
                let b = solve(j, &trial, &b_out)?;
                let new = a.seg.duration_s() + b.seg.duration_s();
                if new < old {
                    vel[j] = v;
                    segs[j - 1] = a;
                    segs[j] = b;
                    grads[j - 1] = None;
                    grads[j] = None;
                    gain += old - new;
                    alpha[j] *= GROWTH;
                    break;
                }
                if !fd_used {
                    // The implicit-function gradient assumes the decomposition's fixed point and a
                    // smooth fit; where its step fails, retry once with finite differences of the
                    // two LTD solves (warm-started from their boxes) before shrinking the step.
                    fd_used = true;
                    let h = 1e-4;
                    for i in 0..3 {
                        if idle[i] {
                            // Its gradient stays zero: the two solves would be discarded.
                            grad[i] = 0.0;
                            continue;
                        }
                        trial[j - 1] = vel[j - 1];
                        trial[j] = vel[j];
                        trial[j + 1] = vel[j + 1];
                        let step = if trial[j][i] + h <= vmax { h } else { -h };
                        trial[j][i] += step;
                        let a = solve(j - 1, &trial, &segs[j - 1].boxu)?;
                        let b = solve(j, &trial, &segs[j].boxu)?;
                        grad[i] = (a.seg.duration_s() + b.seg.duration_s() - old) / step;
                    }
                    continue;
                }
                alpha[j] *= run.reduction;
            }
        }
        if !active || gain < dt_precision_s {
            break;
        }
    }
    Ok(())
}
