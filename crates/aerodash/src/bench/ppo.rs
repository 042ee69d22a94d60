//! `aerodash bench ppo`: PPO update throughput and rollout forward rate.
//!
//! Networks as in the paper: actor and critic 2×256 ReLU on the quadrotor task's 23-dimensional
//! observation with a 4-dimensional action. One "update" = PPO loss forward + backward of both
//! networks on a minibatch + gradient clipping + Adam, reported as samples (= sample·epochs) per
//! second. The forward figure is one rollout step's network work for 500 environments: observation
//! normalisation + actor + critic forward, in calls per second. Each figure is measured on a fresh
//! rayon pool of 1 and of 2 threads; the two headline keys use the global pool (`--threads`).
use super::{median, Figure};
use anyhow::{Context, Result};
use ppo::learner::{Learner, LossCoefs, Minibatch};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;
use setup::Config;
use std::time::Instant;

const OBS_DIM: usize = 23;
const ACT_DIM: usize = 4;

fn learner(cfg: &Config) -> Result<Learner> {
    let mut rng = Pcg64Mcg::seed_from_u64(1);
    Learner::new(OBS_DIM, ACT_DIM, &cfg.nn.actor_hidden, &cfg.nn.critic_hidden, cfg.nn.activation, -0.5, 10.0, &mut rng)
        .context("building the bench networks")
}

fn random(n: usize, rng: &mut Pcg64Mcg) -> Vec<f32> {
    (0..n).map(|_| rng.random::<f32>() * 2.0 - 1.0).collect()
}

/// Median samples/s of the update at minibatch `m`.
fn update_rate(cfg: &Config, m: usize, reps: usize) -> Result<f64> {
    let mut l = learner(cfg)?;
    let mut rng = Pcg64Mcg::seed_from_u64(2);
    let obs = random(m * OBS_DIM, &mut rng);
    let act = random(m * ACT_DIM, &mut rng);
    let logp: Vec<f32> = random(m, &mut rng).iter().map(|x| x - 3.0).collect();
    let adv = random(m, &mut rng);
    let ret = random(m, &mut rng);
    let mb = Minibatch { obs: &obs, actions: &act, old_log_prob: &logp, advantages: &adv, returns: &ret };
    let coefs = LossCoefs { clip_range: 0.2, value_coef: 0.5, entropy_coef: 0.0 };
    let mut step = || {
        l.compute_gradients(mb, coefs);
        l.apply_gradients(1e-5, 0.5);
    };
    step(); // warm-up (page faults, caches)
    let mut rates = Vec::with_capacity(reps);
    for _ in 0..reps {
        let t = Instant::now();
        step();
        rates.push(m as f64 / t.elapsed().as_secs_f64());
    }
    Ok(median(&mut rates))
}

/// Median calls/s of normalise + actor + critic forward on 500 observations.
fn forward_rate(cfg: &Config, reps: usize, calls_per_rep: usize) -> Result<f64> {
    let n = 500;
    let mut l = learner(cfg)?;
    let mut rng = Pcg64Mcg::seed_from_u64(3);
    let raw = random(n * OBS_DIM, &mut rng);
    l.obs_norm.update(&raw, n);
    let mut x = vec![0.0; n * OBS_DIM];
    let mut mu = vec![0.0; n * ACT_DIM];
    let mut v = vec![0.0; n];
    let mut call = |l: &mut Learner| {
        l.obs_norm.normalise(&raw, &mut x, n);
        l.forward(&x, n, &mut mu, &mut v);
    };
    for _ in 0..20 {
        call(&mut l);
    }
    let mut rates = Vec::with_capacity(reps);
    for _ in 0..reps {
        let t = Instant::now();
        for _ in 0..calls_per_rep {
            call(&mut l);
        }
        rates.push(calls_per_rep as f64 / t.elapsed().as_secs_f64());
    }
    Ok(median(&mut rates))
}

pub fn run(cfg: &Config, quick: bool) -> Result<Vec<Figure>> {
    let (reps, fwd_reps, fwd_calls) = if quick { (1, 3, 20) } else { (7, 7, 400) };
    let mut out = Vec::new();
    let nets = format!(
        "actor {:?} + critic {:?} {:?}, obs {OBS_DIM}, act {ACT_DIM}",
        cfg.nn.actor_hidden, cfg.nn.critic_hidden, cfg.nn.activation
    );
    for threads in [1usize, 2] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().context("thread pool")?;
        for m in [4096usize, 16_384, 65_536] {
            let r = pool.install(|| update_rate(cfg, m, reps))?;
            out.push(Figure::new(
                format!("ppo_update_mb{m}_t{threads}_samples_per_s"),
                r,
                "samples/s",
                format!("PPO update (fwd+bwd+Adam) at minibatch {m}, {threads} thread(s); {nets}; median of {reps}"),
            ));
        }
        let f = pool.install(|| forward_rate(cfg, fwd_reps, fwd_calls))?;
        out.push(Figure::new(
            format!("policy_forward_batch500_t{threads}_per_s"),
            f,
            "calls/s",
            format!("normalise + actor + critic forward, 500 envs, {threads} thread(s); median of {fwd_reps}×{fwd_calls} calls"),
        ));
    }
    // Headline keys on the global pool (--threads; default one per core).
    let t = rayon::current_num_threads();
    out.push(Figure::new(
        "ppo_update_samples_per_s",
        update_rate(cfg, 16_384, reps)?,
        "samples/s",
        format!("PPO update at minibatch 16384 on {t} thread(s)"),
    ));
    out.push(Figure::new(
        "policy_forward_batch500_per_s",
        forward_rate(cfg, fwd_reps, fwd_calls)?,
        "calls/s",
        format!("rollout forward, 500 envs, {t} thread(s)"),
    ));
    Ok(out)
}
