//! Closed-loop tests: the NMPC flies its own model as the plant (RK4 at 1 ms, control at 100 Hz).

use mpc::{MpcConfig, MpcError, MpcModel, MpcState, Nmpc, RefPoint, NX};

const PLANT_DT_S: f64 = 0.001;
const CONTROL_DT_S: f64 = 0.01;

/// Flies `duration_s` from `x0`; returns the states at each control instant and the controller.
fn fly(
    cfg: &MpcConfig,
    x0: MpcState,
    reference: &dyn Fn(f64) -> RefPoint,
    duration_s: f64,
) -> (Vec<(f64, [f64; NX])>, Nmpc) {
    let model = cfg.model.clone();
    let mut nmpc = Nmpc::new(cfg, model.clone()).expect("valid config");
    let mut x = x0.to_array();
    let mut log = Vec::new();
    let steps = (duration_s / CONTROL_DT_S).round() as usize;
    for s in 0..steps {
        let t = s as f64 * CONTROL_DT_S;
        let out = nmpc.control(&MpcState::from_array(&x), reference, t);
        assert!(out.ok, "control step at t = {t} failed");
        let u = [out.thrust_mps2, out.rates_body_rad_s[0], out.rates_body_rad_s[1], out.rates_body_rad_s[2]];
        for _ in 0..(CONTROL_DT_S / PLANT_DT_S).round() as usize {
            x = model.rk4_step(&x, &u, PLANT_DT_S);
        }
        log.push((t + CONTROL_DT_S, x));
    }
    (log, nmpc)
}

#[test]
fn hover_is_held_within_a_centimetre() {
    let cfg = MpcConfig::default();
    let reference = |_t: f64| RefPoint::hover([0.0; 3], 0.0);
    let (log, nmpc) = fly(&cfg, MpcState::hover_at([0.0; 3]), &reference, 3.0);
    let worst = log.iter().map(|(_, x)| (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt()).fold(0.0, f64::max);
    assert!(worst < 0.01, "hover drifted {worst} m");
    let st = nmpc.stats();
    assert_eq!(st.steps, 300);
    assert_eq!(st.failures, 0);
    assert!(st.median_s > 0.0 && st.p99_s >= st.median_s && st.max_s >= st.p99_s);
}

#[test]
fn hover_recovers_from_an_offset() {
    let cfg = MpcConfig::default();
    let reference = |_t: f64| RefPoint::hover([0.0, 0.0, 0.0], 0.5);
    let (log, _) = fly(&cfg, MpcState::hover_at([1.0, -1.0, 0.5]), &reference, 3.0);
    let x = log.last().unwrap().1;
    let err = (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt();
    assert!(err < 0.05, "still {err} m off after 3 s");
    // Heading 0.5 rad about z reached.
    let yaw = 2.0 * x[6].atan2(x[3]);
    assert!((yaw - 0.5).abs() < 0.05, "yaw {yaw}");
}

/// 1-D bang-bang along x: +10 m/s² for 1 s, −10 m/s² for 1 s (10 m, 10 m/s peak), then hover.
fn bang_bang(t: f64) -> RefPoint {
    let a = 10.0;
    let (p, v, acc) = if t <= 0.0 {
        (0.0, 0.0, a)
    } else if t < 1.0 {
        (0.5 * a * t * t, a * t, a)
    } else if t < 2.0 {
        let s = t - 1.0;
        (5.0 + 10.0 * s - 0.5 * a * s * s, 10.0 - a * s, -a)
    } else {
        (10.0, 0.0, 0.0)
    };
    RefPoint { pos_world: [p, 0.0, 0.0], vel_world: [v, 0.0, 0.0], acc_world: [acc, 0.0, 0.0], yaw_rad: 0.0 }
}

#[test]
fn bang_bang_reference_is_tracked() {
    let cfg = MpcConfig::default();
    let (log, nmpc) = fly(&cfg, MpcState::hover_at([0.0; 3]), &bang_bang, 3.0);
    let mut se = 0.0;
    for (t, x) in &log {
        let r = bang_bang(*t);
        se += (0..3).map(|i| (x[i] - r.pos_world[i]).powi(2)).sum::<f64>();
    }
    let rmse = (se / log.len() as f64).sqrt();
    eprintln!("bang-bang RMSE {rmse:.4} m, stats {:?}", nmpc.stats());
    assert!(rmse < 0.15, "RMSE {rmse} m");
    let x = log.last().unwrap().1;
    assert!((x[0] - 10.0).abs() < 0.1 && x[2].abs() < 0.1, "final position {:?}", &x[0..3]);
}

#[test]
fn non_finite_state_falls_back_and_is_counted() {
    let cfg = MpcConfig::default();
    // A low thrust floor, so that the first plan's inputs are off their bounds and change from one
    // shooting step to the next (the shifted-plan check below needs a plan that is not flat).
    let model = mpc::MpcModel { thrust_min_mps2: 1.0, ..cfg.model.clone() };
    let mut nmpc = Nmpc::new(&cfg, model).unwrap();
    let reference = |t: f64| bang_bang(t);
    let good = MpcState::hover_at([0.0; 3]);
    let first = nmpc.control(&good, &reference, 0.0);
    assert!(first.ok);
    let plan = nmpc.predicted_inputs().to_vec();
    let mut bad = good;
    bad.vel_world[1] = f64::NAN;
    let out = nmpc.control(&bad, &reference, 0.01);
    assert!(!out.ok);
    assert!(out.thrust_mps2.is_finite() && out.rates_body_rad_s.iter().all(|r| r.is_finite()));
    let m = nmpc.model().clone();
    assert!(out.thrust_mps2 >= m.thrust_min_mps2 && out.thrust_mps2 <= m.thrust_max_mps2);
    // The fallback is the previous plan shifted by 0.01 s = 1/5 of a shooting step (interpolated).
    let expect: Vec<f64> = (0..4).map(|j| plan[0][j] + 0.2 * (plan[1][j] - plan[0][j])).collect();
    let got = [out.thrust_mps2, out.rates_body_rad_s[0], out.rates_body_rad_s[1], out.rates_body_rad_s[2]];
    for j in 0..4 {
        assert!((got[j] - expect[j]).abs() < 1e-9, "fallback input {j}: {} vs shifted plan {}", got[j], expect[j]);
    }
    assert!((plan[0][1] - plan[1][1]).abs() + (plan[0][0] - plan[1][0]).abs() > 1e-6, "plan too flat to tell");
    let zero_quat = MpcState { quat_body_to_world: [0.0; 4], ..good };
    assert!(!nmpc.control(&zero_quat, &reference, 0.02).ok);
    assert!(!nmpc.control(&good, &reference, f64::NAN).ok);
    let st = nmpc.stats();
    assert_eq!((st.steps, st.failures), (4, 3));
    // A good state afterwards is solved again.
    assert!(nmpc.control(&good, &reference, 0.03).ok);
    assert_eq!(nmpc.stats().failures, 3);
}

#[test]
fn failed_qp_falls_back_without_panicking() {
    // One interior-point iteration cannot solve the QP: every step must fall back, be counted,
    // and still return bounded commands.
    let cfg = MpcConfig { qp_max_iter: 1, ..MpcConfig::default() };
    let mut nmpc = Nmpc::new(&cfg, cfg.model.clone()).unwrap();
    let x = MpcState::hover_at([0.0; 3]);
    for s in 0..5 {
        let out = nmpc.control(&x, &bang_bang, s as f64 * 0.01);
        assert!(!out.ok);
        assert!(out.thrust_mps2.is_finite());
    }
    assert_eq!(nmpc.stats().failures, 5);
}

#[test]
fn invalid_config_is_a_typed_error_naming_the_field() {
    let cfg = MpcConfig { step_s: 0.0, ..MpcConfig::default() };
    match Nmpc::new(&cfg, MpcModel::default()) {
        Err(MpcError::InvalidConfig { field, .. }) => assert_eq!(field, "step_s"),
        Err(e) => panic!("wrong error {e}"),
        Ok(_) => panic!("accepted step_s = 0"),
    }
    let mut model = MpcModel::default();
    model.drag_body_n_per_mps[2] = -1.0;
    let err = Nmpc::new(&MpcConfig::default(), model).err().expect("negative drag accepted");
    assert!(err.to_string().contains("model.drag_body_n_per_mps"), "{err}");
}

#[test]
fn fast_line_reference_is_tracked() {
    // 28.8 m/s peak (the paper's PMM+NMPC line): 18 m/s² for 1.6 s, then −18 m/s² for 1.6 s.
    let cfg = MpcConfig::default();
    let mut nmpc = Nmpc::new(&cfg, cfg.model.clone()).unwrap();
    let reference = mpc::bang_bang_line([0.0; 3], [1.0, 0.6, 0.2], 18.0, 1.6, 0.0);
    let run =
        mpc::fly_model_plant(&mut nmpc, &MpcState::hover_at([0.0; 3]), &reference, 0.0, 4.0, CONTROL_DT_S, PLANT_DT_S);
    eprintln!("fast line: RMSE {:.4} m, max {:.4} m, failures {}", run.pos_rmse_m, run.pos_max_err_m, run.failures);
    assert_eq!(run.failures, 0);
    assert!(run.pos_rmse_m < 0.15, "RMSE {} m", run.pos_rmse_m);
    let peak = run.states.iter().map(|x| (x[7] * x[7] + x[8] * x[8] + x[9] * x[9]).sqrt()).fold(0.0, f64::max);
    assert!(peak > 27.0, "peak speed {peak} m/s: the reference was not flown");
}

#[test]
fn controller_can_move_between_threads() {
    fn assert_send<T: Send>(_: &T) {}
    let cfg = MpcConfig::default();
    let nmpc = Nmpc::new(&cfg, cfg.model.clone()).unwrap();
    assert_send(&nmpc);
    let handle = std::thread::spawn(move || {
        let mut nmpc = nmpc;
        nmpc.control(&MpcState::hover_at([0.0; 3]), &|_t| RefPoint::hover([0.0; 3], 0.0), 0.0).ok
    });
    assert!(handle.join().unwrap());
}

#[test]
fn riccati_and_clarabel_fly_the_same_line() {
    // Both QP solvers solve the same QP to the same tolerance: the closed loops must agree.
    let reference = mpc::bang_bang_line([0.0; 3], [1.0, 0.6, 0.2], 18.0, 1.6, 0.0);
    let mut runs = Vec::new();
    for solver in [mpc::QpSolver::Riccati, mpc::QpSolver::Clarabel] {
        let cfg = MpcConfig { qp_solver: solver, ..MpcConfig::default() };
        let mut nmpc = Nmpc::new(&cfg, cfg.model.clone()).unwrap();
        let run = mpc::fly_model_plant(
            &mut nmpc,
            &MpcState::hover_at([0.0; 3]),
            &reference,
            0.0,
            2.0,
            CONTROL_DT_S,
            PLANT_DT_S,
        );
        let mut t = run.solve_cpu_times_s.clone();
        t.sort_by(|a, b| a.total_cmp(b));
        let mut it = run.qp_iterations.clone();
        it.sort();
        eprintln!(
            "{solver:?}: RMSE {:.4} m, median on-CPU step {:.3} ms, median QP iterations {}",
            run.pos_rmse_m,
            1e3 * t[t.len() / 2],
            it[it.len() / 2]
        );
        assert_eq!(run.failures, 0, "{solver:?}");
        runs.push(run);
    }
    let worst = runs[0]
        .states
        .iter()
        .zip(&runs[1].states)
        .map(|(a, b)| (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt())
        .fold(0.0, f64::max);
    assert!(worst < 0.01, "the two solvers' flights differ by up to {worst} m");
}
