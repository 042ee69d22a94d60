//! `aerodash bench policy`: one observation → one command, on the calling thread (one core).
//!
//! The network is `nn.actor_hidden` of the config (paper: 23 → 256 → 256 → 4) with seeded random
//! weights (the time does not depend on the values: no data-dependent branches), exported in
//! memory exactly as `aerodash export` does. Figures, medians over repetitions of many calls:
//! - `policy_inference_us`: the no_std `policy` crate (`Policy::act`), the deployment path;
//! - `policy_nn_forward_us`: our training-side forward pass (`GaussianPolicy::act_deterministic`
//!   + `ActionMap::map`) for comparison;
//! - `policy_tract_us`: the exported ONNX model in tract with a fixed `[1, 23]` input (only in a
//!   binary built with the `tract` feature).

use super::{median, Figure};
use anyhow::Result;
#[cfg(feature = "tract")]
use deploy::tract_onnx;
use deploy::{reference_actions, sample_world_observations, Deployment};
use rand::SeedableRng;
use setup::Config;
use std::hint::black_box;
use std::time::Instant;

/// Observations cycled through by the timings.
const N_OBS: usize = 64;

/// A random policy of the config's actor shape with a plausible normaliser.
fn random_policy(cfg: &Config) -> Result<nn::GaussianPolicy> {
    let mut sizes = vec![task::OBS_DIM];
    sizes.extend(&cfg.nn.actor_hidden);
    sizes.push(task::ACT_DIM);
    let mut actor = nn::Mlp::new(&sizes, cfg.nn.activation)?;
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(11);
    actor.init_orthogonal(2f64.sqrt(), 1.0, &mut rng);
    let mut obs_norm = nn::RunningNorm::new(task::OBS_DIM, cfg.nn.obs_clip);
    for j in 0..task::OBS_DIM {
        obs_norm.mean[j] = 0.1 * j as f64;
        obs_norm.var[j] = 0.5 + 0.05 * j as f64;
    }
    Ok(nn::GaussianPolicy { actor, log_std: vec![-0.5; task::ACT_DIM], obs_norm })
}

/// Median time per call [µs] of `f` over `samples` timings of `reps` calls each.
fn time_per_call(samples: usize, reps: usize, mut f: impl FnMut(usize)) -> f64 {
    for i in 0..reps {
        f(i); // warm caches and branch predictors
    }
    let mut xs: Vec<f64> = (0..samples)
        .map(|_| {
            let t = Instant::now();
            for i in 0..reps {
                f(i);
            }
            t.elapsed().as_secs_f64() * 1e6 / reps as f64
        })
        .collect();
    median(&mut xs)
}

pub fn run(cfg: &Config, quick: bool) -> Result<Vec<Figure>> {
    let policy = random_policy(cfg)?;
    let spec = task::BundleSpec::for_training(&cfg.task, &cfg.sim)?;
    let map = spec.action_map;
    let bundle = task::PolicyBundle { policy, spec };
    let dep = Deployment::new(&bundle)?;
    let policy = bundle.policy;
    let mut deployed = aerodash_policy::Policy::from_bytes(&dep.to_safetensors()?)?;
    let (obs, yaw) = sample_world_observations(&policy, N_OBS, 5);
    let row = |i: usize| &obs[(i % N_OBS) * task::OBS_DIM..(i % N_OBS + 1) * task::OBS_DIM];
    let psi = |i: usize| &yaw[i % N_OBS..i % N_OBS + 1];
    let (samples, reps) = if quick { (5, 200) } else { (41, 5000) };
    let shape = format!("{:?}", deployed.sizes());

    let mut action = [0.0f32; task::ACT_DIM];
    let t_crate = time_per_call(samples, reps, |i| {
        deployed.act(black_box(row(i)), black_box(psi(i)[0]), &mut action).expect("validated sizes");
        black_box(&action);
    });
    let t_nn = time_per_call(samples, reps / 4, |i| {
        black_box(reference_actions(&policy, &map, black_box(row(i)), psi(i), 1));
    });

    #[allow(unused_mut)] // pushed to only with the `tract` feature
    let mut figures = vec![
        Figure::new("policy_inference_us", t_crate, "µs", format!("policy crate, 1 obs → action, {shape}, one core")),
        Figure::new("policy_nn_forward_us", t_nn, "µs", format!("nn forward + action map, 1 obs, {shape}")),
    ];
    #[cfg(feature = "tract")]
    figures.push(tract_figure(&dep, &obs, &yaw, samples, reps, &shape)?);
    Ok(figures)
}

/// `policy_tract_us`: the exported ONNX model in tract (only with the `tract` feature).
#[cfg(feature = "tract")]
fn tract_figure(
    dep: &Deployment,
    obs: &[f32],
    yaw: &[f32],
    samples: usize,
    reps: usize,
    shape: &str,
) -> Result<Figure> {
    let row = |i: usize| &obs[(i % N_OBS) * task::OBS_DIM..(i % N_OBS + 1) * task::OBS_DIM];
    let onnx_bytes = dep.to_onnx().encode();
    let plan = {
        use tract_onnx::prelude::*;
        tract_onnx::onnx()
            .model_for_read(&mut onnx_bytes.as_slice())
            .and_then(|m| m.with_input_fact(0, f32::fact([1, task::OBS_DIM]).into()))
            .and_then(|m| m.with_input_fact(1, f32::fact([1, 1]).into()))
            .and_then(|m| m.into_optimized())
            .and_then(|m| m.into_runnable())
            .map_err(|e| anyhow::anyhow!("tract: {e:#}"))?
    };
    let t_tract = time_per_call(samples, reps / 10, |i| {
        use tract_onnx::prelude::*;
        let input = Tensor::from_shape(&[1, task::OBS_DIM], row(i)).expect("the observation values");
        let goal = Tensor::from_shape(&[1, 1], &yaw[i % N_OBS..i % N_OBS + 1]).expect("1 value");
        black_box(plan.run(tvec!(input.into(), goal.into())).expect("runs"));
    });
    Ok(Figure::new("policy_tract_us", t_tract, "µs", format!("exported ONNX in tract, 1 obs, {shape}")))
}
