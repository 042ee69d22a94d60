//! `aerodash bench sim`: vehicle-steps per second of the batched simulator.
//!
//! One vehicle-step = one run of the body-rate controller plus one RK4 step (`[sim].dt_s`,
//! default 1 ms) of one vehicle. The batch is the training shape: 500 vehicles (parameters
//! randomised as `[sim.randomization]` says), each CTBR command held for 10 substeps. Timed on
//! local rayon pools of 1 and 2 threads; the figure is the median over repetitions.

use super::{median, Figure};
use anyhow::{Context, Result};
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;
use setup::Config;
use sim::{Batch, Ctbr, Quadrotor, State};
use std::time::Instant;

const N_VEHICLES: usize = 500;
const N_SUBSTEPS: usize = 10;

fn make_batch(cfg: &Config) -> Result<(Batch, Vec<Ctbr>)> {
    let nominal = cfg.sim.resolve_vehicle().context("bench sim: [sim] section")?;
    let mut rng = Pcg64Mcg::seed_from_u64(1);
    let mut vehicles = Vec::with_capacity(N_VEHICLES);
    let mut cmds = Vec::with_capacity(N_VEHICLES);
    for i in 0..N_VEHICLES {
        let p = cfg.sim.randomization.sample(&nominal, &mut rng);
        let mut q = Quadrotor::new(nominal, cfg.sim.rate_controller, State::hover_at([0.0; 3], &nominal));
        q.reset(State::hover_at([0.0, 0.0, 10.0], &p), p);
        vehicles.push(q);
        // Gentle manoeuvres near hover so that no vehicle diverges during the measurement.
        let k = i as f64;
        cmds.push(Ctbr {
            thrust_mps2: nominal.gravity_mps2 * (1.0 + 0.1 * (k * 0.37).sin()),
            rates_body_rad_s: [0.2 * (k * 0.1).sin(), 0.2 * (k * 0.2).cos(), 0.1 * (k * 0.3).sin()],
        });
    }
    Ok((Batch::new(vehicles), cmds))
}

fn measure(cfg: &Config, threads: usize, quick: bool) -> Result<f64> {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().context("cannot build a rayon pool")?;
    let (batch0, cmds) = make_batch(cfg)?;
    let dt = cfg.sim.dt_s;
    let (reps, calls) = if quick { (3, 5) } else { (9, 100) };
    let mut status = vec![Ok(()); N_VEHICLES];
    let mut rates = Vec::with_capacity(reps);
    pool.install(|| -> Result<()> {
        let mut batch = batch0.clone();
        batch.step_ctbr(&cmds, N_SUBSTEPS, dt, &mut status)?; // warm-up
        for _ in 0..reps {
            // Restart from the same states so every repetition does the same work.
            batch.vehicles.copy_from_slice(&batch0.vehicles);
            let t0 = Instant::now();
            for _ in 0..calls {
                batch.step_ctbr(&cmds, N_SUBSTEPS, dt, &mut status)?;
            }
            let secs = t0.elapsed().as_secs_f64();
            if let Some(Err(e)) = status.iter().find(|s| s.is_err()) {
                anyhow::bail!("bench sim: a vehicle failed: {e}");
            }
            rates.push((N_VEHICLES * N_SUBSTEPS * calls) as f64 / secs);
        }
        Ok(())
    })?;
    Ok(median(&mut rates))
}

pub fn run(cfg: &Config, quick: bool) -> Result<Vec<Figure>> {
    let one = measure(cfg, 1, quick)?;
    let two = measure(cfg, 2, quick)?;
    let what = |t: usize| {
        format!(
            "{N_VEHICLES} vehicles x {N_SUBSTEPS} substeps, rate controller + RK4 at {} s, {t} thread(s)",
            cfg.sim.dt_s
        )
    };
    Ok(vec![
        Figure::new("sim_steps_per_s", two, "steps/s", what(2)),
        Figure::new("sim_steps_per_s_1t", one, "steps/s", what(1)),
    ])
}
