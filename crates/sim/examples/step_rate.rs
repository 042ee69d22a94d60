//! Throughput on one thread of `Quadrotor::step_ctbr_n` (one vehicle at a time) and of
//! `Batch::step_ctbr` (vehicles stepped `sim::batch::LANES` at a time), a quick check while
//! tuning the inner step; `aerodash bench sim` is the reported figure.
use sim::{Batch, Ctbr, Quadrotor, RateControllerConfig, State, VehicleParams};
use std::time::Instant;

fn main() {
    let p = VehicleParams::a300();
    let mut qs: Vec<Quadrotor> =
        (0..500).map(|_| Quadrotor::new(p, RateControllerConfig::default(), State::hover_at([0.0; 3], &p))).collect();
    let cmds: Vec<Ctbr> = (0..500)
        .map(|i| Ctbr { thrust_mps2: 9.8 + 0.1 * (i as f64).sin(), rates_body_rad_s: [0.1, -0.1, 0.05] })
        .collect();
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let mut batch = Batch::new(qs.clone());
    let mut status = vec![Ok(()); qs.len()];
    let (mut best_b, mut best_b_cpu) = (f64::MAX, f64::MAX);
    pool.install(|| {
        for _ in 0..5 {
            let c0 = cpu_ns();
            let t0 = Instant::now();
            for _ in 0..40 {
                batch.step_ctbr(&cmds, 10, 0.001, &mut status).unwrap();
            }
            let dt = t0.elapsed().as_secs_f64() / (500.0 * 10.0 * 40.0);
            best_b = best_b.min(dt);
            best_b_cpu = best_b_cpu.min((cpu_ns() - c0) / (500.0 * 10.0 * 40.0));
        }
    });
    assert!(status.iter().all(|s| s.is_ok()));
    let mut best = f64::MAX;
    let mut best_cpu = f64::MAX;
    for _ in 0..5 {
        let c0 = cpu_ns();
        let t0 = Instant::now();
        for _ in 0..40 {
            if std::env::args().any(|a| a == "pairs") {
                for (q, c) in qs.chunks_exact_mut(2).zip(cmds.chunks_exact(2)) {
                    let (a, b) = q.split_at_mut(1);
                    for _ in 0..10 {
                        let ra = a[0].step_ctbr(&c[0], 0.001);
                        let rb = b[0].step_ctbr(&c[1], 0.001);
                        ra.unwrap();
                        rb.unwrap();
                    }
                }
            } else {
                for (q, c) in qs.iter_mut().zip(&cmds) {
                    q.step_ctbr_n(c, 10, 0.001).unwrap();
                }
            }
        }
        let dt = t0.elapsed().as_secs_f64() / (500.0 * 10.0 * 40.0);
        best = best.min(dt);
        best_cpu = best_cpu.min((cpu_ns() - c0) / (500.0 * 10.0 * 40.0));
    }
    let cpu = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!(
        "one at a time: best wall {:.1} ns/step ({:.2} M steps/s), on-CPU {:.1} ns/step",
        best * 1e9,
        1e-6 / best,
        best_cpu
    );
    println!(
        "Batch, 1 thread: best wall {:.1} ns/step ({:.2} M steps/s), on-CPU {:.1} ns/step",
        best_b * 1e9,
        1e-6 / best_b,
        best_b_cpu
    );
    println!("loadavg {}", cpu.trim());
}

/// This thread's on-CPU time [ns] from /proc/thread-self/schedstat (Linux), 0 elsewhere.
fn cpu_ns() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|x| x.parse().ok()))
        .unwrap_or(0.0)
}
