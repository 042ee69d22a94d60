//! `aerodash bench mpc`: NMPC control-step time in closed loop.
//!
//! The `[mpc]` config (horizon and step as configured; defaults N = 20, dt = 0.05 s) tracks a fast
//! straight-line bang-bang reference (18 m/s² for 1.6 s then −18 m/s² for 1.6 s along
//! (1, 0.6, 0.2), 28.8 m/s peak like the paper's PMM+NMPC line, then 0.8 s of hover) with the
//! controller's own model as the plant (RK4 at 1 ms, control at 100 Hz). Every control step of every
//! repetition is timed (wall clock, including the warm-start shift, linearisation and the QP); the
//! figures are the median and 99th percentile over all steps of all repetitions.
use super::{median, Figure};
use crate::config::Config;
use anyhow::{Context, Result};
use mpc::{bang_bang_line, fly_model_plant, MpcState, Nmpc};

pub fn run(cfg: &Config, quick: bool) -> Result<Vec<Figure>> {
    let reps = if quick { 1 } else { 5 };
    let duration_s = if quick { 1.0 } else { 4.0 };
    let reference = bang_bang_line([0.0; 3], [1.0, 0.6, 0.2], 18.0, 1.6, 0.0);
    let mut times = Vec::new();
    let mut qp_times = Vec::new();
    let mut rmses = Vec::new();
    let mut failures = 0usize;
    let mut cpu_ns = 0u64;
    let mut cpu_steps = 0usize;
    for _ in 0..reps {
        let mut nmpc = Nmpc::new(&cfg.mpc, cfg.mpc.model.clone()).context("cannot build the NMPC from [mpc]")?;
        let cpu0 = thread_cpu_ns();
        let run = fly_model_plant(&mut nmpc, &MpcState::hover_at([0.0; 3]), &reference, 0.0, duration_s, 0.01, 0.001);
        if let (Some(a), Some(b)) = (cpu0, thread_cpu_ns()) {
            cpu_ns += b.saturating_sub(a);
            cpu_steps += run.solve_times_s.len();
        }
        // The first step is a cold start with `sqp_iters_first` iterations: not a control-step figure.
        times.extend_from_slice(&run.solve_times_s[1..]);
        qp_times.extend_from_slice(&run.qp_times_s[1..]);
        rmses.push(run.pos_rmse_m);
        failures += run.failures;
    }
    let n = times.len();
    let med = median(&mut times);
    let p99 = times[((0.99 * n as f64).ceil() as usize).clamp(1, n) - 1];
    let qp_med = median(&mut qp_times);
    let rmse = median(&mut rmses);
    let cpu_ms_mean = if cpu_steps > 0 { cpu_ns as f64 * 1e-6 / cpu_steps as f64 } else { f64::NAN };
    let load = std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|v| v.parse::<f64>().ok()))
        .unwrap_or(f64::NAN);
    let what = format!(
        "N={} dt={} s, {} steps, fast line ref (28.8 m/s peak), model plant",
        cfg.mpc.horizon_steps, cfg.mpc.step_s, n
    );
    Ok(vec![
        Figure::new("mpc_solve_ms_median", med * 1e3, "ms", format!("median control-step time, {what}")),
        Figure::new("mpc_solve_ms_p99", p99 * 1e3, "ms", format!("p99 control-step time, {what}")),
        Figure::new("mpc_qp_ms_median", qp_med * 1e3, "ms", "median wall time inside clarabel (update + solve) per control step"),
        Figure::new(
            "mpc_step_cpu_ms_mean",
            cpu_ms_mean,
            "ms",
            "mean on-CPU time per control step incl. the 1 ms plant (thread schedstat; immune to other load)",
        ),
        Figure::new("mpc_track_rmse_m", rmse, "m", "position RMSE of the closed loop (median over repetitions)"),
        Figure::new("mpc_failures", failures as f64, "count", "control steps that fell back, all repetitions"),
        Figure::new("mpc_host_loadavg_1min", load, "", "1-minute load average when the section ended"),
    ])
}

/// On-CPU time of the calling thread (ns) from `/proc/thread-self/schedstat`, where available.
fn thread_cpu_ns() -> Option<u64> {
    std::fs::read_to_string("/proc/thread-self/schedstat").ok()?.split_whitespace().next()?.parse().ok()
}
