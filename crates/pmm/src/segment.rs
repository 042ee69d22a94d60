//! Three axes, one segment: synchronisation and limited thrust decomposition (LTD).
//!
//! # Thrust box
//! The mass-normalised thrust is `f = a − g_vec` with `g_vec = (0, 0, −g)` (world, z up), limited
//! to `‖f‖ ≤ F` (`F` = `max_acc_norm_mps2`). We split the ball into a per-axis box of thrust
//! magnitudes `u = (ux, uy, uz)` with `‖u‖ = F` and `uz ≥ g`; the acceleration intervals are
//! `x, y: [−ux, ux]`, `z: [−uz − g, uz − g]`. Whatever phase each axis is in at a given time,
//! every thrust component stays within its box side (scaling an axis's accelerations by `k ∈ (0,1]`
//! or coasting keeps `|a_z + g| ≤ uz` because `uz ≥ g`), so `‖f‖ ≤ ‖u‖ = F` holds at every instant,
//! not only at the phase ends.
//!
//! # Synchronisation
//! Each axis's minimum time `T_i(u_i)` is computed; the slowest sets `T = max T_i`, and every other
//! axis is re-fitted to last exactly `T` with its accelerations scaled by one `k_i ∈ (0, 1]`
//! ([`crate::axis::fit_duration`]). If some axis has no such `k` (its feasible durations have a gap
//! containing `T`), `T` is increased (geometric search, then bisection to 1e-9 relative) to the
//! shortest duration found at which every axis fits.
//!
//! # Limited thrust decomposition
//! Start from equal accelerations `a` on every axis, `2a² + (a + g)² = F²` (box
//! `u = (a, a, a + g)`, a ≈ 15.999 m/s² for F = 34.32, g = 9.8066). After a synchronised solve, the
//! thrust actually used on each axis, `w_i = max |a_phase + g_i|` over its phases, lies inside the
//! box; rescaling `w` onto the sphere (`u ← w F/‖w‖`) moves the thrust that the faster axes leave
//! unused to the slower ones. Repeat until `F − ‖w‖ ≤ ltd_precision` or `ltd_max_iter` solves. The
//! fixed point has every moving axis at its full box side with equal minimum times, which is the
//! least duration over all boxes on the sphere (each `T_i` decreases in `u_i`). The best solve seen
//! is returned. For rest-to-rest segments the first rescale already lands on the fixed point
//! (`T_i ∝ √(d_i/u_i)`).
//!
//! # Starting box
//! [`segment`] and [`state_to_state`] start LTD from `newton_box`: secant steps on the per-axis
//! minimum times alone (closed form, ~15× cheaper than a synchronised solve) to the box where every
//! moving axis takes the same time, which is the fixed point above. LTD then needs ~2.1 solves
//! instead of ~7.6 (docs/PMM.md). The multi-waypoint optimiser warm-starts each segment from its
//! previous box instead.

use crate::axis::{self, AxisBounds, AxisProfile};
use crate::{Limits, PmmError, Sample};

/// One synchronised three-axis segment. `Copy`, allocation-free to build and to sample.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Segment3 {
    /// The x, y, z profiles; all last [`Segment3::duration_s`].
    pub axes: [AxisProfile; 3],
    duration_s: f64,
}

impl Segment3 {
    /// Duration of the segment (s).
    #[inline]
    pub fn duration_s(&self) -> f64 {
        self.duration_s
    }

    /// Position, velocity and acceleration `t` seconds after the segment's start, in constant time.
    /// Before 0: the start state; at or after the end: the end state with zero acceleration (at
    /// rest when the end velocity is zero).
    #[inline]
    pub fn sample(&self, t_s: f64) -> Sample {
        let mut s = Sample::default();
        // Each axis's own duration may differ from the segment's by round-off: at or after the
        // segment's end every axis reports its exact end state.
        let t_s = if t_s >= self.duration_s { f64::INFINITY } else { t_s };
        for (i, ax) in self.axes.iter().enumerate() {
            let (p, v, a) = ax.sample(t_s);
            s.p[i] = p;
            s.v[i] = v;
            s.a[i] = a;
        }
        s
    }

    /// Start position (m, world).
    pub fn start_pos(&self) -> [f64; 3] {
        [self.axes[0].p0, self.axes[1].p0, self.axes[2].p0]
    }

    /// End position (m, world).
    pub fn end_pos(&self) -> [f64; 3] {
        [self.axes[0].p1, self.axes[1].p1, self.axes[2].p1]
    }

    /// End velocity (m/s, world).
    pub fn end_vel(&self) -> [f64; 3] {
        [self.axes[0].v1, self.axes[1].v1, self.axes[2].v1]
    }
}

/// LTD settings (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LtdSettings {
    /// Stop when the used thrust norm is within this of the limit (m/s²).
    pub precision_mps2: f64,
    /// Most synchronised solves per segment.
    pub max_iter: u32,
}

impl Default for LtdSettings {
    fn default() -> Self {
        Self { precision_mps2: 0.01, max_iter: 20 }
    }
}

/// The equal-acceleration thrust box: `2a² + (a + g)² = F²` ⇒ `a = (−g + √(3F² − 2g²))/3`.
#[inline]
pub fn equal_box(limits: &Limits) -> [f64; 3] {
    let (f, g) = (limits.max_acc_norm_mps2, limits.g_mps2);
    let a = (-g + (3.0 * f * f - 2.0 * g * g).sqrt()) / 3.0;
    [a, a, a + g]
}

/// Smallest box side kept (m/s²): keeps the acceleration intervals non-degenerate.
const MIN_SIDE: f64 = 1e-6;

#[inline]
fn bounds_of(boxu: &[f64; 3], limits: &Limits) -> [AxisBounds; 3] {
    let g = limits.g_mps2;
    let v = limits.max_vel_mps;
    let bx = AxisBounds { acc_lo_mps2: -boxu[0].max(MIN_SIDE), acc_hi_mps2: boxu[0].max(MIN_SIDE), vel_max_mps: v };
    let by = AxisBounds { acc_lo_mps2: -boxu[1].max(MIN_SIDE), acc_hi_mps2: boxu[1].max(MIN_SIDE), vel_max_mps: v };
    let bz = AxisBounds { acc_lo_mps2: -boxu[2] - g, acc_hi_mps2: (boxu[2] - g).max(MIN_SIDE), vel_max_mps: v };
    [bx, by, bz]
}

/// A solved segment with what the optimiser needs: the box it was solved in and each axis's
/// minimum-time profile in that box.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Solved {
    pub seg: Segment3,
    pub boxu: [f64; 3],
    pub tmin: [AxisProfile; 3],
}

/// Synchronised solve in a fixed box.
fn sync_in_box(
    p0: &[f64; 3],
    v0: &[f64; 3],
    p1: &[f64; 3],
    v1: &[f64; 3],
    boxu: &[f64; 3],
    limits: &Limits,
) -> Result<Solved, PmmError> {
    sync_in_box_with(p0, v0, p1, v1, boxu, limits, true)
}

/// [`sync_in_box`]; `edges` false skips the gap-edge candidates and searches (the tests compare
/// the two).
#[allow(clippy::too_many_arguments)]
fn sync_in_box_with(
    p0: &[f64; 3],
    v0: &[f64; 3],
    p1: &[f64; 3],
    v1: &[f64; 3],
    boxu: &[f64; 3],
    limits: &Limits,
    edges: bool,
) -> Result<Solved, PmmError> {
    #[cfg(test)]
    NSOLVES.with(|c| c.set(c.get() + 1));
    let b = bounds_of(boxu, limits);
    let mut tmin = [AxisProfile::default(); 3];
    let mut t = 0.0f64;
    for i in 0..3 {
        tmin[i] = axis::min_time(p0[i], v0[i], p1[i], v1[i], &b[i])
            .ok_or(PmmError::NoSolution { what: "one-axis minimum-time profile" })?;
        t = t.max(tmin[i].duration_s());
    }
    let fit_axis = |i: usize, t: f64| -> Option<(AxisProfile, f64)> {
        if tmin[i].duration_s() == t {
            Some((tmin[i], 1.0))
        } else {
            axis::fit_duration(p0[i], v0[i], p1[i], v1[i], &b[i], t)
        }
    };
    // Fits every axis to `t`; on failure returns the first axis that did not fit.
    let try_fit = |t: f64| -> Result<([AxisProfile; 3], [f64; 3]), usize> {
        let mut prof = [AxisProfile::default(); 3];
        let mut k = [1.0; 3];
        for i in 0..3 {
            let (p, ki) = fit_axis(i, t).ok_or(i)?;
            prof[i] = p;
            k[i] = ki;
        }
        Ok((prof, k))
    };
    let (prof, t) = match try_fit(t) {
        Ok((p, _)) => (p, t),
        Err(bad) => {
            let edge = edges
                .then(|| edge_fit(t, bad, &fit_axis, &try_fit, |i| axis::gap_edges(p0[i], v0[i], p1[i], v1[i], &b[i])))
                .flatten();
            match edge {
                Some(found) => found,
                None => gap_search(t, bad, &fit_axis, &try_fit)?,
            }
        }
    };
    Ok(Solved { seg: Segment3 { axes: prof, duration_s: t }, boxu: *boxu, tmin })
}

/// Profiles of the three axes fitted to one duration, and their scales.
type Fit3 = ([AxisProfile; 3], [f64; 3]);

/// Relative nudges above a gap edge tried in [`edge_fit`] (the edge itself, computed in floating
/// point, may fall a rounding error inside the gap).
const EDGE_NUDGES: [f64; 3] = [0.0, 1e-12, 1e-10];

/// The shortest duration above `t` at which every axis fits, found among the axes' gap edges
/// ([`axis::gap_edges`]), each tried as is and nudged up by [`EDGE_NUDGES`]; the failing axis
/// `bad` is tested first (cheap). `None` when no edge fits (then [`gap_search`] decides).
fn edge_fit(
    t: f64,
    bad: usize,
    fit_axis: &dyn Fn(usize, f64) -> Option<(AxisProfile, f64)>,
    try_fit: &dyn Fn(f64) -> Result<Fit3, usize>,
    edges_of: impl Fn(usize) -> [Option<f64>; 9],
) -> Option<([AxisProfile; 3], f64)> {
    let mut edges = [f64::INFINITY; 27];
    let mut n = 0;
    for i in 0..3 {
        for e in edges_of(i).into_iter().flatten() {
            if e > t && e.is_finite() {
                edges[n] = e;
                n += 1;
            }
        }
    }
    let edges = &mut edges[..n];
    edges.sort_by(f64::total_cmp);
    for &e in edges.iter() {
        for nudge in EDGE_NUDGES {
            let te = e * (1.0 + nudge);
            if fit_axis(bad, te).is_some() {
                if let Ok((p, _)) = try_fit(te) {
                    return Some((p, te));
                }
            }
        }
    }
    None
}

/// Axis `bad` cannot take exactly `t` (a gap in its feasible durations) and no gap edge fits:
/// searches longer durations geometrically, testing the failing axis first (cheap), then all
/// axes, and bisects down to the gap's edge (1e-9 relative).
fn gap_search(
    t: f64,
    mut bad: usize,
    fit_axis: &dyn Fn(usize, f64) -> Option<(AxisProfile, f64)>,
    try_fit: &dyn Fn(f64) -> Result<Fit3, usize>,
) -> Result<([AxisProfile; 3], f64), PmmError> {
    let mut lo = t;
    let mut step = 1e-3 * t.max(1e-3);
    let mut found = None;
    for _ in 0..80 {
        let hi = lo + step;
        if fit_axis(bad, hi).is_some() {
            match try_fit(hi) {
                Ok(pk) => {
                    found = Some((hi, pk));
                    break;
                }
                Err(other) => bad = other,
            }
        }
        lo = hi;
        step *= 2.0;
    }
    let (mut hi, mut pk) = found.ok_or(PmmError::NoSolution { what: "synchronised three-axis segment" })?;
    // Bisect down to the gap's edge (1e-9 relative).
    for _ in 0..60 {
        if hi - lo <= 1e-9 * hi {
            break;
        }
        let mid = 0.5 * (lo + hi);
        if fit_axis(bad, mid).is_none() {
            lo = mid;
            continue;
        }
        match try_fit(mid) {
            Ok(x) => {
                hi = mid;
                pk = x;
            }
            Err(other) => {
                bad = other;
                lo = mid;
            }
        }
    }
    Ok((pk.0, hi))
}

/// Smallest share of the thrust limit every box side keeps (x, y: `u_i ≥ SIDE_FLOOR·F`;
/// z: `u_z ≥ g + SIDE_FLOOR·F`). An idle axis thus keeps 0.1 % of the limit (on a pure x move the
/// z floor costs x ≈ 0.06 % of its acceleration, 0.03 % of time), so a later change of its boundary
/// velocities never meets
/// a near-zero acceleration interval.
const SIDE_FLOOR: f64 = 1e-3;

/// `max(λ w_i, floor_i)` with `λ` such that the result lies on the thrust sphere `‖u‖ = F`.
fn onto_sphere(w: &[f64; 3], limits: &Limits) -> [f64; 3] {
    let f = limits.max_acc_norm_mps2;
    let m = SIDE_FLOOR * f;
    let floor = [m, m, limits.g_mps2 + m];
    let w = [w[0].max(0.0), w[1].max(0.0), w[2].max(0.0)];
    let nw = (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt();
    if nw == 0.0 {
        return equal_box(limits);
    }
    let mut lambda = f / nw;
    for _ in 0..4 {
        let (mut fixed2, mut free2) = (0.0, 0.0);
        for i in 0..3 {
            if lambda * w[i] <= floor[i] {
                fixed2 += floor[i] * floor[i];
            } else {
                free2 += w[i] * w[i];
            }
        }
        if free2 == 0.0 || fixed2 >= f * f {
            break;
        }
        let next = ((f * f - fixed2) / free2).sqrt();
        if next == lambda {
            break;
        }
        lambda = next;
    }
    let u = [(lambda * w[0]).max(floor[0]), (lambda * w[1]).max(floor[1]), (lambda * w[2]).max(floor[2])];
    // Guard the sphere: round-off or an inconsistent fixed set could leave ‖u‖ slightly above F.
    let nu = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
    if nu > f {
        let s = f / nu;
        [u[0] * s, u[1] * s, u[2] * s]
    } else {
        u
    }
}

/// Thrust magnitude actually used per axis (`max |a + g_i|` over the phases of positive length).
#[inline]
fn used_thrust(seg: &Segment3, g: f64) -> [f64; 3] {
    let mut w = [0.0; 3];
    for (i, ax) in seg.axes.iter().enumerate() {
        let gi = if i == 2 { g } else { 0.0 };
        let (acc, n) = ax.used_accels();
        let mut m = gi.abs();
        for a in &acc[..n] {
            m = m.max((a + gi).abs());
        }
        w[i] = m;
    }
    w
}

/// Number of durations [`try_shorter_boxes`] tries between its lower bound and the LTD result.
const SCAN_STEPS: usize = 48;

/// [`try_shorter_boxes`] scans only where the LTD time exceeds the axes' longest minimum time by this
/// factor.
const SCAN_ABOVE_BOUND: f64 = 1.3;

/// Most boxes [`try_shorter_boxes`] has solved before it gives up.
const SCAN_TRIES: usize = 4;

/// Offers `try_box` the boxes in which the segment may have a synchronised solution shorter than
/// `t_found_s` [s], shortest duration first, until it accepts one (returns true) or
/// [`SCAN_TRIES`] were offered. LTD is a fixed-point iteration and can settle on a long solution
/// (an axis that overshoots and returns) where a short one exists in another box, e.g. from a
/// moving start just before the end point, where one axis needs most of the thrust (a segment from
/// a state on a minimum-time plan 0.02 s before its end took 1.58 s from the equal box). Each axis
/// is fitted alone with the whole thrust limit to a duration `T` of a geometric scan from the
/// longest of the axes' minimum times towards `t_found_s`; a `T` whose thrusts `w_i(T)` fit the
/// limit (`Σ w_i² ≤ F²`, or nearly, at a local least) gives the box `w(T)`. Allocates nothing.
fn try_shorter_boxes(
    p0: &[f64; 3],
    v0: &[f64; 3],
    p1: &[f64; 3],
    v1: &[f64; 3],
    limits: &Limits,
    t_found_s: f64,
    mut try_box: impl FnMut(&[f64; 3]) -> bool,
) {
    let f = limits.max_acc_norm_mps2;
    let g = limits.g_mps2;
    let full = bounds_of(&[f, f, f], limits);
    let mut lb = 0.0f64;
    for i in 0..3 {
        let Some(p) = axis::min_time(p0[i], v0[i], p1[i], v1[i], &full[i]) else { return };
        lb = lb.max(p.duration_s());
    }
    // A segment whose LTD time is within 30 % of that bound has no much shorter solution to find:
    // skipping it keeps the cost down (docs/PMM.md, "Two solutions").
    if !(lb > 0.0 && lb * SCAN_ABOVE_BOUND < t_found_s) {
        return;
    }
    // h(T) = Σ w_i(T)² (infinite where an axis cannot last T): scanned, then refined by golden
    // section around its least value; the short solution's window can be a fraction of a per cent
    // of T wide.
    let need = |t: f64| -> Option<[f64; 3]> {
        let mut w = [0.0; 3];
        for i in 0..3 {
            let (prof, _) = axis::fit_duration(p0[i], v0[i], p1[i], v1[i], &full[i], t)?;
            let gi = if i == 2 { g } else { 0.0 };
            let (acc, n) = prof.used_accels();
            // The sides' floors count, as in [`onto_sphere`].
            w[i] = acc[..n].iter().fold(gi + SIDE_FLOOR * f, |m, a| m.max((a + gi).abs()));
        }
        Some(w)
    };
    let h = |t: f64| need(t).map_or(f64::INFINITY, |w| w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
    let golden = |mut a: f64, mut b: f64| -> (f64, f64) {
        let phi = 0.618_033_988_749_894_9;
        let (mut c, mut d) = (b - phi * (b - a), a + phi * (b - a));
        let (mut hc, mut hd) = (h(c), h(d));
        for _ in 0..30 {
            if hc < hd {
                b = d;
                d = c;
                hd = hc;
                c = b - phi * (b - a);
                hc = h(c);
            } else {
                a = c;
                c = d;
                hc = hd;
                d = a + phi * (b - a);
                hd = h(d);
            }
        }
        if hc < hd {
            (c, hc)
        } else {
            (d, hd)
        }
    };
    // Near the lower bound (where a short solution's window is narrow): the grid durations that fit
    // and every local least of h, from the shortest (at most `SCAN_TRIES` tried, a least within
    // 0.1 % of the limit included: the fit of least scale is not always the one of least thrust);
    // beyond it, the first grid duration that fits.
    let f2 = f * f;
    let mut tries = 0;
    let mut attempt = |t: f64, tries: &mut usize| -> bool {
        *tries += 1;
        need(t).is_some_and(|w| try_box(&w)) || *tries >= SCAN_TRIES
    };
    let hi = t_found_s.min(4.0 * lb);
    let grid: [f64; SCAN_STEPS + 1] = std::array::from_fn(|k| lb * (hi / lb).powf(k as f64 / SCAN_STEPS as f64));
    let vals: [f64; SCAN_STEPS + 1] = grid.map(h);
    for k in 0..=SCAN_STEPS {
        if vals[k] <= f2 {
            if attempt(grid[k], &mut tries) {
                return;
            }
            continue;
        }
        let left = if k > 0 { vals[k - 1] } else { f64::INFINITY };
        let right = if k < SCAN_STEPS { vals[k + 1] } else { f64::INFINITY };
        if vals[k].is_finite() && vals[k] <= left && vals[k] <= right {
            let (t, ht) = golden(grid[k.saturating_sub(1)], grid[(k + 1).min(SCAN_STEPS)]);
            if ht <= f2 * 1.001 && t < t_found_s && attempt(t, &mut tries) {
                return;
            }
        }
    }
    let far = t_found_s / hi;
    for k in 1..SCAN_STEPS {
        let t = hi * far.powf(k as f64 / SCAN_STEPS as f64);
        if h(t) <= f2 {
            attempt(t, &mut tries);
            return;
        }
    }
}

/// [`solve`] with LTD, then from the boxes of [`try_shorter_boxes`] until one gives a shorter
/// segment; the shortest. For the first solve of a segment (a warm-started solve stays near its basin).
pub(crate) fn solve_scanned(
    p0: &[f64; 3],
    v0: &[f64; 3],
    p1: &[f64; 3],
    v1: &[f64; 3],
    limits: &Limits,
    box0: &[f64; 3],
    ltd: &LtdSettings,
) -> Result<Solved, PmmError> {
    let mut best = solve(p0, v0, p1, v1, limits, box0, Some(ltd))?;
    let t_found_s = best.seg.duration_s;
    try_shorter_boxes(p0, v0, p1, v1, limits, t_found_s, |b| match solve(p0, v0, p1, v1, limits, b, Some(ltd)) {
        Ok(other) if other.seg.duration_s < best.seg.duration_s * (1.0 - 1e-9) => {
            best = other;
            true
        }
        _ => false,
    });
    Ok(best)
}

/// Solves one segment: synchronised in `box0` and, with `ltd`, refined by LTD from there.
pub(crate) fn solve(
    p0: &[f64; 3],
    v0: &[f64; 3],
    p1: &[f64; 3],
    v1: &[f64; 3],
    limits: &Limits,
    box0: &[f64; 3],
    ltd: Option<&LtdSettings>,
) -> Result<Solved, PmmError> {
    let box0 = onto_sphere(box0, limits);
    // A warm-started box that no longer suits the boundary velocities may leave no common time:
    // fall back to the equal box.
    let mut cur = match sync_in_box(p0, v0, p1, v1, &box0, limits) {
        Ok(s) => s,
        Err(_) => sync_in_box(p0, v0, p1, v1, &equal_box(limits), limits)?,
    };
    let Some(ltd) = ltd else { return Ok(cur) };
    let f = limits.max_acc_norm_mps2;
    let g = limits.g_mps2;
    let mut best = cur;
    for _ in 1..ltd.max_iter.max(1) {
        let w = used_thrust(&cur.seg, g);
        let norm = (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt();
        if f - norm <= ltd.precision_mps2 || cur.seg.duration_s == 0.0 {
            break;
        }
        let nb = onto_sphere(&w, limits);
        // The same box again (every side held at its floor or already at its use): the same
        // solve would follow, so this is LTD's end.
        if nb == cur.boxu {
            break;
        }
        cur = sync_in_box(p0, v0, p1, v1, &nb, limits)?;
        if cur.seg.duration_s < best.seg.duration_s {
            best = cur;
        }
    }
    Ok(best)
}

impl Solved {
    /// Gradients of the segment duration with respect to the start and end velocities (s per
    /// m/s).
    ///
    /// Without LTD (fixed box) the slowest axis alone sets the duration. With LTD the duration
    /// `T` at the decomposition's fixed point solves `Σ_i w_i(T, v)² = F²`, where `w_i` is the
    /// thrust axis `i` uses when fitted to last exactly `T` (least scale): by the implicit-function
    /// theorem `∂T/∂v_i = −w_i ∂w_i/∂v_i / Σ_k w_k ∂w_k/∂T`. This also covers an axis that needs
    /// thrust to *lose* time (`∂w/∂T > 0`), which a min-time formula misses. The partial
    /// derivatives of `w` are finite differences of the closed-form fit (no iteration noise).
    ///
    /// `need` says which of the two is wanted (start, end); the other is returned as zeros and its
    /// fits are not made (the plan's first and last velocities are not optimised, so the descent
    /// never reads the first segment's start gradient or the last one's end gradient).
    pub fn gradient(&self, limits: &Limits, ltd: bool, need: [bool; 2]) -> ([f64; 3], [f64; 3]) {
        let t = self.seg.duration_s;
        let zero = ([0.0; 3], [0.0; 3]);
        if t <= 0.0 {
            return zero;
        }
        if ltd {
            if let Some(g) = self.gradient_ltd(limits, need) {
                return g;
            }
        }
        let mut slow = 0;
        for i in 1..3 {
            if self.tmin[i].duration_s() > self.tmin[slow].duration_s() {
                slow = i;
            }
        }
        let (a, b) = axis::min_time_gradient(&self.tmin[slow]);
        let (mut g0, mut g1) = zero;
        g0[slow] = a;
        g1[slow] = b;
        (g0, g1)
    }

    fn gradient_ltd(&self, limits: &Limits, need: [bool; 2]) -> Option<([f64; 3], [f64; 3])> {
        let t = self.seg.duration_s;
        let bnd = bounds_of(&self.boxu, limits);
        let g = limits.g_mps2;
        let used = |i: usize, v0: f64, v1: f64, tt: f64| -> Option<f64> {
            let a = &self.seg.axes[i];
            let (p, _) = axis::fit_duration(a.p0, v0, a.p1, v1, &bnd[i], tt)?;
            let gi = if i == 2 { g } else { 0.0 };
            let (acc, n) = p.used_accels();
            Some(acc[..n].iter().fold(gi, |m, x| m.max((x + gi).abs())))
        };
        // One-sided difference, trying +h then −h (a fit may not exist on one side).
        let diff = |f: &dyn Fn(f64) -> Option<f64>, x: f64, h: f64, w0: f64| -> Option<f64> {
            if let Some(w) = f(x + h) {
                return Some((w - w0) / h);
            }
            f(x - h).map(|w| (w0 - w) / h)
        };
        let mut w = [0.0; 3];
        let mut dwdt = [0.0; 3];
        let mut dw0 = [0.0; 3];
        let mut dw1 = [0.0; 3];
        let mut den = 0.0;
        for i in 0..3 {
            let a = self.seg.axes[i];
            // An axis that is not the slowest was fitted to `t` in this box by the same call that
            // `used` makes, so its profile gives the same value without refitting.
            w[i] = if self.tmin[i].duration_s() != t {
                let gi = if i == 2 { g } else { 0.0 };
                let (acc, n) = a.used_accels();
                acc[..n].iter().fold(gi, |m, x| m.max((x + gi).abs()))
            } else {
                used(i, a.v0, a.v1, t)?
            };
            let ht = 1e-7 * t.max(1e-3);
            dwdt[i] = diff(&|x| used(i, a.v0, a.v1, x), t, ht, w[i])?;
            let hv = 1e-7 * (1.0 + a.v0.abs().max(a.v1.abs()));
            if need[0] {
                dw0[i] = diff(&|x| used(i, x, a.v1, t), a.v0, hv, w[i])?;
            }
            if need[1] {
                dw1[i] = diff(&|x| used(i, a.v0, x, t), a.v1, hv, w[i])?;
            }
            den += w[i] * dwdt[i];
        }
        if !(den < 0.0) {
            return None;
        }
        let mut g0 = [0.0; 3];
        let mut g1 = [0.0; 3];
        for i in 0..3 {
            g0[i] = -w[i] * dw0[i] / den;
            g1[i] = -w[i] * dw1[i] / den;
        }
        Some((g0, g1))
    }
}

/// Checks a 3-vector argument for finiteness and (for velocities) the per-axis limit.
#[inline]
pub(crate) fn check_vec(v: &[f64; 3], field: &'static str) -> Result<(), PmmError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(PmmError::Invalid { field, reason: "must be finite" })
    }
}

#[inline]
pub(crate) fn check_vel(v: &[f64; 3], field: &'static str, limits: &Limits) -> Result<(), PmmError> {
    check_vec(v, field)?;
    if v.iter().all(|x| x.abs() <= limits.max_vel_mps) {
        Ok(())
    } else {
        Err(PmmError::Invalid { field, reason: "a component exceeds max_vel (per-axis speed limit)" })
    }
}

/// A starting box for LTD close to its fixed point, found from the per-axis minimum times alone
/// (no synchronised solves): secant steps on `T_i(u_i) = T` for every moving axis with `‖u‖ = F`.
///
/// Each moving axis's side is modelled as `u_i = A_i + B_i / T²`: `A_i = 0`, `B_i = u_i T_i²` on the
/// first step (rest to rest, `T = 2√(d/u)`, exact there), then the secant through its last two
/// `(1/T_i², u_i)` points. The common time of a step then solves `Σ_i (A_i + B_i s)² = F²` in
/// `s = 1/T²`, a quadratic (sides below their floor are held there and the quadratic re-solved), so
/// a step costs three closed-form one-axis solves and a square root. At the fixed point every moving
/// axis takes its whole side and the same time: the LTD fixed point (`w = u`, `‖w‖ = F`), so LTD
/// started from here stops after one or two synchronised solves instead of ~7.6 (measured in the
/// test `newton_box_saves_solves_and_never_lengthens`). Returns `None` when a step fails (no
/// profile, non-finite values); the caller then starts from the equal box.
fn newton_box(p0: &[f64; 3], v0: &[f64; 3], p1: &[f64; 3], v1: &[f64; 3], limits: &Limits) -> Option<[f64; 3]> {
    let f = limits.max_acc_norm_mps2;
    let m = SIDE_FLOOR * f;
    let floor = [m, m, limits.g_mps2 + m];
    let times = |u: &[f64; 3]| -> Option<[f64; 3]> {
        let b = bounds_of(u, limits);
        let mut t = [0.0; 3];
        for i in 0..3 {
            t[i] = axis::min_time(p0[i], v0[i], p1[i], v1[i], &b[i])?.duration_s();
        }
        Some(t)
    };
    let mut u = equal_box(limits);
    let mut t = times(&u)?;
    let mut prev: Option<([f64; 3], [f64; 3])> = None;
    for _ in 0..NEWTON_STEPS {
        let tmax = t[0].max(t[1]).max(t[2]);
        if !(tmax > 0.0 && tmax.is_finite()) {
            return None;
        }
        // Moving axes: those whose time is not negligible (an idle axis takes 0 s in any box).
        let active = t.map(|ti| ti > 1e-9 * tmax);
        // An axis held at its floor that is still faster than the others needs no more thrust.
        let settled = |i: usize| !active[i] || (u[i] <= floor[i] * (1.0 + 1e-9) && t[i] <= tmax);
        let tmin = (0..3).filter(|&i| !settled(i)).map(|i| t[i]).fold(tmax, f64::min);
        if tmax - tmin <= NEWTON_REL_TOL * tmax {
            break;
        }
        let mut a = [0.0; 3];
        let mut b = [0.0; 3];
        for i in 0..3 {
            if !active[i] {
                continue;
            }
            let si = 1.0 / (t[i] * t[i]);
            b[i] = u[i] / si;
            if let Some((up, tp)) = prev {
                if tp[i] > 0.0 {
                    let sp = 1.0 / (tp[i] * tp[i]);
                    let slope = (u[i] - up[i]) / (si - sp);
                    // Sides grow as times shrink: a secant of the wrong sign (or none) keeps the
                    // rest-to-rest model.
                    if slope.is_finite() && slope > 0.0 {
                        b[i] = slope;
                        a[i] = u[i] - slope * si;
                    }
                }
            }
        }
        // Σ_free (A_i + B_i s)² + Σ_held floor_i² = F².
        let mut held = active.map(|x| !x);
        let mut s = 0.0;
        for _ in 0..3 {
            let (mut saa, mut sab, mut sbb, mut r) = (0.0, 0.0, 0.0, f * f);
            for i in 0..3 {
                if held[i] {
                    r -= floor[i] * floor[i];
                } else {
                    saa += a[i] * a[i];
                    sab += a[i] * b[i];
                    sbb += b[i] * b[i];
                }
            }
            if sbb <= 0.0 || r <= 0.0 {
                return None;
            }
            let disc = sab * sab - sbb * (saa - r);
            if !(disc >= 0.0) {
                return None;
            }
            s = (-sab + disc.sqrt()) / sbb;
            let mut changed = false;
            for i in 0..3 {
                if !held[i] && a[i] + b[i] * s < floor[i] {
                    held[i] = true;
                    changed = true;
                }
            }
            if !changed {
                break;
            }
        }
        if !(s > 0.0 && s.is_finite()) {
            return None;
        }
        let mut nu = [0.0; 3];
        for i in 0..3 {
            nu[i] = if held[i] { floor[i] } else { (a[i] + b[i] * s).max(floor[i]) };
        }
        // Without held sides the quadratic put `nu` on the sphere already (up to round-off).
        let nu = if held.iter().any(|&h| h) { onto_sphere(&nu, limits) } else { nu };
        if !nu.iter().all(|x| x.is_finite()) {
            return None;
        }
        prev = Some((u, t));
        u = nu;
        t = times(&u)?;
    }
    Some(u)
}

// Synchronised solves on this thread (tests count them).
#[cfg(test)]
thread_local!(static NSOLVES: std::cell::Cell<usize> = const { std::cell::Cell::new(0) });

/// Most Newton steps of [`newton_box`].
const NEWTON_STEPS: usize = 6;
/// [`newton_box`] stops when the moving axes' minimum times agree to this share.
const NEWTON_REL_TOL: f64 = 1e-5;

/// Minimum-time segment from `(p0, v0)` to `(p1, v1)` with LTD. Allocates nothing.
pub fn segment(
    p0: [f64; 3],
    v0: [f64; 3],
    p1: [f64; 3],
    v1: [f64; 3],
    limits: &Limits,
    ltd: &LtdSettings,
) -> Result<Segment3, PmmError> {
    let box0 = checked_start_box(&p0, &v0, &p1, &v1, limits)?;
    Ok(solve(&p0, &v0, &p1, &v1, limits, &box0, Some(ltd))?.seg)
}

/// Checks a segment's inputs (the error names `p0`, `v0`, `p1`, `v1` or the limit) and gives the
/// box LTD starts from: the secant box, or the equal box where that fails.
fn checked_start_box(
    p0: &[f64; 3],
    v0: &[f64; 3],
    p1: &[f64; 3],
    v1: &[f64; 3],
    limits: &Limits,
) -> Result<[f64; 3], PmmError> {
    limits.validate()?;
    check_vec(p0, "p0")?;
    check_vec(p1, "p1")?;
    check_vel(v0, "v0", limits)?;
    check_vel(v1, "v1", limits)?;
    Ok(newton_box(p0, v0, p1, v1, limits).unwrap_or_else(|| equal_box(limits)))
}

/// [`segment`], and where LTD settles on a solution that a scan of durations shows to be too
/// long, LTD again from the box the scan found (the shorter of the two; [`try_shorter_boxes`]). For a
/// segment that must reach a point at a given velocity from a moving state shortly before it
/// (through a waypoint): from states on minimum-time plans of the paper's zigzag and semicircle
/// 0.02–0.42 s before a waypoint, [`segment`] took 0.81–2.15 s on 8 of 32 states sampled, this
/// one the plan's time on 6 of those 8 (0.02 s before a waypoint it still misses it;
/// test `scanned_segment_finds_the_rest_of_a_plan_that_ltd_misses`). Where the LTD time exceeds
/// the axes' longest minimum time by 30 % or more, it fits the three axes to 49 durations (32 more
/// around each local least) and up to 47 beyond, and runs up to 4 more LTD solves; otherwise it
/// costs [`segment`] plus three one-axis minimum times.
pub fn segment_scanned(
    p0: [f64; 3],
    v0: [f64; 3],
    p1: [f64; 3],
    v1: [f64; 3],
    limits: &Limits,
    ltd: &LtdSettings,
) -> Result<Segment3, PmmError> {
    let box0 = checked_start_box(&p0, &v0, &p1, &v1, limits)?;
    Ok(solve_scanned(&p0, &v0, &p1, &v1, limits, &box0, ltd)?.seg)
}

/// LTD precision of [`state_to_state`] (m/s²): ten times finer than the default 0.01. Started from
/// [`newton_box`], LTD stops near the exact fixed point, and at 0.01 it would stop on plans up to
/// 0.02 % longer than the plain rescale from the equal box gives on 7 % of random problems; at
/// 0.001, 9 of 20 000 are longer, by at most 9e-6 (test `newton_box_saves_solves_and_never_lengthens`).
pub const STATE_TO_STATE_PRECISION_MPS2: f64 = 0.001;

/// The RL task's call: minimum-time segment from the current state `(p0, v0)` to `goal` at rest,
/// with LTD to [`STATE_TO_STATE_PRECISION_MPS2`] (20 solves at most), started from the secant box
/// ([`newton_box`]). Allocates nothing; `Segment3` is `Copy`.
pub fn state_to_state(p0: [f64; 3], v0: [f64; 3], goal: [f64; 3], limits: &Limits) -> Result<Segment3, PmmError> {
    segment(
        p0,
        v0,
        goal,
        [0.0; 3],
        limits,
        &LtdSettings { precision_mps2: STATE_TO_STATE_PRECISION_MPS2, ..LtdSettings::default() },
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lim() -> Limits {
        Limits::default()
    }

    fn thrust_norm(a: &[f64; 3], g: f64) -> f64 {
        (a[0] * a[0] + a[1] * a[1] + (a[2] + g) * (a[2] + g)).sqrt()
    }

    /// From a state on a minimum-time plan, the rest of the plan's segment to its waypoint is a
    /// solution of that segment problem. [`segment`] (secant box, LTD) settles on a much longer one
    /// for states shortly before a waypoint of the paper's zigzag and semicircle; the scan finds
    /// the plan's own on 6 of the 8 states where `segment` is more than 5 % longer, and is never
    /// longer.
    #[test]
    fn scanned_segment_finds_the_rest_of_a_plan_that_ltd_misses() {
        let l = lim();
        let cfg = crate::PmmConfig::default();
        let text = include_str!("../../../data/scenarios/paper_shapes.json");
        let json: serde_json::Value = serde_json::from_str(text).unwrap();
        let shape = |id: &str| -> Vec<[f64; 3]> {
            let s = json["scenarios"].as_array().unwrap().iter().find(|s| s["id"] == id).unwrap();
            let p = |v: &serde_json::Value| [0, 1, 2].map(|k| v[k].as_f64().unwrap());
            s["waypoints"].as_array().unwrap().iter().map(p).collect()
        };
        let (mut missed, mut found) = (0, 0);
        for w in [shape("zigzag"), shape("semicircle")] {
            let tr = crate::plan(&w, [0.0; 3], [0.0; 3], &l, &cfg).unwrap();
            let ends: Vec<f64> =
                tr.segment_times_s().iter().scan(0.0, |a, t| Some(*a + t).inspect(|x| *a = *x)).collect();
            let mut t = 0.05;
            while t < tr.total_time_s() - 0.05 {
                let k = ends.iter().position(|&e| e > t).unwrap();
                let (s, left) = (tr.sample(t), ends[k] - t);
                let v1 = tr.waypoint_velocities()[k + 1];
                let plain = segment(s.p, s.v, w[k + 1], v1, &l, &cfg.ltd()).unwrap().duration_s();
                let scanned = segment_scanned(s.p, s.v, w[k + 1], v1, &l, &cfg.ltd()).unwrap().duration_s();
                assert!(scanned <= plain, "t {t}: scanned {scanned} > {plain}");
                assert!(scanned >= left * (1.0 - 1e-3), "t {t}: {scanned} shorter than the plan's {left}");
                if plain > left * 1.05 + 1e-3 {
                    missed += 1;
                    if scanned < left + 1e-3 {
                        found += 1;
                    }
                }
                t += 0.2;
            }
        }
        assert!(missed >= 5, "only {missed} states where LTD settles on a long solution");
        assert!(found + 2 >= missed, "the scan found {found} of {missed}");
        assert!(found >= 6, "the scan found {found} of {missed}");
    }

    #[test]
    fn newton_box_saves_solves_and_never_lengthens() {
        // State-to-state problems like the RL task's (start in ±20 m, start velocity in ±8 m/s per
        // axis, goal at rest at the origin): the secant box against the plain rescale from the
        // equal box at the default precision (what `state_to_state` did before).
        use rand::{RngExt, SeedableRng};
        let l = lim();
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(3);
        let n = 4000;
        let ltd = LtdSettings::default();
        let (mut longer, mut worst, mut shorter) = (0, 0.0f64, 0);
        let (mut solves_old, mut solves_new) = (0, 0);
        for _ in 0..n {
            let p = [0, 1, 2].map(|_| rng.random_range(-20.0..20.0));
            let v = [0, 1, 2].map(|_| rng.random_range(-8.0..8.0));
            NSOLVES.with(|c| c.set(0));
            let old = solve(&p, &v, &[0.0; 3], &[0.0; 3], &l, &equal_box(&l), Some(&ltd)).unwrap().seg.duration_s();
            solves_old += NSOLVES.with(|c| c.get());
            assert!(newton_box(&p, &v, &[0.0; 3], &[0.0; 3], &l).is_some(), "secant box failed on {p:?} {v:?}");
            NSOLVES.with(|c| c.set(0));
            let new = state_to_state(p, v, [0.0; 3], &l).unwrap();
            solves_new += NSOLVES.with(|c| c.get());
            let r = new.duration_s() / old - 1.0;
            if r > 1e-9 {
                longer += 1;
                worst = worst.max(r);
            } else if r < -1e-9 {
                shorter += 1;
            }
            let e = new.sample(new.duration_s());
            assert_eq!((e.p, e.v), ([0.0; 3], [0.0; 3]));
        }
        let (mo, mn) = (solves_old as f64 / n as f64, solves_new as f64 / n as f64);
        println!(
            "solves per call: old {mo:.2}, new {mn:.2}; longer {longer} (worst {worst:.1e}), shorter {shorter} of {n}"
        );
        assert!(worst <= 2e-5, "a plan {worst:.2e} longer");
        assert!(longer * 100 <= n, "{longer} of {n} longer");
        assert!(shorter * 2 >= n, "only {shorter} of {n} shorter");
        assert!(mo > 6.0 && mn < 3.0, "solves per call: old {mo:.2}, new {mn:.2}");
    }

    /// Segments whose slowest axis sets a duration another axis cannot take (boundary velocities
    /// in ±25 m/s per axis, boxes anywhere on the sphere): the duration found among the gap edges
    /// is never more than 1e-8 relative longer than the search's (which stops within 1e-9 of an
    /// edge; the rest is the fit's tolerances), is shorter where the search's doubling steps
    /// jumped over a window of feasible durations, and the plan holds its boundary states.
    #[test]
    fn gap_edges_give_the_searched_duration() {
        use rand::{RngExt, SeedableRng};
        let l = lim();
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(11);
        let (mut gaps, mut windows, mut worst_short, mut worst_long) = (0, 0, 0.0f64, 0.0f64);
        for _ in 0..20_000 {
            let p0 = [0, 1, 2].map(|_| rng.random_range(-15.0..15.0));
            let p1 = [0, 1, 2].map(|_| rng.random_range(-15.0..15.0));
            let v0 = [0, 1, 2].map(|_| rng.random_range(-25.0..25.0));
            let v1 = [0, 1, 2].map(|_| rng.random_range(-25.0..25.0));
            let boxu = onto_sphere(&[0, 1, 2].map(|_| rng.random_range(0.0..1.0)), &l);
            let (Ok(fast), Ok(slow)) = (
                sync_in_box_with(&p0, &v0, &p1, &v1, &boxu, &l, true),
                sync_in_box_with(&p0, &v0, &p1, &v1, &boxu, &l, false),
            ) else {
                continue;
            };
            let t_slowest = fast.tmin.iter().map(|a| a.duration_s()).fold(0.0, f64::max);
            if slow.seg.duration_s == t_slowest {
                assert_eq!(fast.seg.duration_s, t_slowest);
                continue;
            }
            gaps += 1;
            let r = fast.seg.duration_s / slow.seg.duration_s - 1.0;
            worst_long = worst_long.max(r);
            // fit_duration accepts a profile within 1e-9·(1 + T) of the asked duration and phase
            // times 1e-10 s below zero, so the search may stop a few 1e-9 inside an edge.
            assert!(
                r <= 1e-8,
                "edge duration {} longer than the search's {} ({r:e})",
                fast.seg.duration_s,
                slow.seg.duration_s
            );
            if r < -1e-8 {
                windows += 1;
            } else {
                worst_short = worst_short.max(-r);
            }
            let e = fast.seg.sample(fast.seg.duration_s);
            for i in 0..3 {
                assert!(
                    (e.p[i] - p1[i]).abs() <= 1e-9 * (1.0 + p1[i].abs())
                        && (e.v[i] - v1[i]).abs() <= 1e-9 * (1.0 + v1[i].abs())
                );
            }
        }
        println!(
            "{gaps} segments with a gap; {windows} found a feasible window the search stepped over; the others \
             at most {worst_short:.1e} shorter and {worst_long:.1e} longer than the search's"
        );
        assert!(gaps >= 100, "only {gaps} segments with a gap");
        assert!(worst_short <= 1e-8 && worst_long <= 1e-8);
    }

    #[test]
    fn equal_box_is_on_sphere() {
        let l = lim();
        let b = equal_box(&l);
        assert!((b[0] - 15.999).abs() < 1e-3, "{b:?}");
        let n = (b[0] * b[0] + b[1] * b[1] + b[2] * b[2]).sqrt();
        assert!((n - l.max_acc_norm_mps2).abs() < 1e-12);
    }

    #[test]
    fn ltd_uses_full_thrust_on_a_single_axis_move() {
        // Pure x move, rest to rest: the optimum puts all thrust left after hovering on x,
        // a_x = √(F² − g²).
        let l = lim();
        let s = state_to_state([0.0; 3], [0.0; 3], [20.0, 0.0, 0.0], &l).unwrap();
        let ax = (l.max_acc_norm_mps2.powi(2) - l.g_mps2.powi(2)).sqrt();
        let expect = 2.0 * (20.0 / ax).sqrt();
        assert!(s.duration_s() <= expect * 1.001, "{} vs {}", s.duration_s(), expect);
        assert!(s.duration_s() >= expect * (1.0 - 1e-9));
    }

    #[test]
    fn ltd_never_slower_than_equal_box_and_respects_thrust() {
        let l = lim();
        let cases = [
            ([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [10.0, 3.0, -2.0], [0.0; 3]),
            ([1.0, -2.0, 3.0], [5.0, -4.0, 2.0], [-3.0, 8.0, 1.0], [0.0; 3]),
            ([0.0; 3], [20.0, 0.0, 0.0], [1.0, 1.0, 0.0], [3.0, -3.0, 1.0]),
        ];
        for (p0, v0, p1, v1) in cases {
            let eq = solve(&p0, &v0, &p1, &v1, &l, &equal_box(&l), None).unwrap();
            let s = segment(p0, v0, p1, v1, &l, &LtdSettings::default()).unwrap();
            assert!(s.duration_s() <= eq.seg.duration_s() + 1e-12);
            let n = 2000;
            for i in 0..=n {
                let smp = s.sample(s.duration_s() * i as f64 / n as f64);
                assert!(thrust_norm(&smp.a, l.g_mps2) <= l.max_acc_norm_mps2 + 1e-9);
            }
            let e = s.sample(s.duration_s());
            assert_eq!(e.p, p1);
            assert_eq!(e.v, v1);
        }
    }

    #[test]
    fn state_to_state_rejects_bad_input() {
        let l = lim();
        let e = state_to_state([f64::NAN, 0.0, 0.0], [0.0; 3], [1.0; 3], &l).unwrap_err();
        assert!(e.to_string().contains("p0"), "{e}");
        let e = state_to_state([0.0; 3], [100.0, 0.0, 0.0], [1.0; 3], &l).unwrap_err();
        assert!(e.to_string().contains("v0"), "{e}");
        let e = state_to_state([0.0; 3], [0.0; 3], [1.0, f64::INFINITY, 0.0], &l).unwrap_err();
        assert!(e.to_string().contains("p1"), "{e}");
        let bad = Limits { max_acc_norm_mps2: 9.0, ..l };
        let e = state_to_state([0.0; 3], [0.0; 3], [1.0; 3], &bad).unwrap_err();
        assert!(e.to_string().contains("max_acc_norm"), "{e}");
    }

    #[test]
    fn start_equal_goal_at_rest_is_zero_time() {
        let s = state_to_state([1.0, 2.0, 3.0], [0.0; 3], [1.0, 2.0, 3.0], &lim()).unwrap();
        assert_eq!(s.duration_s(), 0.0);
        let smp = s.sample(0.7);
        assert_eq!(smp.p, [1.0, 2.0, 3.0]);
        assert_eq!(smp.v, [0.0; 3]);
    }

    #[test]
    fn sync_fits_an_axis_that_must_reverse() {
        // x has v0 = v1 = 10 over 10 m; y needs ~3 s, so x must dip below zero speed and come
        // back to fit.
        let l = Limits { max_acc_norm_mps2: 34.32, max_vel_mps: 90.0, g_mps2: 9.8066 };
        let eqb = equal_box(&l);
        let s = solve(&[0.0; 3], &[10.0, 0.0, 0.0], &[10.0, 36.0, 0.0], &[10.0, 0.0, 0.0], &l, &eqb, None).unwrap();
        let e = s.seg.sample(s.seg.duration_s());
        assert_eq!(e.p, [10.0, 36.0, 0.0]);
        assert_eq!(e.v, [10.0, 0.0, 0.0]);
        assert!(s.seg.duration_s() >= s.tmin[1].duration_s());
    }
}
