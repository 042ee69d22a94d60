//! `aerodash bench env`: quadrotor-environment steps per second, 500 environments, random actions,
//! no network (each step: action mapping, 10 simulator steps with the rate controller, PMM
//! reference sampling, the reward terms, the observation, auto-resets with a PMM plan each).
use super::{median, Figure};
use anyhow::Result;
use ppo::{StepBuffers, VecEnv};
use setup::Config;
use std::time::Instant;

fn measure(cfg: &Config, threads: usize, quick: bool) -> Result<f64> {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build()?;
    let n = 500;
    let mut env = task::QuadEnv::new(n, &cfg.task, &cfg.sim, &cfg.pmm)?;
    let mut obs = vec![0f32; n * task::OBS_DIM];
    let mut out = StepBuffers::new(n, task::OBS_DIM);
    // Random actions from a fixed LCG (uniform in [-0.3, 0.3]: flights that mostly stay in bounds).
    let mut state = 0x2545_F491_4F6C_DD1Du64;
    let mut actions = vec![0f32; n * task::ACT_DIM];
    let (reps, steps) = if quick { (3, 20) } else { (7, 200) };
    let mut rates = Vec::new();
    pool.install(|| -> Result<()> {
        env.reset_all(&mut obs);
        for _ in 0..reps {
            let t0 = Instant::now();
            for _ in 0..steps {
                for a in actions.iter_mut() {
                    state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                    *a = ((state >> 40) as f32 / (1u64 << 24) as f32) * 0.6 - 0.3;
                }
                env.step(&actions, &mut out);
            }
            rates.push((n * steps) as f64 / t0.elapsed().as_secs_f64());
        }
        Ok(())
    })?;
    Ok(median(&mut rates))
}

pub fn run(cfg: &Config, quick: bool) -> Result<Vec<Figure>> {
    let one = measure(cfg, 1, quick)?;
    let two = measure(cfg, 2, quick)?;
    Ok(vec![
        Figure::new("env_steps_per_s", two, "steps/s", "quadrotor env steps (10 sim steps each), 500 envs, 2 threads"),
        Figure::new("env_steps_per_s_1t", one, "steps/s", "quadrotor env steps, 500 envs, 1 thread"),
    ])
}
