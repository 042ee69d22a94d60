//! Prints the 5 % settling time of body-rate steps from hover (the figures in docs/SIM.md).
use sim::{Ctbr, Quadrotor, RateControllerConfig, State, VehicleParams};

fn settle(p: VehicleParams, nominal: VehicleParams, c: RateControllerConfig, axis: usize, step: f64) -> (f64, f64) {
    let mut q = Quadrotor::new(nominal, c, State::hover_at([0.0; 3], &p));
    q.reset(State::hover_at([0.0; 3], &p), p);
    let mut r = [0.0; 3];
    r[axis] = step;
    let cmd = Ctbr { thrust_mps2: p.gravity_mps2, rates_body_rad_s: r };
    let (mut last, mut peak) = (0.0, 0.0f64);
    for n in 1..=1000 {
        q.step_ctbr(&cmd, 0.001).unwrap();
        let w = q.state.omega_body[axis];
        peak = peak.max(w / step);
        if (w - step).abs() > 0.05 * step.abs() {
            last = n as f64 * 0.001;
        }
    }
    (last, (peak - 1.0) * 100.0)
}

fn main() {
    let a = VehicleParams::a300();
    let l = VehicleParams::lol();
    let c = RateControllerConfig::default();
    let heavy = VehicleParams { mass_kg: a.mass_kg * 1.3, inertia_kg_m2: a.inertia_kg_m2.map(|j| j * 1.3), ..a };
    let light = VehicleParams { mass_kg: a.mass_kg * 0.7, inertia_kg_m2: a.inertia_kg_m2.map(|j| j * 0.7), ..a };
    let cases = [
        ("a300 roll 2 rad/s", a, a, c, 0, 2.0),
        ("a300 pitch -2 rad/s", a, a, c, 1, -2.0),
        ("a300 roll 6 rad/s", a, a, c, 0, 6.0),
        ("a300 yaw 2 rad/s", a, a, c, 2, 2.0),
        ("lol roll 2 rad/s", l, l, c, 0, 2.0),
        ("a300 roll 2, no lead", a, a, RateControllerConfig { motor_lag_target_s: 0.0, ..c }, 0, 2.0),
        ("a300 +30 % m, J, nominal ctrl", heavy, a, c, 0, 2.0),
        ("a300 -30 % m, J, nominal ctrl", light, a, c, 0, 2.0),
    ];
    for (name, p, nom, c, axis, step) in cases {
        let (t, o) = settle(p, nom, c, axis, step);
        println!("{name:34} settle(5%) {:6.1} ms  overshoot {:5.1} %", t * 1e3, o);
    }
}
