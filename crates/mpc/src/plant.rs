//! Closed-loop runs with the controller's own model as the plant (no simulator needed): used by
//! the tests and by `aerodash bench mpc`. The plant integrates the model with RK4 at `plant_dt_s`,
//! holding each command for one control period `control_dt_s`.

use crate::model::{MpcState, NX};
use crate::nmpc::Nmpc;
use crate::reference::RefPoint;

/// Record of one closed-loop run.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelPlantRun {
    /// Times of the recorded states (s), one per control period, after the command was applied.
    pub times_s: Vec<f64>,
    /// Plant states at `times_s` (packed `[p, q, v, ω]`).
    pub states: Vec<[f64; NX]>,
    /// Wall time of each control step (s).
    pub solve_times_s: Vec<f64>,
    /// On-CPU time of each control step (s; NaN without a thread CPU clock).
    pub solve_cpu_times_s: Vec<f64>,
    /// Wall time inside the QP solver in each control step (s).
    pub qp_times_s: Vec<f64>,
    /// Wall time of the linearisation and cost blocks in each control step (s).
    pub linearise_times_s: Vec<f64>,
    /// Interior-point iterations of the last QP of each control step (count).
    pub qp_iterations: Vec<u32>,
    /// Control steps that fell back (count).
    pub failures: usize,
    /// Root-mean-square position error against the reference over `times_s` (m).
    pub pos_rmse_m: f64,
    /// Largest position error against the reference over `times_s` (m).
    pub pos_max_err_m: f64,
}

/// Flies `duration_s` from `x0` starting at absolute time `t0_s`.
pub fn fly_model_plant(
    nmpc: &mut Nmpc,
    x0: &MpcState,
    reference: &dyn Fn(f64) -> RefPoint,
    t0_s: f64,
    duration_s: f64,
    control_dt_s: f64,
    plant_dt_s: f64,
) -> ModelPlantRun {
    let model = nmpc.model().clone();
    let steps = (duration_s / control_dt_s).round().max(0.0) as usize;
    let sub = ((control_dt_s / plant_dt_s).round() as usize).max(1);
    let h = control_dt_s / sub as f64;
    let mut x = x0.to_array();
    let mut run = ModelPlantRun {
        times_s: Vec::with_capacity(steps),
        states: Vec::with_capacity(steps),
        solve_times_s: Vec::with_capacity(steps),
        qp_times_s: Vec::with_capacity(steps),
        solve_cpu_times_s: Vec::with_capacity(steps),
        linearise_times_s: Vec::with_capacity(steps),
        qp_iterations: Vec::with_capacity(steps),
        failures: 0,
        pos_rmse_m: 0.0,
        pos_max_err_m: 0.0,
    };
    let mut se = 0.0;
    for s in 0..steps {
        let t = t0_s + s as f64 * control_dt_s;
        let out = nmpc.control(&MpcState::from_array(&x), reference, t);
        if !out.ok {
            run.failures += 1;
        }
        run.solve_times_s.push(out.solve_time_s);
        run.qp_times_s.push(out.qp_solve_time_s);
        run.solve_cpu_times_s.push(out.solve_cpu_time_s);
        run.linearise_times_s.push(out.linearise_time_s);
        run.qp_iterations.push(out.qp_iterations);
        let u = [out.thrust_mps2, out.rates_body_rad_s[0], out.rates_body_rad_s[1], out.rates_body_rad_s[2]];
        for _ in 0..sub {
            x = model.rk4_step(&x, &u, h);
        }
        let tn = t + control_dt_s;
        let r = reference(tn);
        let e2: f64 = (0..3).map(|i| (x[i] - r.pos_world[i]).powi(2)).sum();
        se += e2;
        run.pos_max_err_m = run.pos_max_err_m.max(e2.sqrt());
        run.times_s.push(tn);
        run.states.push(x);
    }
    run.pos_rmse_m = if steps > 0 { (se / steps as f64).sqrt() } else { 0.0 };
    run
}

/// A straight-line bang-bang reference (a PMM-like profile): from rest at `start_world`, accelerate
/// at `acc_mps2` along the unit direction of `dir_world` for `t_acc_s`, decelerate at the same rate
/// for `t_acc_s`, then hover; heading `yaw_rad` throughout. Starts at time 0; before it, rest at start.
pub fn bang_bang_line(
    start_world: [f64; 3],
    dir_world: [f64; 3],
    acc_mps2: f64,
    t_acc_s: f64,
    yaw_rad: f64,
) -> impl Fn(f64) -> RefPoint {
    let n = (dir_world[0].powi(2) + dir_world[1].powi(2) + dir_world[2].powi(2)).sqrt();
    let d = if n > 0.0 { [dir_world[0] / n, dir_world[1] / n, dir_world[2] / n] } else { [1.0, 0.0, 0.0] };
    move |t: f64| {
        let a = acc_mps2;
        let ta = t_acc_s;
        let (s, v, acc) = if t < 0.0 {
            (0.0, 0.0, 0.0)
        } else if t < ta {
            (0.5 * a * t * t, a * t, a)
        } else if t < 2.0 * ta {
            let u = t - ta;
            (0.5 * a * ta * ta + a * ta * u - 0.5 * a * u * u, a * ta - a * u, -a)
        } else {
            (a * ta * ta, 0.0, 0.0)
        };
        RefPoint {
            pos_world: core::array::from_fn(|i| start_world[i] + s * d[i]),
            vel_world: core::array::from_fn(|i| v * d[i]),
            acc_world: core::array::from_fn(|i| acc * d[i]),
            yaw_rad,
        }
    }
}
