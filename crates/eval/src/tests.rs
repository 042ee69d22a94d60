use super::*;

fn nmpc_factory<'a>(
    sim_cfg: &'a sim::SimConfig,
    limits: pmm::Limits,
) -> impl Fn() -> Result<Box<dyn Controller>, EvalError> + Sync + 'a {
    move || {
        let mcfg = mpc::MpcConfig::default();
        let model = mpc_model_for(&sim_cfg.resolve_vehicle()?, &mcfg.model, sim_cfg.gravity_mps2);
        Ok(Box::new(NmpcController::new(&mcfg, model, limits, pmm::PmmConfig::default())?) as Box<dyn Controller>)
    }
}

fn setup<'a>(
    sim_cfg: &'a sim::SimConfig,
    eval_cfg: &'a EvalConfig,
    pmm_cfg: &'a pmm::PmmConfig,
    randomize: bool,
    seed: u64,
) -> EvalSetup<'a> {
    EvalSetup {
        sim_cfg,
        eval_cfg,
        limits: pmm::Limits::from_config(pmm_cfg),
        pmm_cfg,
        substeps: eval_cfg.substeps(sim_cfg.dt_s).unwrap(),
        randomize_dynamics: randomize,
        seed,
    }
}

#[test]
fn nmpc_hovers_and_flies_a_short_line_in_the_full_simulator() {
    let sim_cfg = sim::SimConfig::default();
    let eval_cfg = EvalConfig::default();
    let pmm_cfg = pmm::PmmConfig::default();
    let s = setup(&sim_cfg, &eval_cfg, &pmm_cfg, false, 0);
    let tasks = vec![
        from_waypoints("line", &[[0.0, 0.0, 0.0], [6.0, 0.0, 0.0]]).unwrap(),
        from_waypoints("diag", &[[0.0, 0.0, 0.0], [3.0, -2.0, 1.5]]).unwrap(),
    ];
    let f = nmpc_factory(&sim_cfg, s.limits);
    let r = evaluate(&tasks, &f, &s).unwrap();
    for x in &r {
        assert!(x.success, "{x:?}");
        // Approach times: one per `eval.approach_radii_m` (5, 2, 1 m), in order, each reached no
        // later than the next smaller radius and the 0.5 m arrival. The 6 m line starts outside
        // 5 m, so its 5 m time is after the start; the 3.9 m diagonal starts inside it.
        let radii: Vec<f64> = x.approach.iter().map(|a| a.radius_m).collect();
        assert_eq!(radii, eval_cfg.approach_radii_m);
        let times: Vec<f64> = x.approach.iter().map(|a| a.time_s.unwrap()).chain(x.arrival_time_s).collect();
        assert!(times.windows(2).all(|w| w[0] <= w[1]), "{times:?}");
        for a in &x.approach {
            assert!((a.time_ratio.unwrap() - a.time_s.unwrap() / x.pmm_time_s).abs() < 1e-12);
        }
    }
    assert!(r[0].approach[0].time_s.unwrap() > 0.2, "{:?}", r[0].approach);
    assert_eq!(r[1].approach[0].time_s, Some(0.01), "{:?}", r[1].approach);
    // The 6 m line: arrival close to the PMM time and a tight track. (The 0.7 s diagonal asks for
    // 3.5 g from rest in a few tenths of a second, which the 50 ms motors cannot follow as closely.)
    assert!(r[0].arrival_time_s.unwrap() < r[0].pmm_time_s + 0.3, "{:?}", r[0]);
    // RMSE: 0.14 m on the airmode allocator; with thrust priority the NMPC's pitch-up from rest
    // waits for thrust above its 5 m/s² floor (docs/MPC.md): measured 0.395 m.
    assert!(r[0].rmse_to_reference_m.unwrap() < 0.45, "{:?}", r[0]);
    assert!(r[1].arrival_time_s.unwrap() < r[1].pmm_time_s + 0.6, "{:?}", r[1]);
    // Hover: start at the goal (PMM time 0 → 3 s flight).
    let hover = from_waypoints("hover", &[[1.0, 2.0, 3.0], [1.0, 2.0, 3.0]]).unwrap();
    let mut c = f().unwrap();
    let fs = FlightSetup {
        vehicle: sim_cfg.resolve_vehicle().unwrap(),
        sim_cfg: &sim_cfg,
        eval_cfg: &eval_cfg,
        substeps: 10,
        pmm_time_s: 0.0,
    };
    let (res, log) = fly(&hover, c.as_mut(), &fs, true);
    assert!(res.success, "{res:?}");
    let worst = log.iter().map(|l| flight_dist(l.state.pos_world, [1.0, 2.0, 3.0])).fold(0.0, f64::max);
    assert!(worst < 0.05, "hover drifted {worst} m");
    assert!(c.solve_stats().unwrap().failures == 0);
}

fn flight_dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

#[test]
fn evaluation_is_reproducible_whatever_the_thread_count() {
    let sim_cfg = sim::SimConfig::default();
    let eval_cfg = EvalConfig::default();
    let pmm_cfg = pmm::PmmConfig::default();
    let tasks = random_tasks(3, 2.0, 11);
    let go = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let s = setup(&sim_cfg, &eval_cfg, &pmm_cfg, true, 5);
            let f = nmpc_factory(&sim_cfg, s.limits);
            evaluate(&tasks, &f, &s).unwrap()
        })
    };
    let (a, b) = (go(1), go(2));
    // Everything but the wall-clock-free figures must match: all of them are simulated.
    assert_eq!(a, b);
    let sm = summarize(&a);
    assert_eq!(sm.n, 3);
    // Recording the paths of the first two changes no result; each path starts at its task's start
    // and ends where the judged flight ended.
    let s = setup(&sim_cfg, &eval_cfg, &pmm_cfg, true, 5);
    let f = nmpc_factory(&sim_cfg, s.limits);
    let (c, paths) = evaluate_recorded(&tasks, &f, &s, 2).unwrap();
    assert_eq!(a, c);
    assert_eq!(paths.len(), 2);
    for (p, (t, r)) in paths.iter().zip(tasks.iter().zip(&c)) {
        assert!(p.len() > 10);
        assert!(flight_dist(p[0], t.start.position) < 1e-9);
        let end = *p.last().unwrap();
        assert!((flight_dist(end, t.goal.position) - r.final_position_error_m).abs() < 0.05, "{end:?} vs {r:?}");
    }
}

#[test]
fn summary_and_quantiles() {
    assert_eq!(quantile(&[1.0, 2.0, 3.0, 4.0], 0.5), Some(2.5));
    assert_eq!(quantile(&[], 0.5), None);
    let mk = |ok: bool, ratio: Option<f64>| FlightResult {
        approach: vec![
            Approach { radius_m: 5.0, time_s: Some(0.5), time_ratio: Some(if ok { 0.5 } else { 0.9 }) },
            Approach { radius_m: 1.0, time_s: ratio, time_ratio: ratio.map(|r| r - 0.1) },
        ],
        id: "x".into(),
        success: ok,
        arrival_time_s: ratio,
        pmm_time_s: 1.0,
        time_ratio: ratio,
        max_speed_mps: 0.0,
        final_position_error_m: 0.0,
        final_heading_error_rad: if ok { 0.1 } else { f64::NAN },
        out_of_bounds: !ok,
        rmse_to_reference_m: None,
        duration_s: 1.0,
        waypoints: vec![],
        error: None,
    };
    let s = summarize(&[mk(true, Some(1.2)), mk(false, None), mk(true, Some(1.4)), mk(true, Some(1.0))]);
    assert_eq!(s.success_rate, 0.75);
    assert_eq!(s.median_time_ratio, Some(1.2));
    assert_eq!(s.arrived_rate, 0.75);
    // The heading median skips the NaN of the failed flight.
    assert_eq!(s.final_heading_error_rad.p50, Some(0.1));
    // Approach: every flight came within 5 m (ratios 0.5, 0.9, 0.5, 0.5), three within 1 m.
    assert_eq!(s.approach.len(), 2);
    assert_eq!(
        (s.approach[0].radius_m, s.approach[0].reached_rate, s.approach[0].median_time_ratio),
        (5.0, 1.0, Some(0.5))
    );
    assert_eq!(s.approach[1].reached_rate, 0.75);
    assert!((s.approach[1].median_time_ratio.unwrap() - 1.1).abs() < 1e-12);
    // No waypoints: no closest-approach percentiles. With them: over every waypoint of every
    // flight, skipping one never approached (a flight that failed at its first step).
    assert_eq!(s.waypoint_closest_m.p50, None);
    let pass = |closest_m: f64| crate::WaypointPass { closest_m, time_s: 1.0, speed_mps: 2.0 };
    let mut a = mk(true, Some(1.0));
    a.waypoints = vec![pass(0.1), pass(0.4)];
    let mut b = mk(true, Some(1.0));
    b.waypoints = vec![pass(0.2), pass(f64::INFINITY)];
    let s = summarize(&[a, b]);
    assert_eq!(s.waypoint_closest_m.p50, Some(0.2));
    assert!((s.waypoint_closest_m.p90.unwrap() - 0.36).abs() < 1e-12);
}

#[test]
fn config_validation_names_fields() {
    let e = EvalConfig { arrival_radius_m: 0.0, ..Default::default() }.validate().unwrap_err();
    assert!(e.to_string().contains("arrival_radius_m"));
    let e = EvalConfig { approach_radii_m: vec![2.0, f64::NAN], ..Default::default() }.validate().unwrap_err();
    assert!(e.to_string().contains("approach_radii_m"), "{e}");
    let e = EvalConfig { control_period_s: 0.0105, ..Default::default() }.substeps(0.001).unwrap_err();
    assert!(e.to_string().contains("control_period_s"));
}

/// Sum of the absolute differences of two commands' thrust (m/s²) and body rates (rad/s).
fn command_diff(a: &sim::Ctbr, b: &sim::Ctbr) -> f64 {
    (a.thrust_mps2 - b.thrust_mps2).abs()
        + (0..3).map(|k| (a.rates_body_rad_s[k] - b.rates_body_rad_s[k]).abs()).sum::<f64>()
}

/// The paper's zigzag [m].
const ZIGZAG: [[f64; 3]; 5] =
    [[0.0, 0.0, 0.0], [10.0, 5.0, 0.0], [20.0, -5.0, 0.0], [30.0, 5.0, 0.0], [40.0, 0.0, 0.0]];

fn replanning_factory<'a>(
    sim_cfg: &'a sim::SimConfig,
    limits: pmm::Limits,
    radius_m: f64,
) -> impl Fn() -> Result<Box<dyn Controller>, EvalError> + Sync + 'a {
    move || {
        let mcfg = mpc::MpcConfig::default();
        let model = mpc_model_for(&sim_cfg.resolve_vehicle()?, &mcfg.model, sim_cfg.gravity_mps2);
        Ok(Box::new(ReplanningNmpc::new(&mcfg, model, limits, &pmm::PmmConfig::default(), radius_m)?)
            as Box<dyn Controller>)
    }
}

/// The re-planning NMPC (the imitation expert) flies state to state like the plan-once NMPC, on a
/// randomised vehicle too, and its command depends on the state, not on the clock: two fresh
/// controllers reset at the same state give the same command at t = 0 and at t = 3.7 s.
#[test]
fn replanning_nmpc_flies_state_to_state_and_its_command_does_not_depend_on_the_clock() {
    let sim_cfg = sim::SimConfig::default();
    let eval_cfg = EvalConfig::default();
    let pmm_cfg = pmm::PmmConfig::default();
    let s = setup(&sim_cfg, &eval_cfg, &pmm_cfg, true, 4);
    let tasks = vec![
        from_waypoints("line", &[[0.0, 0.0, 0.0], [6.0, 0.0, 0.0]]).unwrap(),
        from_waypoints("diag", &[[0.0, 0.0, 0.0], [-4.0, 3.0, -2.0]]).unwrap(),
    ];
    let f = replanning_factory(&sim_cfg, s.limits, eval_cfg.waypoint_switch_radius_m);
    for x in evaluate(&tasks, &f, &s).unwrap() {
        assert!(x.success, "{x:?}");
        assert!(x.time_ratio.unwrap() < 1.3, "{x:?}");
    }
    let vehicle = sim_cfg.resolve_vehicle().unwrap();
    let mut state = sim::State::hover_at_yaw([-2.0, 1.0, -1.0], 0.3, &vehicle);
    state.vel_world = [-1.0, 1.0, -0.5];
    // Ten calls at the same state from a fresh reset (the first is a cold start), from t = 0 and
    // from t = 3.7 s.
    let warm = |t0: f64, state: &sim::State| {
        let mut c = f().unwrap();
        c.reset(&tasks[1], state).unwrap();
        (0..10).map(|k| c.control(t0 + 0.01 * k as f64, state)).last().unwrap()
    };
    let (ca, cb) = (warm(0.0, &state), warm(3.7, &state));
    assert!((ca.thrust_mps2 - cb.thrust_mps2).abs() < 1e-6, "{ca:?} {cb:?}");
    for k in 0..3 {
        assert!((ca.rates_body_rad_s[k] - cb.rates_body_rad_s[k]).abs() < 1e-6, "{ca:?} {cb:?}");
    }
    // Not a constant: another state, another command.
    state.vel_world = [2.0, 0.0, 0.0];
    let cc = warm(0.0, &state);
    assert!(command_diff(&cc, &ca) > 0.1, "{ca:?} {cc:?}");
}

/// Through waypoints, a vehicle that strays more than `PATH_DEVIATION_M` from the followed plan
/// gets a plan through the remaining waypoints from where it is: the command is then the one of a
/// controller reset at that state, whatever the state at the start was.
#[test]
fn replanning_nmpc_replans_through_the_waypoints_when_the_vehicle_strays_from_its_plan() {
    let sim_cfg = sim::SimConfig::default();
    let eval_cfg = EvalConfig::default();
    let pmm_cfg = pmm::PmmConfig::default();
    let s = setup(&sim_cfg, &eval_cfg, &pmm_cfg, false, 1);
    let task = from_waypoints("zigzag", &ZIGZAG).unwrap();
    let f = replanning_factory(&sim_cfg, s.limits, eval_cfg.waypoint_switch_radius_m);
    let vehicle = sim_cfg.resolve_vehicle().unwrap();
    let start = sim::State::hover_at_yaw(ZIGZAG[0], 0.0, &vehicle);
    let calls = |c: &mut Box<dyn Controller>, state: &sim::State, t0: f64| {
        (0..10).map(|k| c.control(t0 + 0.01 * k as f64, state)).last().unwrap()
    };
    let far = |off_m: f64| {
        let mut st = sim::State::hover_at_yaw([0.5, off_m, 0.0], 0.0, &vehicle);
        st.vel_world = [3.0, 0.0, 0.0];
        st
    };
    // The command after flying from the start and then being found at `off_m` off the plan's
    // start, against that of a controller reset there: the difference of the two.
    let against_reset = |off_m: f64| {
        let there = far(off_m);
        let mut a = f().unwrap();
        a.reset(&task, &start).unwrap();
        calls(&mut a, &start, 0.0);
        let ca = calls(&mut a, &there, 0.1);
        let mut b = f().unwrap();
        b.reset(&task, &there).unwrap();
        let cb = calls(&mut b, &there, 0.1);
        command_diff(&ca, &cb)
    };
    // Strayed 3 m: the same command as a controller reset there.
    let d = against_reset(3.0);
    assert!(d < 1e-3, "{d}");
    // Within the deviation limit the plan made at the start is kept: another command.
    let d = against_reset(0.6);
    assert!(d > 0.1, "{d}");
}

/// Through waypoints the re-planning NMPC follows the plan made at the start or the last switch:
/// on the paper's zigzag it arrives within 6 % of the plan-once NMPC (4.10 s against 3.93 s),
/// where re-planning through the next waypoint at every call slowed it to 5.02 s.
#[test]
fn replanning_nmpc_flies_through_waypoints_at_speed() {
    let sim_cfg = sim::SimConfig::default();
    let eval_cfg = EvalConfig::default();
    let pmm_cfg = pmm::PmmConfig::default();
    let s = setup(&sim_cfg, &eval_cfg, &pmm_cfg, false, 1);
    let tasks = [from_waypoints("zigzag", &ZIGZAG).unwrap()];
    let f = replanning_factory(&sim_cfg, s.limits, eval_cfg.waypoint_switch_radius_m);
    let x = evaluate(&tasks, &f, &s).unwrap().remove(0);
    assert!(x.success, "{x:?}");
    let t = x.arrival_time_s.unwrap();
    assert!(t < 4.3, "zigzag arrival {t} s");
    // Through each waypoint, not past it, and without stopping there.
    assert_eq!(x.waypoints.len(), 3);
    for w in &x.waypoints {
        assert!(w.closest_m < 0.5 && w.speed_mps > 5.0 && w.time_s > 0.0 && w.time_s < t, "{w:?}");
    }
}

/// The closest approach to a waypoint is taken on the straight path between control steps, with
/// its time and speed interpolated; a later, farther step leaves it alone.
#[test]
fn waypoint_pass_is_the_closest_point_of_the_path_between_steps() {
    let mut p = crate::flight::WaypointPass::none();
    let w = [0.0, 0.5, 0.0];
    p.update(w, [-1.0, 0.0, 0.0], [1.0, 0.0, 0.0], 2.0, 0.1, [10.0, 12.0]);
    assert!(
        (p.closest_m - 0.5).abs() < 1e-12 && (p.time_s - 2.05).abs() < 1e-12 && (p.speed_mps - 11.0).abs() < 1e-12,
        "{p:?}"
    );
    p.update(w, [1.0, 0.0, 0.0], [3.0, 0.0, 0.0], 2.1, 0.1, [12.0, 14.0]);
    assert!((p.closest_m - 0.5).abs() < 1e-12 && (p.time_s - 2.05).abs() < 1e-12, "{p:?}");
    // A step that ends before the waypoint: its end point is the closest.
    let mut q = crate::flight::WaypointPass::none();
    q.update(w, [-3.0, 0.5, 0.0], [-1.0, 0.5, 0.0], 0.0, 0.1, [5.0, 6.0]);
    assert!(
        (q.closest_m - 1.0).abs() < 1e-12 && (q.time_s - 0.1).abs() < 1e-12 && (q.speed_mps - 6.0).abs() < 1e-12,
        "{q:?}"
    );
}
