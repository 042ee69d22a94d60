//! One PPO iteration, in its three steps: rollout collection ([`Ppo::collect_rollout`]), GAE
//! ([`Ppo::compute_advantages`]) and the minibatch update ([`Ppo::update`]). The loss and its
//! gradient are in [`crate::learner`]. Nothing here touches files: [`crate::Trainer`] drives this
//! state and keeps the run directory.
//!
//! Determinism: all random draws come from one `Pcg64Mcg` (action noise in env order, then the
//! minibatch shuffles), and the network maths is thread-count independent (see [`crate::learner`]).

use crate::gae::compute_gae;
use crate::learner::{Learner, LossCoefs, LossStats, Minibatch};
use crate::metrics::IterationRecord;
use crate::{PpoConfig, PpoError, StepBuffers, VecEnv};
use nn::NnConfig;
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_pcg::Pcg64Mcg;
use std::time::Instant;

/// The complete state of the algorithm between iterations (everything a checkpoint holds except
/// the environment's own state and the configuration text).
pub struct Ppo {
    /// The `[ppo]` settings in force.
    pub cfg: PpoConfig,
    /// Actor, critic, log-std, Adam states, observation normaliser.
    pub learner: Learner,
    /// The generator of every random draw (action noise, shuffles).
    pub rng: Pcg64Mcg,
    /// Iterations completed (count).
    pub iteration: u64,
    /// Environment steps taken (all envs together).
    pub env_steps: u64,
    /// Environment step at which the current leg of the learning-rate schedule started.
    pub leg_start_env_steps: u64,
    /// Training time summed over the iterations (s).
    pub wall_time_s: f64,
    /// The environments' current raw observations (num_envs × obs_dim).
    pub obs: Vec<f32>,
    /// Return accumulated so far in each env's running episode.
    pub ep_return: Vec<f64>,
    /// Steps taken so far in each env's running episode.
    pub ep_length: Vec<u64>,
    /// Where the last iteration's time went (s).
    pub timings: IterationTimings,
    step: StepBuffers,
    buf: Rollout,
}

/// Wall time of one iteration's parts (s), filled by [`Ppo::iterate`].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct IterationTimings {
    /// `VecEnv::step` calls of the rollout (the environment: simulation, rewards, resets).
    pub env_s: f64,
    /// The rest of the rollout: observation normalisation, actor and critic forward, action
    /// sampling, truncation bootstraps, episode bookkeeping.
    pub inference_s: f64,
    /// The bootstrap values of the last observations and GAE.
    pub gae_s: f64,
    /// The minibatch epochs (gather, loss gradients, Adam).
    pub update_s: f64,
}

/// Episode statistics of one rollout.
struct RolloutStats {
    returns: Vec<f64>,
    lengths: Vec<f64>,
}

impl Ppo {
    /// A fresh state: a learner initialised from `cfg.seed` for an environment of `obs_dim`
    /// observations and `act_dim` actions; the observations are zero until the caller resets the
    /// environment into [`Ppo::obs`].
    pub fn new(cfg: PpoConfig, nn_cfg: &NnConfig, obs_dim: usize, act_dim: usize) -> Result<Self, PpoError> {
        cfg.validate()?;
        nn_cfg.validate()?;
        let (od, ad, n) = (obs_dim, act_dim, cfg.num_envs);
        let mut rng = Pcg64Mcg::seed_from_u64(cfg.seed);
        let mut learner = Learner::new(
            od,
            ad,
            &nn_cfg.actor_hidden,
            &nn_cfg.critic_hidden,
            nn_cfg.activation,
            cfg.log_std_init as f32,
            nn_cfg.obs_clip,
            &mut rng,
        )?;
        if !nn_cfg.obs_asinh_scale.is_empty() {
            if nn_cfg.obs_asinh_scale.len() != od {
                return Err(PpoError::Config(format!(
                    "nn.obs_asinh_scale has {} values but the environment observes {od}",
                    nn_cfg.obs_asinh_scale.len()
                )));
            }
            learner.obs_norm.asinh_scale = nn_cfg.obs_asinh_scale.clone();
        }
        Ok(Self {
            buf: Rollout::new(n, cfg.rollout_steps, od, ad, cfg.minibatch_size),
            step: StepBuffers::new(n, od),
            learner,
            rng,
            iteration: 0,
            env_steps: 0,
            leg_start_env_steps: 0,
            wall_time_s: 0.0,
            obs: vec![0.0; n * od],
            ep_return: vec![0.0; n],
            ep_length: vec![0; n],
            timings: IterationTimings::default(),
            cfg,
        })
    }

    /// The learning rate of the next update: [`PpoConfig::learning_rate`] over the current leg.
    pub fn learning_rate(&self) -> f64 {
        self.cfg.learning_rate(self.env_steps, self.leg_start_env_steps)
    }

    /// One iteration: [`Ppo::collect_rollout`], [`Ppo::compute_advantages`], [`Ppo::update`];
    /// returns its metrics (with the environment's, taken once per iteration).
    pub fn iterate(&mut self, env: &mut dyn VecEnv) -> IterationRecord {
        let t_start = Instant::now();
        let (stats, env_s) = self.collect_rollout(env);
        let t_gae = Instant::now();
        self.compute_advantages();
        let t_update = Instant::now();
        let lr = self.learning_rate() as f32;
        let (loss, epochs_done, grad_norm) = self.update(lr);
        let update_time_s = t_update.elapsed().as_secs_f64();
        self.timings = IterationTimings {
            env_s,
            inference_s: (t_gae - t_start).as_secs_f64() - env_s,
            gae_s: (t_update - t_gae).as_secs_f64(),
            update_s: update_time_s,
        };
        let ev = explained_variance(&self.buf.values, &self.buf.returns);
        let batch = (self.cfg.num_envs * self.cfg.rollout_steps) as u64;
        self.env_steps += batch;
        self.iteration += 1;
        let dt = t_start.elapsed().as_secs_f64();
        self.wall_time_s += dt;
        let mean = |v: &[f64]| if v.is_empty() { f64::NAN } else { v.iter().sum::<f64>() / v.len() as f64 };
        IterationRecord {
            iteration: self.iteration,
            env_steps: self.env_steps,
            wall_time_s: self.wall_time_s,
            sps: batch as f64 / dt.max(1e-9),
            episodes: stats.returns.len() as u64,
            ep_return_mean: mean(&stats.returns),
            ep_length_mean: mean(&stats.lengths),
            policy_loss: loss.policy_loss,
            value_loss: loss.value_loss,
            entropy: loss.entropy,
            approx_kl: loss.approx_kl,
            clip_fraction: loss.clip_fraction,
            explained_variance: ev,
            learning_rate: lr as f64,
            grad_norm,
            epochs_done: epochs_done as u64,
            update_time_s,
            env_metrics: env.take_metrics(),
        }
    }

    /// Steps every env `rollout_steps` times with sampled actions, storing normalised observations,
    /// actions, log-probabilities, values, rewards (time limits bootstrapped with γ·V(final_obs))
    /// and episode ends, time-major. Also returns the time spent in `env.step` (s).
    fn collect_rollout(&mut self, env: &mut dyn VecEnv) -> (RolloutStats, f64) {
        let (n, od, ad, steps) =
            (self.cfg.num_envs, self.learner.obs_dim(), self.learner.act_dim(), self.cfg.rollout_steps);
        let gamma = self.cfg.gamma;
        let mut stats = RolloutStats { returns: Vec::new(), lengths: Vec::new() };
        let mut env_s = 0.0;
        for t in 0..steps {
            let (s0, s1) = (t * n, (t + 1) * n);
            self.learner.obs_norm.update(&self.obs, n);
            let b = &mut self.buf;
            self.learner.obs_norm.normalise(&self.obs, &mut b.obs[s0 * od..s1 * od], n);
            self.learner.forward(&b.obs[s0 * od..s1 * od], n, &mut b.mean, &mut b.values[s0..s1]);
            let acts = &mut b.actions[s0 * ad..s1 * ad];
            for e in 0..n {
                for j in 0..ad {
                    let eps: f32 = self.rng.sample(StandardNormal);
                    acts[e * ad + j] = b.mean[e * ad + j] + self.learner.log_std[j].exp() * eps;
                }
                b.log_prob[s0 + e] = nn::gaussian_log_prob(
                    &b.mean[e * ad..(e + 1) * ad],
                    &self.learner.log_std,
                    &acts[e * ad..(e + 1) * ad],
                );
            }
            let t_env = Instant::now();
            env.step(acts, &mut self.step);
            env_s += t_env.elapsed().as_secs_f64();
            let st = &self.step;
            // Bootstrap time-limit truncations: r += γ·V(final_obs).
            let trunc: Vec<usize> = (0..n).filter(|&e| st.truncated[e] && !st.terminated[e]).collect();
            if !trunc.is_empty() {
                for (k, &e) in trunc.iter().enumerate() {
                    let src = &st.final_obs[e * od..(e + 1) * od];
                    b.trunc_obs[k * od..(k + 1) * od].copy_from_slice(src);
                }
                let k = trunc.len();
                let raw = b.trunc_obs[..k * od].to_vec();
                self.learner.obs_norm.normalise(&raw, &mut b.trunc_obs[..k * od], k);
                self.learner.forward(&b.trunc_obs[..k * od], k, &mut b.trunc_mean, &mut b.trunc_values);
            }
            for e in 0..n {
                let r = st.reward[e];
                b.rewards[s0 + e] = r;
                let ended = st.terminated[e] || st.truncated[e];
                b.dones[s0 + e] = ended;
                self.ep_return[e] += r as f64;
                self.ep_length[e] += 1;
                if ended {
                    stats.returns.push(self.ep_return[e]);
                    stats.lengths.push(self.ep_length[e] as f64);
                    self.ep_return[e] = 0.0;
                    self.ep_length[e] = 0;
                }
            }
            for (k, &e) in trunc.iter().enumerate() {
                b.rewards[s0 + e] += (gamma * b.trunc_values[k] as f64) as f32;
            }
            self.obs.copy_from_slice(&st.obs);
        }
        (stats, env_s)
    }

    /// GAE(λ) advantages and value targets of the stored rollout, bootstrapped from the values of
    /// the observations after its last step.
    fn compute_advantages(&mut self) {
        let (n, od) = (self.cfg.num_envs, self.learner.obs_dim());
        let b = &mut self.buf;
        let raw = self.obs.clone();
        let mut x = vec![0.0; n * od];
        self.learner.obs_norm.normalise(&raw, &mut x, n);
        self.learner.forward(&x, n, &mut b.mean, &mut b.last_values);
        compute_gae(
            &b.rewards,
            &b.values,
            &b.dones,
            &b.last_values,
            n,
            self.cfg.gamma,
            self.cfg.gae_lambda,
            &mut b.advantages,
            &mut b.returns,
        );
    }

    /// Minibatch epochs at learning rate `lr`; returns mean loss statistics, epochs completed and
    /// the mean gradient norm.
    fn update(&mut self, lr: f32) -> (LossStats, usize, f64) {
        let (od, ad) = (self.learner.obs_dim(), self.learner.act_dim());
        let total = self.buf.returns.len();
        let mb_size = self.cfg.minibatch_size.min(total);
        let coefs = LossCoefs {
            clip_range: self.cfg.clip_range as f32,
            value_coef: self.cfg.value_coef as f32,
            entropy_coef: self.cfg.entropy_coef as f32,
        };
        let mut acc = LossStats::default();
        let mut count = 0usize;
        let mut norm_sum = 0.0;
        let mut epochs_done = 0;
        'epochs: for _ in 0..self.cfg.epochs {
            // Fisher–Yates shuffle of the identity from the RNG (starting from the identity each
            // epoch, so the order depends on nothing but the RNG state — resumable).
            let perm = &mut self.buf.perm;
            perm.iter_mut().enumerate().for_each(|(i, p)| *p = i as u32);
            for i in (1..perm.len()).rev() {
                let j = self.rng.random_range(0..=i);
                perm.swap(i, j);
            }
            let mut start = 0;
            while start < total {
                let m = mb_size.min(total - start);
                let b = &mut self.buf;
                for (k, &idx) in b.perm[start..start + m].iter().enumerate() {
                    let i = idx as usize;
                    b.mb_obs[k * od..(k + 1) * od].copy_from_slice(&b.obs[i * od..(i + 1) * od]);
                    b.mb_act[k * ad..(k + 1) * ad].copy_from_slice(&b.actions[i * ad..(i + 1) * ad]);
                    b.mb_logp[k] = b.log_prob[i];
                    b.mb_adv[k] = b.advantages[i];
                    b.mb_ret[k] = b.returns[i];
                }
                if self.cfg.normalise_advantages {
                    normalise_in_place(&mut b.mb_adv[..m]);
                }
                let mb = Minibatch {
                    obs: &b.mb_obs[..m * od],
                    actions: &b.mb_act[..m * ad],
                    old_log_prob: &b.mb_logp[..m],
                    advantages: &b.mb_adv[..m],
                    returns: &b.mb_ret[..m],
                };
                let s = self.learner.compute_gradients(mb, coefs);
                if self.cfg.target_kl > 0.0 && s.approx_kl > 1.5 * self.cfg.target_kl {
                    break 'epochs;
                }
                norm_sum += self.learner.apply_gradients(lr, self.cfg.max_grad_norm);
                self.learner.clamp_log_std(self.cfg.log_std_min as f32, self.cfg.log_std_max as f32);
                acc.policy_loss += s.policy_loss;
                acc.value_loss += s.value_loss;
                acc.entropy += s.entropy;
                acc.approx_kl += s.approx_kl;
                acc.clip_fraction += s.clip_fraction;
                count += 1;
                start += m;
            }
            epochs_done += 1;
        }
        let c = count.max(1) as f64;
        acc.policy_loss /= c;
        acc.value_loss /= c;
        acc.entropy /= c;
        acc.approx_kl /= c;
        acc.clip_fraction /= c;
        (acc, epochs_done, norm_sum / c)
    }
}

/// Rollout storage (time-major) and minibatch gather buffers, allocated once.
struct Rollout {
    obs: Vec<f32>,
    actions: Vec<f32>,
    log_prob: Vec<f32>,
    values: Vec<f32>,
    rewards: Vec<f32>,
    dones: Vec<bool>,
    advantages: Vec<f32>,
    returns: Vec<f32>,
    mean: Vec<f32>,
    last_values: Vec<f32>,
    trunc_obs: Vec<f32>,
    trunc_mean: Vec<f32>,
    trunc_values: Vec<f32>,
    perm: Vec<u32>,
    mb_obs: Vec<f32>,
    mb_act: Vec<f32>,
    mb_logp: Vec<f32>,
    mb_adv: Vec<f32>,
    mb_ret: Vec<f32>,
}

impl Rollout {
    fn new(n: usize, t: usize, od: usize, ad: usize, mb: usize) -> Self {
        let s = n * t;
        let mb = mb.min(s);
        Self {
            obs: vec![0.0; s * od],
            actions: vec![0.0; s * ad],
            log_prob: vec![0.0; s],
            values: vec![0.0; s],
            rewards: vec![0.0; s],
            dones: vec![false; s],
            advantages: vec![0.0; s],
            returns: vec![0.0; s],
            mean: vec![0.0; n * ad],
            last_values: vec![0.0; n],
            trunc_obs: vec![0.0; n * od],
            trunc_mean: vec![0.0; n * ad],
            trunc_values: vec![0.0; n],
            perm: (0..s as u32).collect(),
            mb_obs: vec![0.0; mb * od],
            mb_act: vec![0.0; mb * ad],
            mb_logp: vec![0.0; mb],
            mb_adv: vec![0.0; mb],
            mb_ret: vec![0.0; mb],
        }
    }
}

fn normalise_in_place(x: &mut [f32]) {
    let n = x.len() as f64;
    if x.is_empty() {
        return;
    }
    let mean = x.iter().map(|&v| v as f64).sum::<f64>() / n;
    let var = x.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
    let inv = 1.0 / (var.sqrt() + 1e-8);
    x.iter_mut().for_each(|v| *v = ((*v as f64 - mean) * inv) as f32);
}

/// 1 − Var(R − V)/Var(R): 1 is a perfect critic, 0 no better than a constant, NaN if Var(R) = 0.
pub fn explained_variance(values: &[f32], returns: &[f32]) -> f64 {
    let n = returns.len() as f64;
    if returns.is_empty() {
        return f64::NAN;
    }
    let var = |it: &mut dyn Iterator<Item = f64>| {
        let v: Vec<f64> = it.collect();
        let m = v.iter().sum::<f64>() / n;
        v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / n
    };
    let vr = var(&mut returns.iter().map(|&r| r as f64));
    let vd = var(&mut returns.iter().zip(values).map(|(&r, &v)| (r - v) as f64));
    if vr == 0.0 {
        f64::NAN
    } else {
        1.0 - vd / vr
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Three environments with reward 0 whose episodes all end at step 3: env 0 terminates, env 1
    /// is truncated (time limit), env 2 reports both (a crash at the time limit).
    struct EndingEnv {
        t: usize,
    }

    impl VecEnv for EndingEnv {
        fn num_envs(&self) -> usize {
            3
        }
        fn obs_dim(&self) -> usize {
            1
        }
        fn act_dim(&self) -> usize {
            1
        }
        fn reset_all(&mut self, obs: &mut [f32]) {
            obs.fill(0.5);
        }
        fn step(&mut self, _actions: &[f32], out: &mut StepBuffers) {
            self.t += 1;
            let end = self.t == 3;
            out.reward.fill(0.0);
            out.obs.copy_from_slice(&[0.1 * self.t as f32, -0.2, 0.3]);
            out.final_obs.copy_from_slice(&[4.0, 5.0, 6.0]);
            out.terminated.copy_from_slice(&[end, false, end]);
            out.truncated.copy_from_slice(&[false, end, end]);
        }
        fn take_metrics(&mut self) -> Vec<(String, f64)> {
            Vec::new()
        }
        fn save_state(&self) -> Vec<u8> {
            Vec::new()
        }
        fn load_state(&mut self, _bytes: &[u8]) -> Result<(), String> {
            Ok(())
        }
    }

    #[test]
    fn only_time_limits_are_bootstrapped_and_every_end_cuts_the_episode() {
        let cfg = PpoConfig { num_envs: 3, rollout_steps: 3, minibatch_size: 9, gamma: 0.9, ..Default::default() };
        let nn_cfg = NnConfig { actor_hidden: vec![8], critic_hidden: vec![8], ..Default::default() };
        let mut ppo = Ppo::new(cfg, &nn_cfg, 1, 1).unwrap();
        let mut env = EndingEnv { t: 0 };
        env.reset_all(&mut ppo.obs);
        ppo.collect_rollout(&mut env);
        // The critic's value of env 1's final observation, normalised as the rollout did (the
        // normaliser's last update was the third step's observations).
        let mut x = [0.0f32; 1];
        ppo.learner.obs_norm.normalise(&[5.0], &mut x, 1);
        let (mut mean, mut v) = ([0.0f32; 1], [0.0f32; 1]);
        ppo.learner.forward(&x, 1, &mut mean, &mut v);
        assert!(v[0].abs() > 1e-6, "the test needs a non-zero value, got {}", v[0]);
        let last = &ppo.buf.rewards[6..9];
        assert_eq!(last[0], 0.0, "a termination was bootstrapped");
        assert_eq!(last[1], (0.9 * v[0] as f64) as f32, "the time limit was not bootstrapped with γ·V(final_obs)");
        assert_eq!(last[2], 0.0, "a termination at the time limit was bootstrapped");
        assert!(ppo.buf.rewards[..6].iter().all(|&r| r == 0.0));
        assert_eq!(&ppo.buf.dones[6..9], &[true, true, true]);
        assert!(ppo.buf.dones[..6].iter().all(|&d| !d));
    }

    #[test]
    fn explained_variance_cases() {
        assert!((explained_variance(&[1.0, 2.0, 3.0], &[1.0, 2.0, 3.0]) - 1.0).abs() < 1e-12);
        assert!(explained_variance(&[0.0, 0.0, 0.0], &[1.0, 2.0, 3.0]).abs() < 1e-12);
        assert!(explained_variance(&[0.0, 0.0], &[1.0, 1.0]).is_nan());
    }
}
