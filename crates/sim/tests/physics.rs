//! Physics, controller and batching tests of the simulator.

use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;
use sim::{Batch, Ctbr, Quadrotor, Randomization, RateControllerConfig, SimConfig, SimError, State, VehicleParams};

const DT: f64 = 0.001;

fn quad(p: VehicleParams, s: State) -> Quadrotor {
    Quadrotor::new(p, RateControllerConfig::default(), s)
}

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

#[test]
fn hover_holds_position_with_and_without_drag() {
    for drag in [[0.0; 3], [0.26, 0.28, 0.42]] {
        let p = VehicleParams { drag_coeff_body_n_per_mps: drag, ..VehicleParams::a300() };
        let start = [1.0, -2.0, 3.0];
        // Open loop at the hover motor speed.
        let mut q = quad(p, State::hover_at(start, &p));
        let w = p.hover_motor_speed_rad_s();
        for _ in 0..2000 {
            q.step_motor_cmd([w; 4], DT).unwrap();
        }
        let d: f64 = (0..3).map(|i| (q.state.pos_world[i] - start[i]).abs()).sum();
        assert!(d < 1e-9, "open-loop hover drifted {d} m (drag {drag:?})");
        assert!(norm(q.last_accel_world()) < 1e-9);
        // Through the rate controller.
        let mut q = quad(p, State::hover_at(start, &p));
        q.step_ctbr_n(&Ctbr::hover(&p), 2000, DT).unwrap();
        let d: f64 = (0..3).map(|i| (q.state.pos_world[i] - start[i]).abs()).sum();
        assert!(d < 1e-9, "CTBR hover drifted {d} m (drag {drag:?})");
    }
}

#[test]
fn drag_decelerates_along_body_axes() {
    let p = VehicleParams::a300();
    let mut s = State::hover_at([0.0; 3], &p);
    s.vel_world = [5.0, 0.0, 0.0];
    let mut q = quad(p, s);
    let w = p.hover_motor_speed_rad_s();
    q.step_motor_cmd([w; 4], DT).unwrap();
    let a = q.last_accel_world();
    let expect = -p.drag_coeff_body_n_per_mps[0] * 5.0 / p.mass_kg;
    assert!((a[0] - expect).abs() < 2e-4 * expect.abs(), "{a:?} vs {expect}");
}

#[test]
fn free_fall_accelerates_at_g() {
    let p = VehicleParams { motor_speed_min_rad_s: 0.0, drag_coeff_body_n_per_mps: [0.0; 3], ..VehicleParams::a300() };
    let s = State { pos_world: [0.0, 0.0, 100.0], ..State::default() };
    let mut q = quad(p, s);
    let n = 1500;
    for _ in 0..n {
        q.step_motor_cmd([0.0; 4], DT).unwrap();
        assert!((q.last_accel_world()[2] + p.gravity_mps2).abs() < 1e-9);
    }
    let t = n as f64 * DT;
    assert!((q.state.vel_world[2] + p.gravity_mps2 * t).abs() < 1e-9, "{:?}", q.state.vel_world);
    assert!((q.state.pos_world[2] - (100.0 - 0.5 * p.gravity_mps2 * t * t)).abs() < 1e-9);
    assert_eq!(q.state.pos_world[0], 0.0);
}

#[test]
fn motor_step_matches_exponential() {
    let p = VehicleParams::a300();
    let w0 = p.hover_motor_speed_rad_s();
    let mut q = quad(p, State::hover_at([0.0; 3], &p));
    let cmd = [1500.0, 600.0, 2000.0, 3000.0]; // the last one is clamped to Ω_max
    let k = p.motor_time_constant_s;
    for n in 1..=200 {
        q.step_motor_cmd(cmd, DT).unwrap();
        let t = n as f64 * DT;
        for i in 0..4 {
            let c = cmd[i].min(p.motor_speed_max_rad_s);
            let exact = c + (w0 - c) * (-t / k).exp();
            let got = q.state.motor_speed_rad_s[i];
            assert!((got - exact).abs() < 1e-9 * exact, "motor {i} t {t}: {got} vs {exact}");
        }
    }
}

fn angular_momentum_world(q: &Quadrotor) -> [f64; 3] {
    let r = q.state.rotation_matrix();
    let j = q.params.inertia_kg_m2;
    let w = q.state.omega_body;
    let hb = [j[0] * w[0], j[1] * w[1], j[2] * w[2]];
    [0, 1, 2].map(|i| r[i][0] * hb[0] + r[i][1] * hb[1] + r[i][2] * hb[2])
}

#[test]
fn torque_free_spin_keeps_angular_momentum_and_unit_quaternion() {
    let p = VehicleParams {
        motor_speed_min_rad_s: 0.0,
        inertia_kg_m2: [0.007, 0.009, 0.0136],
        gravity_mps2: 0.0,
        ..VehicleParams::a300()
    };
    let s = State { omega_body: [3.0, -5.0, 8.0], ..State::default() };
    let mut q = quad(p, s);
    let l0 = angular_momentum_world(&q);
    let mut max_norm_err: f64 = 0.0;
    for _ in 0..10_000 {
        q.step_motor_cmd([0.0; 4], DT).unwrap();
        let qq = q.state.quat_body_to_world;
        let n = (qq.iter().map(|x| x * x).sum::<f64>()).sqrt();
        max_norm_err = max_norm_err.max((n - 1.0).abs());
    }
    let l1 = angular_momentum_world(&q);
    let err = norm([l1[0] - l0[0], l1[1] - l0[1], l1[2] - l0[2]]) / norm(l0);
    assert!(err < 1e-8, "angular momentum drift {err}");
    assert!(max_norm_err < 1e-14, "quaternion norm error {max_norm_err}");
    // The body rates themselves changed (the spin is not about a principal axis), so the check is
    // not trivially satisfied.
    assert!((q.state.omega_body[0] - 3.0).abs() > 0.1);
}

/// Time after which `|ω_axis − target|` stays within 5 % of the step.
fn settle_time(
    p: VehicleParams,
    ctrl: RateControllerConfig,
    nominal: VehicleParams,
    axis: usize,
    step: f64,
) -> (f64, f64) {
    let mut q = Quadrotor::new(nominal, ctrl, State::hover_at([0.0; 3], &p));
    q.reset(State::hover_at([0.0; 3], &p), p);
    let mut rates = [0.0; 3];
    rates[axis] = step;
    let cmd = Ctbr { thrust_mps2: p.gravity_mps2, rates_body_rad_s: rates };
    let mut last_out = 0.0;
    let mut max_cross: f64 = 0.0;
    for n in 1..=400 {
        q.step_ctbr(&cmd, DT).unwrap();
        let w = q.state.omega_body;
        if (w[axis] - step).abs() > 0.05 * step.abs() {
            last_out = n as f64 * DT;
        }
        for i in 0..3 {
            if i != axis {
                max_cross = max_cross.max(w[i].abs());
            }
        }
    }
    (last_out, max_cross)
}

#[test]
fn rate_step_settles_within_100_ms() {
    let p = VehicleParams::a300();
    let c = RateControllerConfig::default();
    for (axis, step) in [(0, 2.0), (1, -2.0), (0, 6.0)] {
        let (t, cross) = settle_time(p, c, p, axis, step);
        assert!(t < 0.1, "a300 axis {axis} step {step}: settles at {t} s");
        assert!(cross < 0.05 * step.abs(), "cross-axis rate {cross}");
    }
    // lol too.
    let l = VehicleParams::lol();
    let (t, _) = settle_time(l, c, l, 0, 2.0);
    assert!(t < 0.1, "lol settles at {t} s");
    // Without the motor-lag lead the same gains are much slower (the lead matters).
    let no_lead = RateControllerConfig { motor_lag_target_s: 0.0, ..c };
    let (t, _) = settle_time(p, no_lead, p, 0, 2.0);
    assert!(t > 0.1, "without lead: {t}");
}

#[test]
fn rate_step_with_randomised_vehicle_still_settles() {
    // The controller keeps the nominal model; the vehicle is the heaviest/most inert corner.
    let p = VehicleParams::a300();
    let heavy = VehicleParams { mass_kg: p.mass_kg * 1.3, inertia_kg_m2: p.inertia_kg_m2.map(|j| j * 1.3), ..p };
    let (t, _) = settle_time(heavy, RateControllerConfig::default(), p, 0, 2.0);
    assert!(t < 0.2, "{t}");
}

fn random_batch(n: usize, seed: u64) -> (Batch, Vec<Ctbr>) {
    let cfg = SimConfig::default();
    let nom = cfg.resolve_vehicle().unwrap();
    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    let r = Randomization { drag_rel: 0.2, motor_time_constant_rel: 0.2, ..Randomization::default() };
    let mut vehicles = Vec::new();
    let mut cmds = Vec::new();
    for i in 0..n {
        let p = r.sample(&nom, &mut rng);
        let mut q = Quadrotor::new(nom, cfg.rate_controller, State::hover_at([0.0; 3], &nom));
        let s = State::hover_at_yaw([i as f64, 0.0, 1.0], 0.1 * i as f64, &p);
        q.reset(s, p);
        vehicles.push(q);
        let k = i as f64;
        cmds.push(Ctbr {
            thrust_mps2: 8.0 + (k * 0.37).sin() * 4.0,
            rates_body_rad_s: [(k * 0.1).sin(), (k * 0.2).cos(), 0.5 * (k * 0.3).sin()],
        });
    }
    (Batch::new(vehicles), cmds)
}

#[test]
fn batch_equals_serial_and_ignores_thread_count() {
    let (b0, cmds) = random_batch(61, 3);
    let mut serial = b0.clone();
    for (q, c) in serial.vehicles.iter_mut().zip(&cmds) {
        for _ in 0..5 {
            q.step_ctbr_n(c, 10, DT).unwrap();
        }
    }
    for threads in [1, 2, 3] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        let mut b = b0.clone();
        let mut status = vec![Ok(()); b.len()];
        pool.install(|| {
            for _ in 0..5 {
                b.step_ctbr(&cmds, 10, DT, &mut status).unwrap();
            }
        });
        assert!(status.iter().all(|s| s.is_ok()));
        // Bit for bit (PartialEq on f64 would accept −0 == +0; compare the bits).
        for (a, s) in b.vehicles.iter().zip(&serial.vehicles) {
            let bits = |q: &Quadrotor| serde_json::to_string(q).unwrap();
            assert_eq!(bits(a), bits(s), "threads {threads}");
        }
        assert_ne!(b.vehicles[0].state, b0.vehicles[0].state);
    }
}

#[test]
fn batch_reports_sizes_and_errors_per_vehicle() {
    let (mut b, mut cmds) = random_batch(4, 1);
    let mut status = vec![Ok(()); 3];
    assert_eq!(
        b.step_ctbr(&cmds, 1, DT, &mut status),
        Err(SimError::BatchSize { field: "status", expected: 4, got: 3 })
    );
    let mut status = vec![Ok(()); 4];
    cmds[2].rates_body_rad_s[1] = f64::NAN;
    let before = b.vehicles[2];
    b.step_ctbr(&cmds, 3, DT, &mut status).unwrap();
    assert!(status[0].is_ok() && status[3].is_ok());
    assert_eq!(status[2], Err(SimError::NonFinite { field: "ctbr.rates_body_rad_s" }));
    assert_eq!(b.vehicles[2], before);
}

#[test]
fn serde_round_trip_continues_bit_for_bit() {
    let (mut b, cmds) = random_batch(3, 9);
    let mut status = vec![Ok(()); 3];
    b.step_ctbr(&cmds, 37, DT, &mut status).unwrap();
    let text = serde_json::to_string(&b).unwrap();
    let mut restored: Batch = serde_json::from_str(&text).unwrap();
    b.step_ctbr(&cmds, 50, DT, &mut status).unwrap();
    restored.step_ctbr(&cmds, 50, DT, &mut status).unwrap();
    assert_eq!(serde_json::to_string(&b).unwrap(), serde_json::to_string(&restored).unwrap());
}

#[test]
fn reset_clears_controller_memory() {
    let p = VehicleParams::a300();
    let c = RateControllerConfig { ki_per_s2: [50.0; 3], ..RateControllerConfig::default() };
    let mut q = Quadrotor::new(p, c, State::hover_at([0.0; 3], &p));
    q.step_ctbr_n(&Ctbr { thrust_mps2: 9.0, rates_body_rad_s: [1.0, 0.0, 0.0] }, 20, DT).unwrap();
    assert!(q.controller.state.integral_rad[0] > 0.0 && q.controller.state.has_prev);
    let p2 = VehicleParams { mass_kg: 1.4, ..p };
    q.reset(State::hover_at([0.0; 3], &p2), p2);
    assert_eq!(q.controller.state, Default::default());
    assert_eq!(q.params.mass_kg, 1.4);
    assert_eq!(q.controller.model.mass_kg, p.mass_kg, "nominal model kept");
    let mut q2 = Quadrotor::new(p, RateControllerConfig { use_true_params: true, ..c }, State::hover_at([0.0; 3], &p));
    q2.reset(State::hover_at([0.0; 3], &p2), p2);
    assert_eq!(q2.controller.model.mass_kg, 1.4);
}

#[test]
fn vehicle_files_equal_presets() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/vehicles");
    for (name, preset) in [
        ("a300", VehicleParams::a300()),
        ("a300-km-as-kappa", VehicleParams::a300_km_as_kappa()),
        ("lol", VehicleParams::lol()),
    ] {
        let file = VehicleParams::from_toml_file(&dir.join(format!("{name}.toml"))).unwrap();
        assert_eq!(file, preset, "{name}");
        for (a, b) in file.inertia_kg_m2.iter().zip(&preset.inertia_kg_m2) {
            assert_eq!(a.to_bits(), b.to_bits());
        }
        let by_path = VehicleParams::from_name_or_path(dir.join(format!("{name}.toml")).to_str().unwrap()).unwrap();
        assert_eq!(by_path, preset);
    }
}

#[test]
fn malformed_vehicle_file_names_field() {
    let dir = std::env::temp_dir().join(format!("sim_vehicle_test_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("bad.toml");
    let text = VehicleParams::a300().to_toml_string().replace("mass_kg = 1.21", "mass_kg = 0.0");
    std::fs::write(&path, text).unwrap();
    let e = VehicleParams::from_toml_file(&path).unwrap_err();
    assert!(matches!(&e, SimError::InvalidParam { field, .. } if field == "mass_kg"), "{e}");
    std::fs::write(&path, "mass_kg = \"heavy\"\n").unwrap();
    let e = VehicleParams::from_toml_file(&path).unwrap_err();
    assert!(matches!(&e, SimError::VehicleFile { .. }) && e.to_string().contains("mass_kg"), "{e}");
    let e = VehicleParams::from_toml_file(&dir.join("missing.toml")).unwrap_err();
    assert!(matches!(e, SimError::Io { .. }));
    std::fs::remove_dir_all(&dir).ok();
}
