//! Property tests over random problems, and seeded random problem sets for the limit checks.
use pmm::{plan, segment, state_to_state, Limits, LtdSettings, PmmConfig, Trajectory};
use proptest::prelude::*;
use rand::{RngExt, SeedableRng};

fn thrust(a: &[f64; 3], g: f64) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + (a[2] + g) * (a[2] + g)).sqrt()
}

/// 1 ms sampling: thrust norm, per-axis speed, waypoints within 1e-6 m, exact end velocity.
fn check(tr: &Trajectory, wps: &[[f64; 3]], v1: &[f64; 3], l: &Limits) -> Result<(), String> {
    let total = tr.total_time_s();
    if !(total >= 0.0) || tr.segment_times_s().iter().any(|t| !(*t >= 0.0)) {
        return Err("negative or NaN time".into());
    }
    let n = (total / 1e-3).ceil() as usize;
    for k in 0..=n {
        let t = (k as f64 * 1e-3).min(total);
        let s = tr.sample(t);
        if thrust(&s.a, l.g_mps2) > l.max_acc_norm_mps2 + 0.01 {
            return Err(format!("thrust {} at {t}", thrust(&s.a, l.g_mps2)));
        }
        if s.v.iter().any(|v| v.abs() > l.max_vel_mps + 1e-9) {
            return Err(format!("speed {:?} at {t}", s.v));
        }
    }
    let mut t = 0.0;
    for (j, w) in wps.iter().enumerate() {
        if j > 0 {
            t += tr.segment_times_s()[j - 1];
        }
        let s = tr.sample(t);
        for i in 0..3 {
            if (s.p[i] - w[i]).abs() > 1e-6 {
                return Err(format!("waypoint {j} missed: {:?} vs {w:?}", s.p));
            }
        }
    }
    let e = tr.sample(total + 1.0);
    if e.v != *v1 || e.a != [0.0; 3] {
        return Err(format!("end state {e:?}"));
    }
    Ok(())
}

fn v3(r: f64) -> impl Strategy<Value = [f64; 3]> {
    [-r..r, -r..r, -r..r]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    #[test]
    fn state_to_state_respects_limits_and_ends_at_rest(p0 in v3(20.0), v0 in v3(8.0), goal in v3(20.0),
                                                       f in 12.0f64..60.0, vmax in 8.0f64..40.0) {
        let l = Limits { max_acc_norm_mps2: f, max_vel_mps: vmax, g_mps2: 9.8066 };
        let s = state_to_state(p0, v0, goal, &l).unwrap();
        prop_assert!(s.duration_s() >= 0.0);
        let n = 400;
        for i in 0..=n {
            let smp = s.sample(s.duration_s() * i as f64 / n as f64);
            prop_assert!(thrust(&smp.a, l.g_mps2) <= f + 1e-9, "thrust {}", thrust(&smp.a, l.g_mps2));
            prop_assert!(smp.v.iter().all(|v| v.abs() <= vmax + 1e-9));
        }
        let e = s.sample(s.duration_s() + 0.5);
        prop_assert_eq!(e.p, goal);
        prop_assert_eq!(e.v, [0.0; 3]);
        let st = s.sample(0.0);
        prop_assert!((0..3).all(|i| (st.p[i] - p0[i]).abs() < 1e-12 && (st.v[i] - v0[i]).abs() < 1e-12));
    }

    #[test]
    fn larger_thrust_limit_never_longer(p0 in v3(20.0), v0 in v3(6.0), p1 in v3(20.0), v1 in v3(6.0),
                                        f in 12.0f64..40.0, extra in 0.0f64..30.0) {
        let lo = Limits { max_acc_norm_mps2: f, max_vel_mps: 30.0, g_mps2: 9.8066 };
        let hi = Limits { max_acc_norm_mps2: f + extra, ..lo };
        // Tight LTD so that the comparison is of the decomposition's optimum, not its tolerance.
        let ltd = LtdSettings { precision_mps2: 1e-7, max_iter: 200 };
        let a = segment(p0, v0, p1, v1, &lo, &ltd).unwrap().duration_s();
        let b = segment(p0, v0, p1, v1, &hi, &ltd).unwrap().duration_s();
        prop_assert!(b <= a * (1.0 + 1e-6) + 1e-9, "F {f} -> {}: {a} -> {b}", f + extra);
    }

    #[test]
    fn multi_waypoint_respects_limits(wps in proptest::collection::vec(v3(15.0), 2..6), v0 in v3(3.0), v1 in v3(3.0)) {
        let l = Limits::default();
        let tr = plan(&wps, v0, v1, &l, &PmmConfig::default()).unwrap();
        prop_assert_eq!(tr.segment_times_s().len(), wps.len() - 1);
        prop_assert_eq!(tr.waypoint_velocities().len(), wps.len());
        if let Err(e) = check(&tr, &wps, &v1, &l) { prop_assert!(false, "{}", e); }
    }
}

/// Seeded random problem sets (three, of different character) for the 1 ms limit checks.
#[test]
fn seeded_problem_sets_respect_limits() {
    let cfg = PmmConfig::default();
    for (seed, n_wp, span, vmax, f) in
        [(1u64, 4usize, 20.0, 90.0, 34.32), (2, 8, 10.0, 6.0, 20.0), (3, 6, 40.0, 15.0, 50.0)]
    {
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(seed);
        let l = Limits { max_acc_norm_mps2: f, max_vel_mps: vmax, g_mps2: 9.8066 };
        for _ in 0..5 {
            let wps: Vec<[f64; 3]> = (0..n_wp)
                .map(|_| [rng.random_range(-span..span), rng.random_range(-span..span), rng.random_range(-span..span)])
                .collect();
            let v0 = [rng.random_range(-1.0..1.0) * vmax.min(5.0), 0.0, 0.0];
            let v1 = [0.0, rng.random_range(-1.0..1.0) * vmax.min(5.0), 0.0];
            let tr = plan(&wps, v0, v1, &l, &cfg).unwrap();
            check(&tr, &wps, &v1, &l).unwrap_or_else(|e| panic!("seed {seed}: {e}"));
        }
    }
}

#[test]
fn duplicate_waypoints_give_zero_time_segments() {
    let l = Limits::default();
    let wps = [[0.0, 0.0, 0.0], [5.0, 2.0, 1.0], [5.0, 2.0, 1.0], [10.0, -3.0, 0.0], [10.0, -3.0, 0.0]];
    let tr = plan(&wps, [0.0; 3], [0.0; 3], &l, &PmmConfig::default()).unwrap();
    assert_eq!(tr.segment_times_s().len(), 4);
    assert_eq!(tr.segment_times_s()[1], 0.0);
    assert_eq!(tr.segment_times_s()[3], 0.0);
    assert_eq!(tr.waypoint_velocities()[1], tr.waypoint_velocities()[2]);
    check(&tr, &wps, &[0.0; 3], &l).unwrap();
    // Same total as without the duplicates.
    let tr2 = plan(&[wps[0], wps[1], wps[3]], [0.0; 3], [0.0; 3], &l, &PmmConfig::default()).unwrap();
    assert_eq!(tr.total_time_s(), tr2.total_time_s());
}

#[test]
fn start_equal_goal() {
    let l = Limits::default();
    let tr = plan(&[[1.0, 2.0, 3.0], [1.0, 2.0, 3.0]], [0.0; 3], [0.0; 3], &l, &PmmConfig::default()).unwrap();
    assert_eq!(tr.total_time_s(), 0.0);
    assert_eq!(tr.sample(1.0).p, [1.0, 2.0, 3.0]);
    // With a start velocity the vehicle must leave and come back.
    let tr = plan(&[[1.0, 2.0, 3.0], [1.0, 2.0, 3.0]], [4.0, 0.0, 0.0], [0.0; 3], &l, &PmmConfig::default()).unwrap();
    assert!(tr.total_time_s() > 0.0);
    check(&tr, &[[1.0, 2.0, 3.0], [1.0, 2.0, 3.0]], &[0.0; 3], &l).unwrap();
}

#[test]
fn non_zero_end_velocity_is_exact() {
    let l = Limits::default();
    let v1 = [3.0, -2.0, 1.5];
    let wps = [[0.0; 3], [4.0, 4.0, 0.0], [8.0, 0.0, 2.0]];
    let tr = plan(&wps, [1.0, 0.0, 0.0], v1, &l, &PmmConfig::default()).unwrap();
    check(&tr, &wps, &v1, &l).unwrap();
}

#[test]
fn every_rejected_input_names_its_field() {
    let l = Limits::default();
    let c = PmmConfig::default();
    let ok = [[0.0; 3], [1.0, 0.0, 0.0]];
    let cases: Vec<(Result<Trajectory, pmm::PmmError>, &str)> = vec![
        (plan(&ok[..1], [0.0; 3], [0.0; 3], &l, &c), "waypoints"),
        (plan(&[], [0.0; 3], [0.0; 3], &l, &c), "waypoints"),
        (plan(&[[0.0; 3], [f64::NAN, 0.0, 0.0]], [0.0; 3], [0.0; 3], &l, &c), "waypoints[1]"),
        (plan(&ok, [f64::INFINITY, 0.0, 0.0], [0.0; 3], &l, &c), "start_velocity"),
        (plan(&ok, [0.0; 3], [0.0, 91.0, 0.0], &l, &c), "end_velocity"),
        (plan(&ok, [0.0; 3], [0.0; 3], &Limits { max_acc_norm_mps2: 9.0, ..l }, &c), "max_acc_norm"),
        (plan(&ok, [0.0; 3], [0.0; 3], &Limits { max_vel_mps: 0.0, ..l }, &c), "max_vel"),
        (plan(&ok, [0.0; 3], [0.0; 3], &Limits { g_mps2: f64::NAN, ..l }, &c), "`g`"),
        (plan(&ok, [0.0; 3], [0.0; 3], &l, &PmmConfig { run2_reduction: 0.0, ..c.clone() }), "run2_reduction"),
    ];
    for (r, field) in cases {
        let e = r.unwrap_err().to_string();
        assert!(e.contains(field), "`{e}` should name {field}");
    }
}

#[test]
fn a_fast_start_through_waypoints_on_its_way_loses_no_time() {
    // A plan re-made in flight: 8 m along the line at 21.7 m/s, waypoints ahead on the same line.
    // Passing through them costs nothing over flying straight to the last one; a first guess that
    // stops at the first waypoint left the descent in an overshoot-and-return plan (2.95 s).
    let l = Limits::default();
    let cfg = PmmConfig::default();
    let start = [7.99, 0.0, 0.0];
    let v0 = [21.7, 0.0, 0.0];
    let through =
        plan(&[start, [13.33, 0.0, 0.0], [26.67, 0.0, 0.0], [40.0, 0.0, 0.0]], v0, [0.0; 3], &l, &cfg).unwrap();
    let direct = plan(&[start, [40.0, 0.0, 0.0]], v0, [0.0; 3], &l, &cfg).unwrap();
    let (t, d) = (through.total_time_s(), direct.total_time_s());
    assert!(t < 1.01 * d, "through the waypoints {t:.3} s, straight {d:.3} s");
    check(&through, &[start, [13.33, 0.0, 0.0], [26.67, 0.0, 0.0], [40.0, 0.0, 0.0]], &[0.0; 3], &l).unwrap();
}
