//! Actor + critic + Adam state and the PPO gradient computation.
//!
//! Parallelism and determinism: a minibatch is cut into [`SLOTS`] equal ranges of rows (slot `s`
//! takes rows `s·m/SLOTS .. (s+1)·m/SLOTS`), each cut into equal chunks of at most [`CHUNK_ROWS`]
//! rows. Each slot runs its chunks in order, accumulating gradients in its own buffers (gemm with
//! accumulate), and slots are reduced in index order at the end. Equal ranges keep two threads
//! equally busy at the default minibatch of 5 000 rows (dealt out as 512-row chunks, one thread
//! had 6 of the 10; `bench train`, docs/BENCHMARKS.md). The slot
//! count is a constant, not the thread count, so gradients are bit-identical for any number of
//! rayon threads (tested). The rollout forward pass is split the same way into fixed chunks of
//! [`FORWARD_CHUNK_ROWS`]. Measured on the 2-core machine (NOTES.md, and docs/PPO.md): 512-row
//! chunks spread over rayon workers beat letting `gemm` thread each product.

use nn::{clip_global_norm, Activation, Adam, Mlp, MlpWork, RunningNorm, HALF_LN_2PI};
use rayon::prelude::*;

/// Rows per gradient chunk.
pub const CHUNK_ROWS: usize = 512;
/// Fixed number of gradient accumulation slots (the most threads the update can use).
pub const SLOTS: usize = 8;
/// Rows per chunk of the rollout forward pass (500 envs → 2 chunks, one per core here).
pub const FORWARD_CHUNK_ROWS: usize = 256;

/// One minibatch, gathered into contiguous rows.
#[derive(Debug, Clone, Copy)]
pub struct Minibatch<'a> {
    /// Normalised observations (rows × obs_dim).
    pub obs: &'a [f32],
    /// Actions taken (rows × act_dim, unsquashed samples).
    pub actions: &'a [f32],
    /// Log-probabilities of the actions under the rollout policy (rows).
    pub old_log_prob: &'a [f32],
    /// Advantages (rows; already normalised if asked).
    pub advantages: &'a [f32],
    /// Value targets (rows).
    pub returns: &'a [f32],
}

/// Loss coefficients.
#[derive(Debug, Clone, Copy)]
pub struct LossCoefs {
    /// PPO ratio clip ε (`ppo.clip_range`).
    pub clip_range: f32,
    /// Weight of the value loss (`ppo.value_coef`).
    pub value_coef: f32,
    /// Weight of the entropy bonus (`ppo.entropy_coef`).
    pub entropy_coef: f32,
}

/// Minibatch means of the loss terms.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LossStats {
    /// Clipped surrogate policy loss (to be minimised).
    pub policy_loss: f64,
    /// Squared error of the value prediction, (V − R)².
    pub value_loss: f64,
    /// Entropy of the Gaussian policy [nats].
    pub entropy: f64,
    /// Approximate KL divergence from the rollout's policy, mean of `(r − 1) − ln r`.
    pub approx_kl: f64,
    /// Share of samples whose ratio was clipped [0, 1].
    pub clip_fraction: f64,
}

#[derive(Debug, Clone, Copy, Default)]
struct Sums {
    pg: f64,
    vf: f64,
    kl: f64,
    clipped: f64,
}

struct Slot {
    aw: MlpWork,
    cw: MlpWork,
    d_mu: Vec<f32>,
    d_v: Vec<f32>,
    g_actor: Vec<f32>,
    g_critic: Vec<f32>,
    g_log_std: Vec<f64>,
    sums: Sums,
    used: bool,
}

struct FwdSlot {
    aw: MlpWork,
    cw: MlpWork,
}

/// Actor, critic, log-std, their Adam states and the observation normaliser.
pub struct Learner {
    /// Policy mean network (observation → action mean).
    pub actor: Mlp,
    /// Value network (observation → return estimate).
    pub critic: Mlp,
    /// State-independent log standard deviation (ln action units).
    pub log_std: Vec<f32>,
    /// Adam state of the actor's parameters.
    pub adam_actor: Adam,
    /// Adam state of the critic's parameters.
    pub adam_critic: Adam,
    /// Adam state of the log standard deviations.
    pub adam_log_std: Adam,
    /// Running observation normaliser (shared by actor and critic).
    pub obs_norm: RunningNorm,
    /// Gradients of the last [`Learner::compute_gradients`]: actor parameters.
    pub grad_actor: Vec<f32>,
    /// Gradients of the critic's parameters.
    pub grad_critic: Vec<f32>,
    /// Gradients of the log standard deviations.
    pub grad_log_std: Vec<f32>,
    slots: Vec<Slot>,
    fwd: Vec<FwdSlot>,
}

impl Learner {
    /// Orthogonally initialised actor (gains √2 hidden, 0.01 output) and critic (√2, 1).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        obs_dim: usize,
        act_dim: usize,
        actor_hidden: &[usize],
        critic_hidden: &[usize],
        activation: Activation,
        log_std_init: f32,
        obs_clip: f32,
        rng: &mut impl rand::Rng,
    ) -> Result<Self, nn::NnError> {
        let sizes = |h: &[usize], out: usize| {
            let mut s = vec![obs_dim];
            s.extend_from_slice(h);
            s.push(out);
            s
        };
        let mut actor = Mlp::new(&sizes(actor_hidden, act_dim), activation)?;
        let mut critic = Mlp::new(&sizes(critic_hidden, 1), activation)?;
        let g = 2f64.sqrt();
        actor.init_orthogonal(g, 0.01, rng);
        critic.init_orthogonal(g, 1.0, rng);
        let slots = (0..SLOTS)
            .map(|_| Slot {
                aw: actor.work(CHUNK_ROWS),
                cw: critic.work(CHUNK_ROWS),
                d_mu: vec![0.0; CHUNK_ROWS * act_dim],
                d_v: vec![0.0; CHUNK_ROWS],
                g_actor: vec![0.0; actor.params.len()],
                g_critic: vec![0.0; critic.params.len()],
                g_log_std: vec![0.0; act_dim],
                sums: Sums::default(),
                used: false,
            })
            .collect();
        Ok(Self {
            adam_actor: Adam::new(actor.params.len()),
            adam_critic: Adam::new(critic.params.len()),
            adam_log_std: Adam::new(act_dim),
            grad_actor: vec![0.0; actor.params.len()],
            grad_critic: vec![0.0; critic.params.len()],
            grad_log_std: vec![0.0; act_dim],
            log_std: vec![log_std_init; act_dim],
            obs_norm: RunningNorm::new(obs_dim, obs_clip),
            actor,
            critic,
            slots,
            fwd: Vec::new(),
        })
    }

    /// Number of observation values.
    pub fn obs_dim(&self) -> usize {
        self.actor.in_dim()
    }
    /// Number of action values.
    pub fn act_dim(&self) -> usize {
        self.actor.out_dim()
    }

    /// Actor means (rows × act_dim) and critic values (rows) of normalised observations, in fixed
    /// chunks of [`FORWARD_CHUNK_ROWS`] across rayon workers.
    pub fn forward(&mut self, obs: &[f32], rows: usize, mean_out: &mut [f32], value_out: &mut [f32]) {
        let (od, ad) = (self.obs_dim(), self.act_dim());
        let chunks = rows.div_ceil(FORWARD_CHUNK_ROWS);
        while self.fwd.len() < chunks {
            self.fwd
                .push(FwdSlot { aw: self.actor.work(FORWARD_CHUNK_ROWS), cw: self.critic.work(FORWARD_CHUNK_ROWS) });
        }
        let (actor, critic) = (&self.actor, &self.critic);
        self.fwd[..chunks]
            .par_iter_mut()
            .zip(mean_out[..rows * ad].par_chunks_mut(FORWARD_CHUNK_ROWS * ad))
            .zip(value_out[..rows].par_chunks_mut(FORWARD_CHUNK_ROWS))
            .enumerate()
            .for_each(|(c, ((slot, mo), vo))| {
                let r0 = c * FORWARD_CHUNK_ROWS;
                let n = vo.len();
                let x = &obs[r0 * od..(r0 + n) * od];
                mo.copy_from_slice(actor.forward(x, n, &mut slot.aw));
                vo.copy_from_slice(critic.forward(x, n, &mut slot.cw));
            });
    }

    /// PPO loss gradients of one minibatch into `grad_*` (see the module docs for the order of
    /// summation). Loss = −mean(min(r·A, clip(r, 1±ε)·A)) + c_v·mean((V − R)²) − c_e·H, with
    /// r = exp(log π(a|s) − log π_old(a|s)).
    pub fn compute_gradients(&mut self, mb: Minibatch<'_>, coefs: LossCoefs) -> LossStats {
        let (od, ad) = (self.obs_dim(), self.act_dim());
        let rows = mb.returns.len();
        let inv_m = 1.0 / rows.max(1) as f32;
        let (actor, critic) = (&self.actor, &self.critic);
        let log_std = &self.log_std;
        let inv_std: Vec<f32> = log_std.iter().map(|l| (-l).exp()).collect();
        let log_norm: f32 = log_std.iter().map(|l| l + HALF_LN_2PI).sum();
        self.slots.par_iter_mut().enumerate().for_each(|(s, slot)| {
            slot.used = false;
            slot.sums = Sums::default();
            slot.g_log_std.iter_mut().for_each(|g| *g = 0.0);
            let (lo, hi) = (s * rows / SLOTS, (s + 1) * rows / SLOTS);
            let chunks = (hi - lo).div_ceil(CHUNK_ROWS);
            for c in 0..chunks {
                let r0 = lo + c * (hi - lo) / chunks;
                let n = lo + (c + 1) * (hi - lo) / chunks - r0;
                let x = &mb.obs[r0 * od..(r0 + n) * od];
                let mu = actor.forward(x, n, &mut slot.aw);
                let v = critic.forward(x, n, &mut slot.cw);
                for i in 0..n {
                    let r = r0 + i;
                    let a = &mb.actions[r * ad..(r + 1) * ad];
                    let mut q = 0.0f32;
                    for j in 0..ad {
                        let z = (a[j] - mu[i * ad + j]) * inv_std[j];
                        q += z * z;
                    }
                    let logp = -0.5 * q - log_norm;
                    let ratio = (logp - mb.old_log_prob[r]).exp();
                    let adv = mb.advantages[r];
                    let s1 = ratio * adv;
                    let s2 = ratio.clamp(1.0 - coefs.clip_range, 1.0 + coefs.clip_range) * adv;
                    let g_logp = if s1 <= s2 { -adv * ratio * inv_m } else { 0.0 };
                    for j in 0..ad {
                        let z = (a[j] - mu[i * ad + j]) * inv_std[j];
                        slot.d_mu[i * ad + j] = g_logp * z * inv_std[j];
                        slot.g_log_std[j] += (g_logp * (z * z - 1.0)) as f64;
                    }
                    let e = v[i] - mb.returns[r];
                    slot.d_v[i] = coefs.value_coef * 2.0 * e * inv_m;
                    slot.sums.pg += -(s1.min(s2)) as f64;
                    slot.sums.vf += (e * e) as f64;
                    slot.sums.kl += ((ratio - 1.0) - ratio.ln()) as f64;
                    slot.sums.clipped += ((ratio - 1.0).abs() > coefs.clip_range) as u8 as f64;
                }
                let acc = slot.used;
                actor.backward(x, n, &mut slot.aw, &slot.d_mu[..n * ad], &mut slot.g_actor, acc);
                critic.backward(x, n, &mut slot.cw, &slot.d_v[..n], &mut slot.g_critic, acc);
                slot.used = true;
            }
        });
        // Reduce in slot order (fixed), whatever thread ran each slot.
        let mut sums = Sums::default();
        let mut g_ls = vec![0.0f64; ad];
        self.grad_actor.fill(0.0);
        self.grad_critic.fill(0.0);
        for slot in self.slots.iter().filter(|s| s.used) {
            add_into(&mut self.grad_actor, &slot.g_actor);
            add_into(&mut self.grad_critic, &slot.g_critic);
            for (a, b) in g_ls.iter_mut().zip(&slot.g_log_std) {
                *a += b;
            }
            sums.pg += slot.sums.pg;
            sums.vf += slot.sums.vf;
            sums.kl += slot.sums.kl;
            sums.clipped += slot.sums.clipped;
        }
        // Entropy H = Σ_j (log_std_j + ½ ln 2πe): ∂(−c_e H)/∂log_std_j = −c_e.
        for (g, a) in self.grad_log_std.iter_mut().zip(&g_ls) {
            *g = (*a - coefs.entropy_coef as f64) as f32;
        }
        let m = rows.max(1) as f64;
        LossStats {
            policy_loss: sums.pg / m,
            value_loss: sums.vf / m,
            entropy: nn::gaussian_entropy(&self.log_std) as f64,
            approx_kl: sums.kl / m,
            clip_fraction: sums.clipped / m,
        }
    }

    /// Clips the gradient norm to `max_grad_norm` (0 = off) separately for the policy (actor and
    /// log-std) and for the critic, then takes one Adam step with learning rate `lr`. Returns the
    /// global norm of all gradients before clipping.
    ///
    /// Separate clipping: with one global norm, a critic far from its targets (returns in the
    /// thousands early in the quadrotor task) has gradients orders of magnitude larger than the
    /// actor's, and the shared clip then shrinks every actor step to nothing.
    pub fn apply_gradients(&mut self, lr: f32, max_grad_norm: f64) -> f64 {
        let pn = clip_global_norm(&mut [&mut self.grad_actor, &mut self.grad_log_std], max_grad_norm);
        let cn = clip_global_norm(&mut [&mut self.grad_critic], max_grad_norm);
        let norm = (pn * pn + cn * cn).sqrt();
        self.adam_actor.step(&mut self.actor.params, &self.grad_actor, lr);
        self.adam_critic.step(&mut self.critic.params, &self.grad_critic, lr);
        self.adam_log_std.step(&mut self.log_std, &self.grad_log_std, lr);
        norm
    }

    /// Clamps every log standard deviation to `[min, max]` (the `ppo.log_std_min` floor and
    /// `ppo.log_std_max` ceiling; applied after each gradient step).
    pub fn clamp_log_std(&mut self, min: f32, max: f32) {
        for l in &mut self.log_std {
            *l = l.clamp(min, max);
        }
    }

    /// The current policy as a saveable artefact.
    pub fn policy(&self) -> nn::GaussianPolicy {
        nn::GaussianPolicy { actor: self.actor.clone(), log_std: self.log_std.clone(), obs_norm: self.obs_norm.clone() }
    }
}

fn add_into(dst: &mut [f32], src: &[f32]) {
    for (d, s) in dst.iter_mut().zip(src) {
        *d += s;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_distr::StandardNormal;
    use rand_pcg::Pcg64Mcg;

    struct Data {
        obs: Vec<f32>,
        act: Vec<f32>,
        old: Vec<f32>,
        adv: Vec<f32>,
        ret: Vec<f32>,
    }

    fn data(rows: usize, od: usize, ad: usize, seed: u64) -> Data {
        let mut r = Pcg64Mcg::seed_from_u64(seed);
        let mut g = |n: usize, s: f32| (0..n).map(|_| s * r.sample::<f32, _>(StandardNormal)).collect::<Vec<f32>>();
        Data {
            obs: g(rows * od, 1.0),
            act: g(rows * ad, 1.0),
            old: g(rows, 0.3).iter().map(|x| x - 4.0).collect(),
            adv: g(rows, 1.0),
            ret: g(rows, 1.0),
        }
    }

    fn mb(d: &Data) -> Minibatch<'_> {
        Minibatch { obs: &d.obs, actions: &d.act, old_log_prob: &d.old, advantages: &d.adv, returns: &d.ret }
    }

    fn learner(od: usize, ad: usize, h: usize) -> Learner {
        let mut rng = Pcg64Mcg::seed_from_u64(5);
        let mut l = Learner::new(od, ad, &[h, h], &[h, h], Activation::Tanh, -0.3, 10.0, &mut rng).unwrap();
        // A larger actor output gain, so ratios move away from the old policy and clipping engages.
        l.actor.params.iter_mut().for_each(|p| *p *= 1.5);
        l
    }

    const COEFS: LossCoefs = LossCoefs { clip_range: 0.2, value_coef: 0.5, entropy_coef: 0.01 };

    fn total_loss(l: &mut Learner, d: &Data) -> f64 {
        let s = l.compute_gradients(mb(d), COEFS);
        s.policy_loss + COEFS.value_coef as f64 * s.value_loss - COEFS.entropy_coef as f64 * s.entropy
    }

    #[test]
    fn loss_gradient_matches_finite_differences() {
        let (od, ad) = (4, 2);
        let d = data(37, od, ad, 2);
        let mut l = learner(od, ad, 8);
        // Old log-probs near the current ones, so ratios straddle the clip range.
        let rows = 37;
        let mut mu = vec![0.0; rows * ad];
        let mut v = vec![0.0; rows];
        l.forward(&d.obs, rows, &mut mu, &mut v);
        let mut d = d;
        for r in 0..rows {
            let lp = nn::gaussian_log_prob(&mu[r * ad..(r + 1) * ad], &l.log_std, &d.act[r * ad..(r + 1) * ad]);
            d.old[r] = lp + 0.3 * ((r as f32 * 1.7).sin());
        }
        total_loss(&mut l, &d);
        let (ga, gc, gl) = (l.grad_actor.clone(), l.grad_critic.clone(), l.grad_log_std.clone());
        let eps = 1e-3f32;
        let mut checked = 0;
        fn param(l: &mut Learner, which: usize, i: usize) -> &mut f32 {
            match which {
                0 => &mut l.actor.params[i],
                1 => &mut l.critic.params[i],
                _ => &mut l.log_std[i],
            }
        }
        let mut fd_check = |l: &mut Learner, which: usize, i: usize, analytic: f32| {
            let orig = *param(l, which, i);
            *param(l, which, i) = orig + eps;
            let lp = total_loss(l, &d);
            *param(l, which, i) = orig - eps;
            let lm = total_loss(l, &d);
            *param(l, which, i) = orig;
            let fd = (lp - lm) / (2.0 * eps as f64);
            let err = (fd - analytic as f64).abs();
            assert!(err < 2e-3 * (1.0 + fd.abs()) + 2e-4, "param {which}/{i}: fd {fd} vs analytic {analytic}");
            checked += 1;
        };
        for i in (0..ga.len()).step_by(7) {
            fd_check(&mut l, 0, i, ga[i]);
        }
        for i in (0..gc.len()).step_by(11) {
            fd_check(&mut l, 1, i, gc[i]);
        }
        for i in 0..gl.len() {
            fd_check(&mut l, 2, i, gl[i]);
        }
        assert!(checked > 20);
    }

    #[test]
    fn gradients_identical_for_any_thread_count() {
        let (od, ad) = (6, 3);
        let rows = 3000; // 6 chunks, last partial
        let d = data(rows, od, ad, 9);
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| {
                let mut l = learner(od, ad, 32);
                let s = l.compute_gradients(mb(&d), COEFS);
                let mut mu = vec![0.0; 500 * ad];
                let mut v = vec![0.0; 500];
                l.forward(&d.obs[..500 * od], 500, &mut mu, &mut v);
                (l.grad_actor, l.grad_critic, l.grad_log_std, s, mu, v)
            })
        };
        let a = run(1);
        let b = run(2);
        let c = run(3);
        assert!(a.0.iter().any(|g| *g != 0.0));
        assert_eq!(a.0, b.0);
        assert_eq!(a.1, b.1);
        assert_eq!(a.2, b.2);
        assert_eq!(a.3, b.3);
        assert_eq!(a.4, b.4);
        assert_eq!(a.5, b.5);
        assert_eq!(a.0, c.0);
    }
}

#[cfg(test)]
mod cpu_time_bench {
    //! `cargo test -p ppo --release -- --ignored cpu_time --nocapture`: update throughput per
    //! CPU-second of this process (meaningful on a contended machine, where wall time is not).
    use super::*;
    use rand::SeedableRng;
    use rand_pcg::Pcg64Mcg;

    fn cpu_s() -> f64 {
        let s = std::fs::read_to_string("/proc/self/stat").unwrap();
        let rest = &s[s.rfind(')').unwrap() + 2..];
        let f: Vec<&str> = rest.split(' ').collect();
        // fields 14, 15 of the full line = utime, stime (clock ticks, 100 Hz)
        (f[11].parse::<f64>().unwrap() + f[12].parse::<f64>().unwrap()) / 100.0
    }

    #[test]
    #[ignore]
    fn cpu_time() {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        pool.install(|| {
            let mut rng = Pcg64Mcg::seed_from_u64(5);
            let mut l = Learner::new(23, 4, &[256, 256], &[256, 256], Activation::Relu, -0.5, 10.0, &mut rng).unwrap();
            let m = 4096;
            let obs: Vec<f32> = (0..m * 23).map(|i| ((i * 7919 % 1000) as f32) / 500.0 - 1.0).collect();
            let act: Vec<f32> = (0..m * 4).map(|i| ((i * 104729 % 1000) as f32) / 500.0 - 1.0).collect();
            let lp = vec![-3.0f32; m];
            let adv: Vec<f32> = (0..m).map(|i| ((i * 31 % 100) as f32) / 50.0 - 1.0).collect();
            let mb = Minibatch { obs: &obs, actions: &act, old_log_prob: &lp, advantages: &adv, returns: &adv };
            let c = LossCoefs { clip_range: 0.2, value_coef: 0.5, entropy_coef: 0.0 };
            l.compute_gradients(mb, c);
            let (c0, t0) = (cpu_s(), std::time::Instant::now());
            let reps = 20;
            for _ in 0..reps {
                l.compute_gradients(mb, c);
                l.apply_gradients(1e-5, 0.5);
            }
            let (cpu, wall) = (cpu_s() - c0, t0.elapsed().as_secs_f64());
            eprintln!(
                "update: {:.0} samples per CPU-s, {:.0} per wall-s",
                (reps * m) as f64 / cpu,
                (reps * m) as f64 / wall
            );
            let mut mu = vec![0.0; 500 * 4];
            let mut v = vec![0.0; 500];
            let (c0, t0) = (cpu_s(), std::time::Instant::now());
            for _ in 0..200 {
                l.forward(&obs[..500 * 23], 500, &mut mu, &mut v);
            }
            let (cpu, wall) = (cpu_s() - c0, t0.elapsed().as_secs_f64());
            eprintln!("forward500: {:.0} calls per CPU-s, {:.0} per wall-s", 200.0 / cpu, 200.0 / wall);
        });
    }

    #[test]
    fn log_std_floor_raises_only_what_is_below() {
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(3);
        let mut l = Learner::new(3, 4, &[8], &[8], Activation::Tanh, -0.5, 10.0, &mut rng).unwrap();
        l.log_std = vec![-5.0, -2.3, 0.4, -2.31];
        l.clamp_log_std(-2.3, 20.0);
        assert_eq!(l.log_std, vec![-2.3, -2.3, 0.4, -2.3]);
    }

    #[test]
    fn log_std_ceiling_lowers_only_what_is_above() {
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(3);
        let mut l = Learner::new(3, 4, &[8], &[8], Activation::Tanh, -0.5, 10.0, &mut rng).unwrap();
        l.log_std = vec![-5.0, -2.9, -1.5, -3.0];
        l.clamp_log_std(-20.0, -3.0);
        assert_eq!(l.log_std, vec![-5.0, -3.0, -3.0, -3.0]);
    }
}
