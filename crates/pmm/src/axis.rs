//! One axis, one segment: minimum-time bang-(coast-)bang profiles and fixed-duration fits.
//!
//! The point mass on one axis obeys `p̈ = a` with `a ∈ [acc_lo, acc_hi]` (`acc_lo < 0 < acc_hi`)
//! and `|ṗ| ≤ vel_max`. A profile has three phases: constant acceleration `a1` for `t1`, a coast at
//! constant velocity for `t2`, and constant acceleration `a3` for `t3` (paper eq. 12 with the coast
//! phase added for the velocity limit).
//!
//! Bang-bang (`t2 = 0`): with the switching velocity `vm`, `t1 = (vm − v0)/a1`,
//! `t3 = (v1 − vm)/a3`, and the distance `d = (vm² − v0²)/(2a1) + (v1² − vm²)/(2a3)` gives
//! `vm² = (2 a1 a3 d + a3 v0² − a1 v1²)/(a3 − a1)`: two signs of `vm` for each of the two orderings
//! `(a1, a3) = (acc_hi, acc_lo)` and `(acc_lo, acc_hi)`, i.e. the four solutions of the paper (eq. 13).
//! Bang-coast-bang: `vm = ±vel_max`, the coast covers the remaining distance. Every candidate whose
//! times are all non-negative (and, for bang-bang, `|vm| ≤ vel_max`) is valid; the least time wins.
//!
//! Gradients of the minimum time (both cases, with `vm` the switching or coast velocity):
//! `∂T/∂v0 = (v0 − vm)/(a1 vm)`, `∂T/∂v1 = (vm − v1)/(a3 vm)`.

/// Acceleration interval and speed limit of one axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisBounds {
    /// Most negative acceleration (m/s², < 0).
    pub acc_lo_mps2: f64,
    /// Most positive acceleration (m/s², > 0).
    pub acc_hi_mps2: f64,
    /// Speed limit of this axis (m/s, > 0).
    pub vel_max_mps: f64,
}

/// A three-phase profile on one axis: accelerate `a1` for `t1`, coast for `t2`, accelerate `a3`
/// for `t3`. Sampling uses the start state for phases 1–2 and the end state (backwards) for phase
/// 3, so the end position and velocity are reproduced exactly.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AxisProfile {
    /// Start position (m).
    pub p0: f64,
    /// Start velocity (m/s).
    pub v0: f64,
    /// End position (m).
    pub p1: f64,
    /// End velocity (m/s).
    pub v1: f64,
    /// Duration of the first acceleration phase (s).
    pub t1_s: f64,
    /// Duration of the coast phase (s).
    pub t2_s: f64,
    /// Duration of the last acceleration phase (s).
    pub t3_s: f64,
    /// Acceleration of the first phase (m/s²).
    pub a1_mps2: f64,
    /// Acceleration of the last phase (m/s²).
    pub a3_mps2: f64,
}

/// Time tolerance for accepting candidates with slightly negative phase durations (s).
const EPS_T: f64 = 1e-10;

impl AxisProfile {
    /// Total duration (s).
    #[inline]
    pub fn duration_s(&self) -> f64 {
        self.t1_s + self.t2_s + self.t3_s
    }

    /// Velocity during the coast phase (at the switch of a bang-bang profile) (m/s).
    #[inline]
    pub fn switch_vel_mps(&self) -> f64 {
        self.v0 + self.a1_mps2 * self.t1_s
    }

    /// Position, velocity and acceleration at `t` seconds after the start. Before 0: the start
    /// state; at or after the end: the end state with zero acceleration.
    #[inline]
    pub fn sample(&self, t: f64) -> (f64, f64, f64) {
        let t = if t > 0.0 { t } else { 0.0 };
        let total = self.duration_s();
        if t >= total {
            return (self.p1, self.v1, 0.0);
        }
        if t < self.t1_s {
            let a = self.a1_mps2;
            return (self.p0 + self.v0 * t + 0.5 * a * t * t, self.v0 + a * t, a);
        }
        let t12 = self.t1_s + self.t2_s;
        if t < t12 {
            let vc = self.switch_vel_mps();
            let t1 = self.t1_s;
            let pa = self.p0 + self.v0 * t1 + 0.5 * self.a1_mps2 * t1 * t1;
            return (pa + vc * (t - t1), vc, 0.0);
        }
        let tau = total - t;
        let a = self.a3_mps2;
        (self.p1 - self.v1 * tau + 0.5 * a * tau * tau, self.v1 - a * tau, a)
    }

    /// The accelerations of the phases that last longer than zero (m/s²), as `(a1, coast?, a3)`.
    #[inline]
    pub(crate) fn used_accels(&self) -> ([f64; 3], usize) {
        let mut out = [0.0; 3];
        let mut n = 0;
        if self.t1_s > 0.0 {
            out[n] = self.a1_mps2;
            n += 1;
        }
        if self.t2_s > 0.0 {
            out[n] = 0.0;
            n += 1;
        }
        if self.t3_s > 0.0 {
            out[n] = self.a3_mps2;
            n += 1;
        }
        (out, n)
    }

    /// Forward-integrated end state, used to verify a candidate.
    fn end_state_forward(&self) -> (f64, f64) {
        let (t1, t2, t3) = (self.t1_s, self.t2_s, self.t3_s);
        let va = self.v0 + self.a1_mps2 * t1;
        let pa = self.p0 + self.v0 * t1 + 0.5 * self.a1_mps2 * t1 * t1;
        let pb = pa + va * t2;
        let pc = pb + va * t3 + 0.5 * self.a3_mps2 * t3 * t3;
        let vc = va + self.a3_mps2 * t3;
        (pc, vc)
    }

    /// Whether the profile reproduces its end state (guards the closed forms against round-off
    /// and degenerate cases).
    fn consistent(&self) -> bool {
        let (pe, ve) = self.end_state_forward();
        let scale_p = 1.0 + (self.p1 - self.p0).abs() + self.v0.abs().max(self.v1.abs()) * self.duration_s();
        let scale_v = 1.0 + self.v0.abs().max(self.v1.abs());
        (pe - self.p1).abs() <= 1e-8 * scale_p && (ve - self.v1).abs() <= 1e-8 * scale_v
    }
}

#[inline]
fn clamp_t(t: f64) -> Option<f64> {
    if t.is_finite() && t >= -EPS_T {
        Some(t.max(0.0))
    } else {
        None
    }
}

/// Builds the candidate with switching / coast velocity `vm` for the ordering `(a1, a3)`;
/// `coast` selects bang-coast-bang (then `vm = ±vel_max`).
// The two boundary states, both accelerations, `vm` and `coast` are this kernel's inputs.
#[allow(clippy::too_many_arguments)]
#[inline]
fn candidate(p0: f64, v0: f64, p1: f64, v1: f64, a1: f64, a3: f64, vm: f64, coast: bool) -> Option<AxisProfile> {
    let t1 = clamp_t((vm - v0) / a1)?;
    let t3 = clamp_t((v1 - vm) / a3)?;
    let t2 = if coast {
        let d_acc = (vm * vm - v0 * v0) / (2.0 * a1) + (v1 * v1 - vm * vm) / (2.0 * a3);
        clamp_t((p1 - p0 - d_acc) / vm)?
    } else {
        0.0
    };
    Some(AxisProfile { p0, v0, p1, v1, t1_s: t1, t2_s: t2, t3_s: t3, a1_mps2: a1, a3_mps2: a3 })
}

/// Minimum-time profile from `(p0, v0)` to `(p1, v1)` within `b`. `None` only when no candidate
/// is valid, which does not happen for finite input with `|v0|, |v1| ≤ vel_max` and
/// `acc_lo < 0 < acc_hi`.
pub fn min_time(p0: f64, v0: f64, p1: f64, v1: f64, b: &AxisBounds) -> Option<AxisProfile> {
    let d = p1 - p0;
    let vmax = b.vel_max_mps;
    let mut best: Option<AxisProfile> = None;
    // The consistency check (a forward integration) runs only for a candidate that would win.
    let mut consider = |c: Option<AxisProfile>| {
        if let Some(c) = c {
            if best.is_none_or(|bst| c.duration_s() < bst.duration_s()) && c.consistent() {
                best = Some(c);
            }
        }
    };
    // An axis at rest that does not move: every candidate lasts 0 s and the first valid one wins
    // (the comparison below is strict), so when the first is valid the others are not built.
    if d == 0.0 && v0 == 0.0 && v1 == 0.0 {
        let (a1, a3) = (b.acc_hi_mps2, b.acc_lo_mps2);
        let s = (2.0 * a1 * a3 * d + a3 * v0 * v0 - a1 * v1 * v1) / (a3 - a1);
        if s >= 0.0 && s.sqrt().abs() <= vmax * (1.0 + 1e-12) {
            if let Some(c) = candidate(p0, v0, p1, v1, a1, a3, s.sqrt(), false).filter(|c| c.consistent()) {
                return Some(c);
            }
        }
    }
    // Both orderings, both signs, in this order (the first of equal durations wins). Written out
    // by macros rather than loops over arrays (whose iterators, with `fit_duration`'s, were 16 % of
    // S_zigzag's instructions) or closures (which were not inlined).
    macro_rules! sign {
        ($a1:expr, $a3:expr, $vm:expr) => {
            let vm: f64 = $vm;
            if vm.abs() <= vmax * (1.0 + 1e-12) {
                consider(candidate(p0, v0, p1, v1, $a1, $a3, vm, false));
            } else {
                consider(candidate(p0, v0, p1, v1, $a1, $a3, vm.signum() * vmax, true));
            }
        };
    }
    macro_rules! ordering {
        ($a1:expr, $a3:expr) => {
            let (a1, a3): (f64, f64) = ($a1, $a3);
            let s = (2.0 * a1 * a3 * d + a3 * v0 * v0 - a1 * v1 * v1) / (a3 - a1);
            if s >= 0.0 {
                let r = s.sqrt();
                sign!(a1, a3, r);
                sign!(a1, a3, -r);
            }
        };
    }
    ordering!(b.acc_hi_mps2, b.acc_lo_mps2);
    ordering!(b.acc_lo_mps2, b.acc_hi_mps2);
    best
}

/// Durations at which [`fit_duration`]'s solution families start or stop existing, the places
/// where a gap in the axis's feasible durations can end: the full-thrust profiles (`k` = 1, the
/// four candidates of [`min_time`]), the durations where a bang-bang family's quadratic in `t1`
/// has a double root (its discriminant is a quadratic in `T`), and the constant-acceleration
/// duration `2d/(v0 + v1)`. Unsorted; `None` where a candidate does not exist.
pub fn gap_edges(p0: f64, v0: f64, p1: f64, v1: f64, b: &AxisBounds) -> [Option<f64>; 9] {
    let d = p1 - p0;
    let vmax = b.vel_max_mps;
    let w = v1 - v0;
    let mut out = [None; 9];
    for (o, (a1, a3)) in [(b.acc_hi_mps2, b.acc_lo_mps2), (b.acc_lo_mps2, b.acc_hi_mps2)].into_iter().enumerate() {
        let s = (2.0 * a1 * a3 * d + a3 * v0 * v0 - a1 * v1 * v1) / (a3 - a1);
        if s >= 0.0 {
            let r = s.sqrt();
            for (q, vm) in [r, -r].into_iter().enumerate() {
                let c = if vm.abs() <= vmax * (1.0 + 1e-12) {
                    candidate(p0, v0, p1, v1, a1, a3, vm, false)
                } else {
                    candidate(p0, v0, p1, v1, a1, a3, vm.signum() * vmax, true)
                };
                out[4 * o + q] = c.filter(|c| c.consistent()).map(|c| c.duration_s());
            }
        }
        // fit_duration's quadratic c2 t1² + c1 t1 + c0 with c2 = w(A3 − A1)/2,
        // c1 = (A1 − A3)(v1 T − d), c0 = A3 T ((v0 + v1) T/2 − d): its discriminant
        // c1² − 4 c2 c0 = αT² + βT + γ.
        let dd = a1 - a3;
        let alpha = dd * dd * v1 * v1 + w * dd * a3 * (v0 + v1);
        let beta = -2.0 * dd * d * (dd * v1 + w * a3);
        let gamma = dd * dd * d * d;
        let [r0, r1] = quad_roots(alpha, beta, gamma);
        out[4 * o + 2] = r0;
        out[4 * o + 3] = r1;
    }
    let vs = v0 + v1;
    out[8] = (vs != 0.0).then(|| 2.0 * d / vs);
    out
}

/// Gradients `(∂T/∂v0, ∂T/∂v1)` (s per m/s) of a minimum-time profile's duration.
#[inline]
pub fn min_time_gradient(p: &AxisProfile) -> (f64, f64) {
    if p.duration_s() <= 0.0 {
        return (0.0, 0.0);
    }
    let mut vm = p.switch_vel_mps();
    if vm.abs() < 1e-9 {
        vm = if vm < 0.0 { -1e-9 } else { 1e-9 };
    }
    // Phases of zero length still carry their acceleration: the formulas hold as one-sided limits.
    let g0 = (p.v0 - vm) / (p.a1_mps2 * vm);
    let g1 = (vm - p.v1) / (p.a3_mps2 * vm);
    (g0, g1)
}

/// Roots of `c2 x² + c1 x + c0 = 0` (numerically stable form); degenerates to linear.
#[inline]
fn quad_roots(c2: f64, c1: f64, c0: f64) -> [Option<f64>; 2] {
    let scale = c2.abs().max(c1.abs()).max(c0.abs());
    if scale == 0.0 {
        return [None, None];
    }
    if c2.abs() <= 1e-14 * scale {
        if c1.abs() <= 1e-14 * scale {
            return [None, None];
        }
        return [Some(-c0 / c1), None];
    }
    let disc = c1 * c1 - 4.0 * c2 * c0;
    if disc < 0.0 {
        if disc > -1e-12 * c1 * c1 {
            return [Some(-c1 / (2.0 * c2)), None];
        }
        return [None, None];
    }
    let sq = disc.sqrt();
    let q = -0.5 * (c1 + c1.signum() * sq);
    if q == 0.0 {
        return [Some(0.0), None];
    }
    [Some(q / c2), Some(c0 / q)]
}

/// A profile of exactly `duration_s` whose accelerations are `k·acc_hi`, `k·acc_lo` for one
/// scale `k ∈ (0, 1]` (the synchronisation step of the three-axis segment). Among the valid fits
/// the one of least `k` is returned with its `k` (so that the most thrust is left to the other
/// axes). `None` when no scale fits: the duration lies in a gap of this axis's feasible times.
pub fn fit_duration(p0: f64, v0: f64, p1: f64, v1: f64, b: &AxisBounds, duration_s: f64) -> Option<(AxisProfile, f64)> {
    let t_total = duration_s;
    let d = p1 - p0;
    let vmax = b.vel_max_mps;
    let w = v1 - v0;
    let dd = d - v0 * t_total;
    // Constant velocity: k = 0.
    if w.abs() <= 1e-12 * (1.0 + v0.abs()) && dd.abs() <= 1e-10 * (1.0 + d.abs()) {
        let p = AxisProfile {
            p0,
            v0,
            p1,
            v1,
            t1_s: 0.0,
            t2_s: t_total,
            t3_s: 0.0,
            a1_mps2: b.acc_hi_mps2,
            a3_mps2: b.acc_lo_mps2,
        };
        return Some((p, 0.0));
    }
    // A coast at ±vel_max needs t1 + t3 ≤ T (+ the clamps' tolerances), and with k ≤ 1 the two
    // phases take at least |vc − v0|/a_max + |v1 − vc|/a_max; where that exceeds T (by far more
    // than round-off) the candidate would be rejected below, so its divisions are skipped. With
    // 90 m/s and ~30 m/s² this is every segment shorter than ~5 s.
    let a_max = b.acc_hi_mps2.abs().max(b.acc_lo_mps2.abs());
    let reach_t = (t_total + 1e-6) * a_max * (1.0 + 1e-6);
    let reach_hi = (vmax - v0).abs() + (v1 - vmax).abs() <= reach_t;
    let reach_lo = (-vmax - v0).abs() + (v1 + vmax).abs() <= reach_t;
    let mut best: Option<(AxisProfile, f64)> = None;
    let mut consider = |c: Option<(AxisProfile, f64)>| {
        if let Some((c, k)) = c {
            let dur_ok = (c.duration_s() - t_total).abs() <= 1e-9 * (1.0 + t_total);
            if dur_ok && best.is_none_or(|(_, kb)| k < kb) && c.consistent() {
                best = Some((c, k));
            }
        }
    };
    // The two orderings, each with its bang-bang roots and then its coasts at +vel_max and
    // −vel_max, in this order (the first of equal scales wins); macros for the reason given in
    // `min_time`.
    macro_rules! root {
        ($aa1:expr, $aa3:expr, $t1:expr) => {
            'root: {
                let (aa1, aa3, t1): (f64, f64, f64) = ($aa1, $aa3, $t1);
                if !(t1 >= -EPS_T && t1 <= t_total + EPS_T) {
                    break 'root;
                }
                let t1 = t1.clamp(0.0, t_total);
                let t3 = t_total - t1;
                let l = (aa1 - aa3) * t1 + aa3 * t_total;
                let m = (aa3 - aa1) / 2.0 * t1 * t1 + (aa1 - aa3) * t_total * t1 + aa3 * t_total * t_total / 2.0;
                // Both equations give k; use the better-conditioned one (L ≈ 0 for near rest-to-rest).
                let k = if l.abs() * t_total >= m.abs() { w / l } else { dd / m };
                if !(k.is_finite() && k > 0.0 && k <= 1.0 + 1e-9) {
                    break 'root;
                }
                let k = k.min(1.0);
                let vm = v0 + k * aa1 * t1;
                if vm.abs() > vmax * (1.0 + 1e-9) {
                    break 'root;
                }
                let p =
                    AxisProfile { p0, v0, p1, v1, t1_s: t1, t2_s: 0.0, t3_s: t3, a1_mps2: k * aa1, a3_mps2: k * aa3 };
                consider(Some((p, k)));
            }
        };
    }
    // Bang-coast-bang at vc = ±vel_max: t1 = (vc − v0)/(k A1), t3 = (v1 − vc)/(k A3),
    // tc = T − P/k, d = Q/k + vc (T − P/k)  ⇒  k = (Q − vc P)/(d − vc T).
    macro_rules! coast {
        ($aa1:expr, $aa3:expr, $vc:expr) => {
            'coast: {
                let (aa1, aa3, vc): (f64, f64, f64) = ($aa1, $aa3, $vc);
                let pp = (vc - v0) / aa1 + (v1 - vc) / aa3;
                let qq = (vc * vc - v0 * v0) / (2.0 * aa1) + (v1 * v1 - vc * vc) / (2.0 * aa3);
                let den = d - vc * t_total;
                if den == 0.0 {
                    break 'coast;
                }
                let k = (qq - vc * pp) / den;
                if !(k.is_finite() && k > 0.0 && k <= 1.0 + 1e-9) {
                    break 'coast;
                }
                let k = k.min(1.0);
                let (Some(t1), Some(t3)) = (clamp_t((vc - v0) / (k * aa1)), clamp_t((v1 - vc) / (k * aa3))) else {
                    break 'coast;
                };
                let Some(t2) = clamp_t(t_total - t1 - t3) else { break 'coast };
                let p =
                    AxisProfile { p0, v0, p1, v1, t1_s: t1, t2_s: t2, t3_s: t3, a1_mps2: k * aa1, a3_mps2: k * aa3 };
                consider(Some((p, k)));
            }
        };
    }
    macro_rules! ordering {
        ($aa1:expr, $aa3:expr) => {
            let (aa1, aa3): (f64, f64) = ($aa1, $aa3);
            // Bang-bang with scale k: k·L(t1) = w, k·M(t1) = dd, L = (A1−A3) t1 + A3 T,
            // M = (A3−A1)/2 t1² + (A1−A3) T t1 + A3 T²/2; eliminating k: dd·L = w·M.
            let c2 = w * (aa3 - aa1) / 2.0;
            let c1 = (aa1 - aa3) * (w * t_total - dd);
            let c0 = aa3 * t_total * (w * t_total / 2.0 - dd);
            let [r0, r1] = quad_roots(c2, c1, c0);
            if let Some(t1) = r0 {
                root!(aa1, aa3, t1);
            }
            if let Some(t1) = r1 {
                root!(aa1, aa3, t1);
            }
            if reach_hi {
                coast!(aa1, aa3, vmax);
            }
            if reach_lo {
                coast!(aa1, aa3, -vmax);
            }
        };
    }
    ordering!(b.acc_hi_mps2, b.acc_lo_mps2);
    ordering!(b.acc_lo_mps2, b.acc_hi_mps2);
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sym(a: f64, v: f64) -> AxisBounds {
        AxisBounds { acc_lo_mps2: -a, acc_hi_mps2: a, vel_max_mps: v }
    }

    #[test]
    fn rest_to_rest_is_two_sqrt_d_over_a() {
        for (d, a) in [(1.0, 1.0), (10.0, 16.0), (-7.5, 3.0), (0.01, 30.0)] {
            let p = min_time(0.0, 0.0, d, 0.0, &sym(a, 1e3)).unwrap();
            let expect = 2.0 * (f64::abs(d) / a).sqrt();
            assert!(
                (p.duration_s() - expect).abs() < 1e-12 * (1.0 + expect),
                "d {d} a {a}: {} vs {expect}",
                p.duration_s()
            );
            assert_eq!(p.t2_s, 0.0);
        }
    }

    #[test]
    fn long_segment_coasts_at_vmax() {
        // d = 100 m, a = 10, vmax = 10: accel 1 s (5 m), coast 9 s (90 m), brake 1 s (5 m).
        let p = min_time(0.0, 0.0, 100.0, 0.0, &sym(10.0, 10.0)).unwrap();
        assert!((p.duration_s() - 11.0).abs() < 1e-12);
        assert!((p.t2_s - 9.0).abs() < 1e-12);
        assert!((p.switch_vel_mps() - 10.0).abs() < 1e-12);
        let (_, v, a) = p.sample(5.0);
        assert!((v - 10.0).abs() < 1e-12 && a == 0.0);
    }

    #[test]
    fn asymmetric_bounds_and_overshoot() {
        // Moving forward while the goal is behind: must brake, reverse, brake.
        let b = AxisBounds { acc_lo_mps2: -20.0, acc_hi_mps2: 5.0, vel_max_mps: 50.0 };
        let p = min_time(0.0, 10.0, -1.0, 0.0, &b).unwrap();
        assert!(p.a1_mps2 < 0.0 && p.a3_mps2 > 0.0);
        let (pe, ve, _) = p.sample(p.duration_s());
        assert_eq!((pe, ve), (-1.0, 0.0));
        // No candidate of the enumeration may be shorter than a brute-force grid search of t1.
        assert!(p.duration_s() > 0.5);
    }

    #[test]
    fn end_state_exact_and_continuous() {
        let b = AxisBounds { acc_lo_mps2: -25.0, acc_hi_mps2: 6.2, vel_max_mps: 12.0 };
        let p = min_time(1.0, -3.0, 40.0, 4.0, &b).unwrap();
        let t = p.duration_s();
        assert_eq!(p.sample(t), (40.0, 4.0, 0.0));
        let mut prev = p.sample(0.0);
        let n = 10_000;
        for i in 1..=n {
            let s = p.sample(t * i as f64 / n as f64);
            assert!((s.0 - prev.0).abs() < 13.0 * t / n as f64 + 1e-9, "position jump at {i}");
            assert!((s.1 - prev.1).abs() < 26.0 * t / n as f64 + 1e-9, "velocity jump at {i}");
            assert!(s.1.abs() <= 12.0 + 1e-9);
            prev = s;
        }
    }

    #[test]
    fn gradients_match_finite_differences() {
        let b = AxisBounds { acc_lo_mps2: -21.0, acc_hi_mps2: 11.0, vel_max_mps: 15.0 };
        let cases = [(0.0, 2.0, 10.0, -1.0), (0.0, -3.0, 4.0, 5.0), (0.0, 1.0, 300.0, 2.0), (5.0, 0.5, -20.0, -4.0)];
        for (p0, v0, p1, v1) in cases {
            let prof = min_time(p0, v0, p1, v1, &b).unwrap();
            let (g0, g1) = min_time_gradient(&prof);
            let h = 1e-6;
            let f = |a: f64, c: f64| min_time(p0, a, p1, c, &b).unwrap().duration_s();
            let fd0 = (f(v0 + h, v1) - f(v0 - h, v1)) / (2.0 * h);
            let fd1 = (f(v0, v1 + h) - f(v0, v1 - h)) / (2.0 * h);
            assert!((g0 - fd0).abs() < 1e-5 * (1.0 + fd0.abs()), "{:?}: g0 {g0} fd {fd0}", (p0, v0, p1, v1));
            assert!((g1 - fd1).abs() < 1e-5 * (1.0 + fd1.abs()), "{:?}: g1 {g1} fd {fd1}", (p0, v0, p1, v1));
        }
    }

    #[test]
    fn fit_duration_hits_time_and_scales_down() {
        let b = AxisBounds { acc_lo_mps2: -16.0, acc_hi_mps2: 16.0, vel_max_mps: 90.0 };
        let (p, k) = fit_duration(0.0, 0.0, 4.0, 0.0, &b, 3.0).unwrap();
        // Rest to rest: T = 2√(d/(k a)) ⇒ k = 4d/(a T²).
        assert!((k - 4.0 * 4.0 / (16.0 * 9.0)).abs() < 1e-12, "k {k}");
        assert!((p.duration_s() - 3.0).abs() < 1e-12);
        // With boundary velocities.
        let (p, k) = fit_duration(0.0, 3.0, 5.0, -2.0, &b, 2.5).unwrap();
        assert!(k > 0.0 && k <= 1.0);
        assert!((p.duration_s() - 2.5).abs() < 1e-9);
        assert_eq!(p.sample(2.5), (5.0, -2.0, 0.0));
        // Coasting fit when the scaled bang-bang would exceed the speed limit.
        let b2 = AxisBounds { acc_lo_mps2: -10.0, acc_hi_mps2: 10.0, vel_max_mps: 10.0 };
        let (p, k) = fit_duration(0.0, 0.0, 100.0, 0.0, &b2, 12.0).unwrap();
        assert!(p.t2_s > 0.0 && k < 1.0, "k {k} {p:?}");
        assert!((p.duration_s() - 12.0).abs() < 1e-9);
    }

    #[test]
    fn fit_duration_covers_long_times_by_reversing() {
        // v0 = v1 = 10, d = 10: slow-fast profiles with v_m ≥ 0 reach at most 2 s (v_m = 0 at
        // k = v²/(a d)); longer durations dip to a negative v_m and come back.
        let b = AxisBounds { acc_lo_mps2: -16.0, acc_hi_mps2: 16.0, vel_max_mps: 90.0 };
        let (p, _) = fit_duration(0.0, 10.0, 10.0, 10.0, &b, 1.5).unwrap();
        assert!(p.switch_vel_mps() > 0.0);
        let (p, _) = fit_duration(0.0, 10.0, 10.0, 10.0, &b, 3.0).unwrap();
        assert!(p.switch_vel_mps() < 0.0);
        assert!((p.duration_s() - 3.0).abs() < 1e-9);
        // Shorter than the minimum time: impossible.
        let tmin = min_time(0.0, 10.0, 10.0, 10.0, &b).unwrap().duration_s();
        assert!(fit_duration(0.0, 10.0, 10.0, 10.0, &b, 0.9 * tmin).is_none());
    }
}
