//! `aerodash bench mpc`: NMPC control-step time in closed loop.
//!
//! The `[mpc]` config (horizon and step as configured; defaults N = 20, dt = 0.05 s) tracks a fast
//! straight-line bang-bang reference (18 m/s² for 1.6 s then −18 m/s² for 1.6 s along
//! (1, 0.6, 0.2), 28.8 m/s peak like the paper's PMM+NMPC line, then 0.8 s of hover) with the
//! controller's own model as the plant (RK4 at 1 ms, control at 100 Hz). Every control step of every
//! repetition is timed (wall clock, including the warm-start shift, linearisation and the QP); the
//! figures are the median and 99th percentile over all steps of all repetitions.
//!
//! The same flight is also flown with the other QP solver (`mpc.qp_solver`: riccati ↔ clarabel),
//! interleaved repetition by repetition so that both see the same machine load; the `mpc_cmp_*`
//! keys give its figures and the ratio of the medians.
use super::{median, Figure};
use anyhow::{Context, Result};
use mpc::{bang_bang_line, fly_model_plant, MpcConfig, MpcState, Nmpc, QpSolver};
use setup::Config;

/// Figures of one solver over all repetitions.
#[derive(Default)]
struct Acc {
    times: Vec<f64>,
    cpu_times: Vec<f64>,
    qp_times: Vec<f64>,
    lin_times: Vec<f64>,
    qp_iters: Vec<f64>,
    rmses: Vec<f64>,
    failures: usize,
    cpu_ns: u64,
    cpu_steps: usize,
}

fn fly_once(cfg: &MpcConfig, duration_s: f64, acc: &mut Acc) -> Result<()> {
    let reference = bang_bang_line([0.0; 3], [1.0, 0.6, 0.2], 18.0, 1.6, 0.0);
    let mut nmpc = Nmpc::new(cfg, cfg.model.clone()).context("cannot build the NMPC from [mpc]")?;
    let cpu0 = thread_cpu_ns();
    let run = fly_model_plant(&mut nmpc, &MpcState::hover_at([0.0; 3]), &reference, 0.0, duration_s, 0.01, 0.001);
    if let (Some(a), Some(b)) = (cpu0, thread_cpu_ns()) {
        acc.cpu_ns += b.saturating_sub(a);
        acc.cpu_steps += run.solve_times_s.len();
    }
    // The first step is a cold start with `sqp_iters_first` iterations: not a control-step figure.
    acc.times.extend_from_slice(&run.solve_times_s[1..]);
    acc.cpu_times.extend(run.solve_cpu_times_s[1..].iter().filter(|t| t.is_finite()));
    acc.qp_times.extend_from_slice(&run.qp_times_s[1..]);
    acc.lin_times.extend_from_slice(&run.linearise_times_s[1..]);
    acc.qp_iters.extend(run.qp_iterations[1..].iter().map(|&i| i as f64));
    acc.rmses.push(run.pos_rmse_m);
    acc.failures += run.failures;
    Ok(())
}

pub fn run(cfg: &Config, quick: bool) -> Result<Vec<Figure>> {
    let reps = if quick { 1 } else { 5 };
    let duration_s = if quick { 1.0 } else { 4.0 };
    let main_cfg = cfg.mpc.clone();
    let other = match main_cfg.qp_solver {
        QpSolver::Riccati => QpSolver::Clarabel,
        QpSolver::Clarabel => QpSolver::Riccati,
    };
    let other_cfg = MpcConfig { qp_solver: other, ..main_cfg.clone() };
    let (mut main, mut cmp) = (Acc::default(), Acc::default());
    for rep in 0..reps {
        // Alternate which solver goes first, so neither always runs with warm caches.
        if rep % 2 == 0 {
            fly_once(&main_cfg, duration_s, &mut main)?;
            fly_once(&other_cfg, duration_s, &mut cmp)?;
        } else {
            fly_once(&other_cfg, duration_s, &mut cmp)?;
            fly_once(&main_cfg, duration_s, &mut main)?;
        }
    }
    let n = main.times.len();
    let name = |s: QpSolver| match s {
        QpSolver::Riccati => "riccati",
        QpSolver::Clarabel => "clarabel",
    };
    let med = median(&mut main.times);
    let p99 = main.times[((0.99 * n as f64).ceil() as usize).clamp(1, n) - 1];
    let qp_med = median(&mut main.qp_times);
    let lin_med = median(&mut main.lin_times);
    let iters_med = median(&mut main.qp_iters);
    let rmse = median(&mut main.rmses);
    let cpu_ms_mean = if main.cpu_steps > 0 { main.cpu_ns as f64 * 1e-6 / main.cpu_steps as f64 } else { f64::NAN };
    let cpu_med = median(&mut main.cpu_times);
    let cmp_cpu_med = median(&mut cmp.cpu_times);
    let cmp_med = median(&mut cmp.times);
    let cmp_qp_med = median(&mut cmp.qp_times);
    let cmp_iters_med = median(&mut cmp.qp_iters);
    let cmp_rmse = median(&mut cmp.rmses);
    let load = std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|v| v.parse::<f64>().ok()))
        .unwrap_or(f64::NAN);
    let what = format!(
        "N={} dt={} s, qp_solver={}, {} steps, fast line ref (28.8 m/s peak), model plant",
        main_cfg.horizon_steps,
        main_cfg.step_s,
        name(main_cfg.qp_solver),
        n
    );
    let o = name(other);
    Ok(vec![
        Figure::new("mpc_solve_ms_median", med * 1e3, "ms", format!("median control-step time, {what}")),
        Figure::new("mpc_solve_ms_p99", p99 * 1e3, "ms", format!("p99 control-step time, {what}")),
        Figure::new(
            "mpc_solve_cpu_ms_median",
            cpu_med * 1e3,
            "ms",
            "median on-CPU time per control step (thread CPU clock: excludes waiting for a core on a loaded machine)",
        ),
        Figure::new("mpc_qp_ms_median", qp_med * 1e3, "ms", "median wall time inside the QP solver per control step"),
        Figure::new(
            "mpc_linearise_ms_median",
            lin_med * 1e3,
            "ms",
            "median wall time of the Jacobian pass and cost blocks per control step",
        ),
        Figure::new("mpc_qp_iterations_median", iters_med, "count", "median interior-point iterations per QP"),
        Figure::new(
            "mpc_step_cpu_ms_mean",
            cpu_ms_mean,
            "ms",
            "mean on-CPU time per control step incl. the 1 ms plant (thread schedstat; immune to other load)",
        ),
        Figure::new("mpc_track_rmse_m", rmse, "m", "position RMSE of the closed loop (median over repetitions)"),
        Figure::new("mpc_failures", main.failures as f64, "count", "control steps that fell back, all repetitions"),
        Figure::new(
            "mpc_cmp_solve_ms_median",
            cmp_med * 1e3,
            "ms",
            format!("median control-step time with qp_solver={o} (interleaved)"),
        ),
        Figure::new(
            "mpc_cmp_solve_cpu_ms_median",
            cmp_cpu_med * 1e3,
            "ms",
            format!("median on-CPU step time with qp_solver={o}"),
        ),
        Figure::new("mpc_cmp_qp_ms_median", cmp_qp_med * 1e3, "ms", format!("median QP time with qp_solver={o}")),
        Figure::new(
            "mpc_cmp_qp_iterations_median",
            cmp_iters_med,
            "count",
            format!("median QP iterations with qp_solver={o}"),
        ),
        Figure::new("mpc_cmp_track_rmse_m", cmp_rmse, "m", format!("closed-loop RMSE with qp_solver={o}")),
        Figure::new("mpc_cmp_failures", cmp.failures as f64, "count", format!("fallbacks with qp_solver={o}")),
        Figure::new(
            "mpc_cmp_speedup",
            cmp_med / med,
            "x",
            format!("median wall step time with {o} / with {}", name(main_cfg.qp_solver)),
        ),
        Figure::new(
            "mpc_cmp_speedup_cpu",
            cmp_cpu_med / cpu_med,
            "x",
            format!("median on-CPU step time with {o} / with {}", name(main_cfg.qp_solver)),
        ),
        Figure::new("mpc_host_loadavg_1min", load, "", "1-minute load average when the section ended"),
    ])
}

/// On-CPU time of the calling thread (ns) from `/proc/thread-self/schedstat`, where available.
fn thread_cpu_ns() -> Option<u64> {
    std::fs::read_to_string("/proc/thread-self/schedstat").ok()?.split_whitespace().next()?.parse().ok()
}
