//! The PPO training loop, run directory, metrics, plots, progress display and checkpoints.
//!
//! Run directory layout:
//! - `config.resolved.toml`: the resolved configuration tree (text given by the caller).
//! - `metrics.csv`: one row per iteration, columns [`METRIC_COLUMNS`] then the environment's metrics.
//! - `checkpoint.safetensors`: everything needed to continue bit for bit (written atomically).
//! - `policy.safetensors`: the policy artefact (see `nn::GaussianPolicy`), written with each checkpoint.
//! - `curves.png`: the main learning curves, redrawn every `plot_every_iters` iterations.
//! - `snapshots/policy_<env steps>.safetensors`: a kept copy of the policy every
//!   `snapshot_every_iters` iterations (0 = none).
//!
//! Determinism: all random draws come from one `Pcg64Mcg` seeded from `ppo.seed` (action noise in
//! env order, minibatch shuffles), and the network maths is thread-count independent (see
//! [`crate::learner`]), so a run is reproducible bit for bit and a resumed run equals a straight one.

use crate::gae::compute_gae;
use crate::learner::{Learner, LossCoefs, Minibatch};
use crate::{PpoConfig, PpoError, StepBuffers, VecEnv};
use nn::io::{TensorReader, TensorWriter};
use nn::NnConfig;
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_pcg::Pcg64Mcg;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// Fixed leading columns of `metrics.csv` (environment metrics follow, in the order it reports them).
pub const METRIC_COLUMNS: [&str; 17] = [
    "iteration",
    "env_steps",
    "wall_time_s",
    "sps",
    "episodes",
    "ep_return_mean",
    "ep_length_mean",
    "policy_loss",
    "value_loss",
    "entropy",
    "approx_kl",
    "clip_fraction",
    "explained_variance",
    "learning_rate",
    "grad_norm",
    "epochs_done",
    "update_time_s",
];

/// File names inside a run directory.
pub const CHECKPOINT_FILE: &str = "checkpoint.safetensors";
pub const POLICY_FILE: &str = "policy.safetensors";
/// Directory of the periodic policy snapshots inside a run directory.
pub const SNAPSHOT_DIR: &str = "snapshots";
pub const METRICS_FILE: &str = "metrics.csv";
pub const CONFIG_FILE: &str = "config.resolved.toml";
pub const PLOT_FILE: &str = "curves.png";

/// The metrics of one iteration.
#[derive(Debug, Clone, PartialEq)]
pub struct IterationRecord {
    /// Values of [`METRIC_COLUMNS`], in order.
    pub values: Vec<f64>,
    /// The environment's metrics.
    pub env_metrics: Vec<(String, f64)>,
}

impl IterationRecord {
    /// The value of a fixed column by name.
    pub fn get(&self, column: &str) -> Option<f64> {
        METRIC_COLUMNS
            .iter()
            .position(|c| *c == column)
            .map(|i| self.values[i])
            .or_else(|| self.env_metrics.iter().find(|(n, _)| n == column).map(|(_, v)| *v))
    }
}

/// How a call to [`Trainer::run`] ended.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSummary {
    pub iterations: u64,
    pub env_steps: u64,
    /// True when the stop flag (Ctrl-C) ended the run early (a checkpoint was written).
    pub stopped: bool,
    pub last: Option<IterationRecord>,
}

/// PPO trainer over any [`VecEnv`].
pub struct Trainer {
    cfg: PpoConfig,
    nn_cfg: NnConfig,
    config_toml: String,
    env: Box<dyn VecEnv>,
    run_dir: PathBuf,
    pub learner: Learner,
    rng: Pcg64Mcg,
    iteration: u64,
    env_steps: u64,
    wall_time_s: f64,
    obs: Vec<f32>,
    ep_return: Vec<f64>,
    ep_length: Vec<u64>,
    step: StepBuffers,
    buf: Rollout,
    stop: Option<Arc<AtomicBool>>,
    /// Stop (with a checkpoint) once `env_steps` reaches this, whatever `total_env_steps` says.
    pause_at_env_steps: Option<u64>,
    quiet: bool,
    env_metric_names: Option<Vec<String>>,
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

fn io_err(path: &Path, e: impl std::fmt::Display) -> PpoError {
    PpoError::Io(format!("{}: {e}", path.display()))
}

impl Trainer {
    /// A fresh run in `run_dir` (created; an existing checkpoint there is an error — use
    /// [`Trainer::resume`]). `config_toml` is the resolved configuration, written as
    /// `config.resolved.toml` and stored in every checkpoint.
    pub fn new(
        cfg: PpoConfig,
        nn_cfg: NnConfig,
        env: Box<dyn VecEnv>,
        run_dir: &Path,
        config_toml: &str,
    ) -> Result<Self, PpoError> {
        // Validation, the learner's initialisation and the buffers are shared with `resume`.
        let mut t = Self::skeleton(cfg, nn_cfg, env, run_dir, config_toml)?;
        if run_dir.join(CHECKPOINT_FILE).exists() {
            return Err(PpoError::Config(format!(
                "{} already holds a run (use --resume to continue it, or another --out)",
                run_dir.display()
            )));
        }
        std::fs::create_dir_all(run_dir).map_err(|e| io_err(run_dir, e))?;
        let cfg_path = run_dir.join(CONFIG_FILE);
        std::fs::write(&cfg_path, config_toml).map_err(|e| io_err(&cfg_path, e))?;
        let _ = std::fs::remove_file(run_dir.join(METRICS_FILE));
        t.env.reset_all(&mut t.obs);
        Ok(t)
    }

    /// The resolved configuration text stored in `run_dir`'s checkpoint (to rebuild the
    /// environment before [`Trainer::resume`]).
    pub fn checkpoint_config(run_dir: &Path) -> Result<String, PpoError> {
        let r = TensorReader::open(&run_dir.join(CHECKPOINT_FILE))?;
        Ok(r.meta("config_toml")?)
    }

    /// Continues the run in `run_dir` from its checkpoint; `env` must be built from the same
    /// configuration (its state is restored from the checkpoint).
    pub fn resume(run_dir: &Path, env: Box<dyn VecEnv>) -> Result<Self, PpoError> {
        Self::resume_amended(run_dir, env, None)
    }

    /// [`Trainer::resume`] with an amended configuration: `amended = (ppo config, resolved config
    /// text)` replaces the stored ones from here on (learning-rate schedule, σ floor, epochs, ...;
    /// the new text is written to `config.resolved.toml` and stored in later checkpoints). What the
    /// checkpoint's tensors are shaped by cannot change: `ppo.num_envs` is refused here, and the
    /// network (the stored `nn` config is kept) is checked by the tensor lengths. Without an
    /// amendment the run continues bit for bit as if never stopped.
    pub fn resume_amended(
        run_dir: &Path,
        env: Box<dyn VecEnv>,
        amended: Option<(PpoConfig, String)>,
    ) -> Result<Self, PpoError> {
        let path = run_dir.join(CHECKPOINT_FILE);
        let r = TensorReader::open(&path)?;
        let json = |k: &str| -> Result<String, PpoError> { Ok(r.meta(k)?) };
        let bad = |e: serde_json::Error| PpoError::Checkpoint(format!("{}: {e}", path.display()));
        let mut cfg: PpoConfig = serde_json::from_str(&json("ppo_config")?).map_err(bad)?;
        let nn_cfg: NnConfig = serde_json::from_str(&json("nn_config")?).map_err(bad)?;
        let mut config_toml = json("config_toml")?;
        let mut amend = false;
        if let Some((new_cfg, new_toml)) = amended {
            if new_cfg.num_envs != cfg.num_envs {
                return Err(PpoError::Config(format!(
                    "ppo.num_envs cannot change on resume (the checkpoint has {}, the amendment {})",
                    cfg.num_envs, new_cfg.num_envs
                )));
            }
            cfg = new_cfg;
            config_toml = new_toml;
            amend = true;
        }
        // Build a trainer skeleton without touching the run directory's files.
        let mut t = Self::skeleton(cfg, nn_cfg, env, run_dir, &config_toml)?;
        let len_check = |name: &str, got: usize, want: usize| {
            if got == want {
                Ok(())
            } else {
                Err(PpoError::Checkpoint(format!("{name}: length {got}, expected {want}")))
            }
        };
        let l = &mut t.learner;
        for (name, dst) in [
            ("actor", &mut l.actor.params),
            ("critic", &mut l.critic.params),
            ("log_std", &mut l.log_std),
            ("adam_actor.m", &mut l.adam_actor.m),
            ("adam_actor.v", &mut l.adam_actor.v),
            ("adam_critic.m", &mut l.adam_critic.m),
            ("adam_critic.v", &mut l.adam_critic.v),
            ("adam_log_std.m", &mut l.adam_log_std.m),
            ("adam_log_std.v", &mut l.adam_log_std.v),
            ("obs", &mut t.obs),
        ] {
            let (_, v) = r.f32(name)?;
            len_check(name, v.len(), dst.len())?;
            dst.copy_from_slice(&v);
        }
        let mean = r.f64("obs_norm.mean")?;
        let var = r.f64("obs_norm.var")?;
        len_check("obs_norm.mean", mean.len(), l.obs_norm.mean.len())?;
        len_check("obs_norm.var", var.len(), l.obs_norm.var.len())?;
        l.obs_norm.mean = mean;
        l.obs_norm.var = var;
        let scalars = r.f64("scalars")?; // [obs_norm.count, wall_time_s]
        len_check("scalars", scalars.len(), 2)?;
        l.obs_norm.count = scalars[0];
        t.wall_time_s = scalars[1];
        let counters = r.u64("counters")?; // [iteration, env_steps, adam t ×3]
        len_check("counters", counters.len(), 5)?;
        t.iteration = counters[0];
        t.env_steps = counters[1];
        l.adam_actor.t = counters[2];
        l.adam_critic.t = counters[3];
        l.adam_log_std.t = counters[4];
        let ep_ret = r.f64("ep_return")?;
        let ep_len = r.u64("ep_length")?;
        len_check("ep_return", ep_ret.len(), t.ep_return.len())?;
        len_check("ep_length", ep_len.len(), t.ep_length.len())?;
        t.ep_return = ep_ret;
        t.ep_length = ep_len;
        t.rng = serde_json::from_str(&json("rng")?).map_err(bad)?;
        let names: Vec<String> = serde_json::from_str(&json("env_metric_names")?).map_err(bad)?;
        t.env_metric_names = if names.is_empty() && t.iteration == 0 { None } else { Some(names) };
        t.env.load_state(&r.u8("env_state")?).map_err(|e| PpoError::Checkpoint(format!("environment state: {e}")))?;
        // Drop metric rows past the checkpoint (they will be recomputed identically).
        t.truncate_metrics()?;
        if amend {
            // Only now that the amended config validated and the checkpoint loaded.
            let cfg_path = run_dir.join(CONFIG_FILE);
            std::fs::write(&cfg_path, &t.config_toml).map_err(|e| io_err(&cfg_path, e))?;
        }
        Ok(t)
    }

    fn skeleton(
        cfg: PpoConfig,
        nn_cfg: NnConfig,
        env: Box<dyn VecEnv>,
        run_dir: &Path,
        config_toml: &str,
    ) -> Result<Self, PpoError> {
        cfg.validate()?;
        nn_cfg.validate()?;
        if env.num_envs() != cfg.num_envs {
            return Err(PpoError::Config(format!(
                "ppo.num_envs is {} but the environment has {} envs",
                cfg.num_envs,
                env.num_envs()
            )));
        }
        let (od, ad, n) = (env.obs_dim(), env.act_dim(), cfg.num_envs);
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
            cfg,
            nn_cfg,
            config_toml: config_toml.to_string(),
            env,
            run_dir: run_dir.to_path_buf(),
            learner,
            rng,
            iteration: 0,
            env_steps: 0,
            wall_time_s: 0.0,
            obs: vec![0.0; n * od],
            ep_return: vec![0.0; n],
            ep_length: vec![0; n],
            stop: None,
            pause_at_env_steps: None,
            quiet: false,
            env_metric_names: None,
        })
    }

    /// A flag that, once set (e.g. by a Ctrl-C handler), ends [`Trainer::run`] after the current
    /// iteration with a checkpoint.
    pub fn set_stop_flag(&mut self, flag: Arc<AtomicBool>) {
        self.stop = Some(flag);
    }

    /// Ends [`Trainer::run`] with a checkpoint (a resumable stop, as with the stop flag) once the
    /// run has at least `env_steps` environment steps. The learning-rate schedule still runs to
    /// `ppo.total_env_steps`, so a run paused at N steps is the first N steps of the full run (e.g. a
    /// curriculum ablation trained for as many steps as the main run).
    pub fn set_pause_at(&mut self, env_steps: Option<u64>) {
        self.pause_at_env_steps = env_steps;
    }

    /// Suppresses the progress bar / progress lines.
    pub fn set_quiet(&mut self, quiet: bool) {
        self.quiet = quiet;
    }

    pub fn iteration(&self) -> u64 {
        self.iteration
    }
    pub fn env_steps(&self) -> u64 {
        self.env_steps
    }
    pub fn config(&self) -> &PpoConfig {
        &self.cfg
    }
    pub fn run_dir(&self) -> &Path {
        &self.run_dir
    }

    fn done(&self) -> bool {
        self.env_steps >= self.cfg.total_env_steps
    }

    /// Trains until `total_env_steps` (or the stop flag), checkpointing every
    /// `checkpoint_every_iters` iterations and at the end.
    pub fn run(&mut self) -> Result<RunSummary, PpoError> {
        let tty = std::io::stderr().is_terminal() && !self.quiet;
        let bar = if tty {
            let pb = indicatif::ProgressBar::new(self.cfg.total_env_steps);
            pb.set_style(
                indicatif::ProgressStyle::with_template(
                    "{bar:30.cyan/blue} {human_pos}/{human_len} steps  {msg}  ETA {eta}",
                )
                .expect("valid template"),
            );
            pb.set_position(self.env_steps);
            Some(pb)
        } else {
            None
        };
        let mut last = None;
        let mut stopped = false;
        if self.pause_at_env_steps.is_some_and(|n| self.env_steps >= n) && !self.done() {
            stopped = true;
        }
        while !self.done() && !stopped {
            let rec = self.train_iteration()?;
            let line = progress_line(&rec, self.cfg.total_env_steps);
            match &bar {
                Some(pb) => {
                    pb.set_position(self.env_steps);
                    pb.set_message(line);
                }
                None if !self.quiet => eprintln!("{line}"),
                None => {}
            }
            last = Some(rec);
            let stop_now = self.stop.as_ref().is_some_and(|f| f.load(Ordering::SeqCst))
                || self.pause_at_env_steps.is_some_and(|n| self.env_steps >= n);
            if self.iteration % self.cfg.checkpoint_every_iters == 0 || self.done() || stop_now {
                self.save_checkpoint()?;
            }
            let snap = self.cfg.snapshot_every_iters;
            if snap > 0 && self.iteration % snap == 0 {
                self.save_snapshot()?;
            }
            if self.cfg.plot_every_iters > 0 && self.iteration % self.cfg.plot_every_iters == 0 {
                self.plot()?;
            }
            if stop_now {
                stopped = true;
                break;
            }
        }
        if let Some(pb) = bar {
            pb.finish();
        }
        if last.is_some() {
            self.plot()?;
        }
        Ok(RunSummary { iterations: self.iteration, env_steps: self.env_steps, stopped, last })
    }

    /// One iteration: a rollout of `rollout_steps` per env, GAE, `epochs` passes of minibatch
    /// updates; appends one row to `metrics.csv`.
    pub fn train_iteration(&mut self) -> Result<IterationRecord, PpoError> {
        let t_start = Instant::now();
        let (n, od, ad, steps) =
            (self.cfg.num_envs, self.learner.obs_dim(), self.learner.act_dim(), self.cfg.rollout_steps);
        let gamma = self.cfg.gamma;
        let mut finished_returns = Vec::new();
        let mut finished_lengths = Vec::new();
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
            self.env.step(acts, &mut self.step);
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
                    finished_returns.push(self.ep_return[e]);
                    finished_lengths.push(self.ep_length[e] as f64);
                    self.ep_return[e] = 0.0;
                    self.ep_length[e] = 0;
                }
            }
            for (k, &e) in trunc.iter().enumerate() {
                b.rewards[s0 + e] += (gamma * b.trunc_values[k] as f64) as f32;
            }
            self.obs.copy_from_slice(&st.obs);
        }
        // Values of the observations after the last step.
        {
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
                gamma,
                self.cfg.gae_lambda,
                &mut b.advantages,
                &mut b.returns,
            );
        }
        let t_update = Instant::now();
        let lr = self.cfg.learning_rate(self.env_steps) as f32;
        let (stats, epochs_done, grad_norm) = self.update(lr);
        let update_time_s = t_update.elapsed().as_secs_f64();
        let ev = explained_variance(&self.buf.values, &self.buf.returns);
        self.env_steps += (n * steps) as u64;
        self.iteration += 1;
        let dt = t_start.elapsed().as_secs_f64();
        self.wall_time_s += dt;
        let mean = |v: &[f64]| if v.is_empty() { f64::NAN } else { v.iter().sum::<f64>() / v.len() as f64 };
        let values = vec![
            self.iteration as f64,
            self.env_steps as f64,
            self.wall_time_s,
            (n * steps) as f64 / dt.max(1e-9),
            finished_returns.len() as f64,
            mean(&finished_returns),
            mean(&finished_lengths),
            stats.policy_loss,
            stats.value_loss,
            stats.entropy,
            stats.approx_kl,
            stats.clip_fraction,
            ev,
            lr as f64,
            grad_norm,
            epochs_done as f64,
            update_time_s,
        ];
        let env_metrics = self.env.take_metrics();
        let rec = IterationRecord { values, env_metrics };
        self.append_metrics(&rec)?;
        Ok(rec)
    }

    /// Minibatch epochs; returns mean loss statistics, epochs completed and the mean gradient norm.
    fn update(&mut self, lr: f32) -> (crate::learner::LossStats, usize, f64) {
        let (od, ad) = (self.learner.obs_dim(), self.learner.act_dim());
        let total = self.buf.returns.len();
        let mb_size = self.cfg.minibatch_size.min(total);
        let coefs = LossCoefs {
            clip_range: self.cfg.clip_range as f32,
            value_coef: self.cfg.value_coef as f32,
            entropy_coef: self.cfg.entropy_coef as f32,
        };
        let mut acc = crate::learner::LossStats::default();
        let mut count = 0usize;
        let mut norm_sum = 0.0;
        let mut epochs_done = 0;
        'epochs: for _ in 0..self.cfg.epochs {
            // Fisher–Yates shuffle of the identity from the trainer's RNG (starting from the identity
            // each epoch, so the order depends on nothing but the RNG state — resumable).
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

    fn append_metrics(&mut self, rec: &IterationRecord) -> Result<(), PpoError> {
        use std::io::Write;
        let path = self.run_dir.join(METRICS_FILE);
        let names: Vec<String> = rec.env_metrics.iter().map(|(n, _)| n.clone()).collect();
        let write_header = !path.exists();
        match &self.env_metric_names {
            None => self.env_metric_names = Some(names.clone()),
            Some(prev) if *prev != names => {
                return Err(PpoError::Config(format!(
                    "the environment changed its metric names from {prev:?} to {names:?} (they must be a stable set)"
                )))
            }
            _ => {}
        }
        let mut f = std::fs::OpenOptions::new().create(true).append(true).open(&path).map_err(|e| io_err(&path, e))?;
        let mut s = String::new();
        if write_header {
            let mut cols: Vec<String> = METRIC_COLUMNS.iter().map(|c| c.to_string()).collect();
            cols.extend(names);
            s.push_str(&cols.join(","));
            s.push('\n');
        }
        let vals: Vec<String> =
            rec.values.iter().chain(rec.env_metrics.iter().map(|(_, v)| v)).map(|v| format!("{v}")).collect();
        s.push_str(&vals.join(","));
        s.push('\n');
        f.write_all(s.as_bytes()).map_err(|e| io_err(&path, e))
    }

    fn truncate_metrics(&self) -> Result<(), PpoError> {
        let path = self.run_dir.join(METRICS_FILE);
        let Ok(text) = std::fs::read_to_string(&path) else { return Ok(()) };
        let mut out = String::new();
        for (i, line) in text.lines().enumerate() {
            let keep = i == 0
                || line
                    .split(',')
                    .next()
                    .and_then(|v| v.parse::<f64>().ok())
                    .is_some_and(|it| it <= self.iteration as f64);
            if keep {
                out.push_str(line);
                out.push('\n');
            }
        }
        nn::io::write_atomic(&path, out.as_bytes())?;
        Ok(())
    }

    /// Writes `checkpoint.safetensors` and `policy.safetensors` atomically.
    pub fn save_checkpoint(&self) -> Result<(), PpoError> {
        let l = &self.learner;
        let mut w = TensorWriter::new();
        let flat = |w: &mut TensorWriter, name: &str, v: &[f32]| w.f32(name, &[v.len()], v);
        flat(&mut w, "actor", &l.actor.params);
        flat(&mut w, "critic", &l.critic.params);
        flat(&mut w, "log_std", &l.log_std);
        flat(&mut w, "adam_actor.m", &l.adam_actor.m);
        flat(&mut w, "adam_actor.v", &l.adam_actor.v);
        flat(&mut w, "adam_critic.m", &l.adam_critic.m);
        flat(&mut w, "adam_critic.v", &l.adam_critic.v);
        flat(&mut w, "adam_log_std.m", &l.adam_log_std.m);
        flat(&mut w, "adam_log_std.v", &l.adam_log_std.v);
        flat(&mut w, "obs", &self.obs);
        w.f64("obs_norm.mean", &l.obs_norm.mean);
        w.f64("obs_norm.var", &l.obs_norm.var);
        w.f64("scalars", &[l.obs_norm.count, self.wall_time_s]);
        w.u64("counters", &[self.iteration, self.env_steps, l.adam_actor.t, l.adam_critic.t, l.adam_log_std.t]);
        w.f64("ep_return", &self.ep_return);
        w.u64("ep_length", &self.ep_length);
        w.u8("env_state", &self.env.save_state());
        let js = |v: &dyn erased::Ser| v.json();
        w.metadata.insert("ppo_config".into(), js(&self.cfg));
        w.metadata.insert("nn_config".into(), js(&self.nn_cfg));
        w.metadata.insert("rng".into(), js(&self.rng));
        w.metadata.insert("env_metric_names".into(), js(&self.env_metric_names.clone().unwrap_or_default()));
        w.metadata.insert("config_toml".into(), self.config_toml.clone());
        w.write(&self.run_dir.join(CHECKPOINT_FILE))?;
        l.policy().save(&self.run_dir.join(POLICY_FILE))?;
        Ok(())
    }

    /// Writes `snapshots/policy_<env steps>.safetensors` (see `PpoConfig::snapshot_every_iters`).
    pub fn save_snapshot(&self) -> Result<std::path::PathBuf, PpoError> {
        let dir = self.run_dir.join(SNAPSHOT_DIR);
        std::fs::create_dir_all(&dir).map_err(|e| PpoError::Io(format!("creating {}: {e}", dir.display())))?;
        let path = dir.join(format!("policy_{:012}.safetensors", self.env_steps));
        self.learner.policy().save(&path)?;
        Ok(path)
    }

    /// Redraws `curves.png` from `metrics.csv`.
    pub fn plot(&self) -> Result<(), PpoError> {
        plot_curves(&self.run_dir)
    }

    /// Parameters of actor, critic and log-std (for tests comparing runs).
    pub fn parameters(&self) -> (&[f32], &[f32], &[f32]) {
        (&self.learner.actor.params, &self.learner.critic.params, &self.learner.log_std)
    }
}

/// Redraws `run_dir/curves.png` from `run_dir/metrics.csv` (nothing when there is no metrics file
/// yet; a drawing failure, e.g. nothing finite yet, is ignored so that it never stops training).
pub fn plot_curves(run_dir: &Path) -> Result<(), PpoError> {
    {
        let path = run_dir.join(METRICS_FILE);
        let Ok(text) = std::fs::read_to_string(&path) else { return Ok(()) };
        let mut lines = text.lines();
        let Some(header) = lines.next() else { return Ok(()) };
        let cols: Vec<&str> = header.split(',').collect();
        let rows: Vec<Vec<f64>> =
            lines.map(|l| l.split(',').map(|v| v.parse().unwrap_or(f64::NAN)).collect()).collect();
        let col = |name: &str| cols.iter().position(|c| *c == name);
        let xi = col("env_steps").expect("fixed column");
        let series = |name: &str| {
            let i = col(name)?;
            Some(plot::Series::new(name, rows.iter().filter(|r| r.len() > i).map(|r| (r[xi], r[i])).collect()))
        };
        let chart = |title: &str, names: &[&str]| plot::LineChart {
            title: title.into(),
            x_label: "env steps".into(),
            y_label: String::new(),
            series: names.iter().filter_map(|n| series(n)).collect(),
        };
        let mut charts = vec![
            chart("episode return", &["ep_return_mean"]),
            chart("episode length (steps)", &["ep_length_mean"]),
            chart("losses", &["policy_loss", "value_loss"]),
            chart("approx KL, clip fraction", &["approx_kl", "clip_fraction"]),
            chart("explained variance", &["explained_variance"]),
            chart("entropy (nats)", &["entropy"]),
            chart("learning rate", &["learning_rate"]),
            chart("samples per second", &["sps"]),
        ];
        for name in cols.iter().skip(METRIC_COLUMNS.len()) {
            charts.push(chart(name, &[name]));
        }
        // A plot failure (e.g. nothing finite yet) must not stop training.
        let _ = plot::line_chart_grid(&run_dir.join(PLOT_FILE), &charts, 4);
        Ok(())
    }
}

mod erased {
    /// Object-safe JSON serialisation for the checkpoint metadata.
    pub trait Ser {
        fn json(&self) -> String;
    }
    impl<T: serde::Serialize> Ser for T {
        fn json(&self) -> String {
            serde_json::to_string(self).expect("plain data serialises")
        }
    }
}

fn progress_line(rec: &IterationRecord, total: u64) -> String {
    let g = |c: &str| rec.get(c).unwrap_or(f64::NAN);
    let stage = rec
        .env_metrics
        .iter()
        .find(|(n, _)| n.contains("stage"))
        .map(|(_, v)| format!("  stage {v}"))
        .unwrap_or_default();
    let eta = (total as f64 - g("env_steps")).max(0.0) / g("sps").max(1e-9);
    format!(
        "iter {:>5}  steps {:>12}/{}  SPS {:>8.0}  return {:>9.3}  len {:>6.1}{}  ETA {:.0} s",
        g("iteration"),
        g("env_steps"),
        total,
        g("sps"),
        g("ep_return_mean"),
        g("ep_length_mean"),
        stage,
        eta
    )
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
    use crate::envs::{PointMassConfig, PointMassEnv};

    fn small_cfg(total: u64) -> (PpoConfig, NnConfig) {
        let cfg = PpoConfig {
            num_envs: 64,
            rollout_steps: 64,
            total_env_steps: total,
            epochs: 4,
            minibatch_size: 1024,
            lr_start: 1e-3,
            lr_end: 3e-4,
            checkpoint_every_iters: 2,
            plot_every_iters: 0,
            seed: 11,
            ..Default::default()
        };
        let nn_cfg = NnConfig { actor_hidden: vec![64, 64], critic_hidden: vec![64, 64], ..Default::default() };
        (cfg, nn_cfg)
    }

    fn env(cfg: &PpoConfig) -> Box<dyn VecEnv> {
        Box::new(PointMassEnv::new(PointMassConfig::default(), cfg.num_envs, cfg.seed).unwrap())
    }

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("ppo_test_{name}_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn learns_pointmass_to_threshold() {
        // 30 iterations × 4096 steps. The initial policy scores about −5 (it drifts out of the box);
        // reaching the goal scores ≈ 1.3 + 1 bonus on average.
        let (cfg, nn_cfg) = small_cfg(64 * 64 * 30);
        let dir = tmp("learn");
        let mut t = Trainer::new(cfg.clone(), nn_cfg, env(&cfg), &dir, "# test\n").unwrap();
        t.set_quiet(true);
        let first = t.train_iteration().unwrap();
        let s = t.run().unwrap();
        let last = s.last.unwrap();
        let r0 = first.get("ep_return_mean").unwrap();
        let r1 = last.get("ep_return_mean").unwrap();
        let succ = last.get("pm_success_rate").unwrap();
        assert!(r1 > 1.8 && succ > 0.8, "return {r0} -> {r1}, success {succ}");
        // Run directory contents.
        for f in [METRICS_FILE, CHECKPOINT_FILE, POLICY_FILE, CONFIG_FILE, PLOT_FILE] {
            assert!(dir.join(f).exists(), "{f} missing");
        }
        let csv = std::fs::read_to_string(dir.join(METRICS_FILE)).unwrap();
        assert!(csv.starts_with("iteration,env_steps,wall_time_s,sps"));
        assert!(csv.lines().next().unwrap().ends_with("pm_success_rate,pm_final_dist_m"));
        assert_eq!(csv.lines().count(), 31);
        // The saved policy drives the env to the goal deterministically.
        let p = nn::GaussianPolicy::load(&dir.join(POLICY_FILE)).unwrap();
        let mut e = PointMassEnv::new(PointMassConfig::default(), 1, 3).unwrap();
        let mut obs = vec![0.0; 6];
        e.reset_all(&mut obs);
        let mut b = StepBuffers::new(1, 6);
        let mut reached = false;
        for _ in 0..100 {
            let mut a = vec![0.0; 3];
            p.act_deterministic(&obs, &mut a);
            e.step(&a, &mut b);
            if b.terminated[0] {
                reached = e.take_metrics()[0].1 > 0.5;
                break;
            }
            obs.copy_from_slice(&b.obs);
        }
        assert!(reached);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn resume_is_bit_exact() {
        let (mut cfg, nn_cfg) = small_cfg(64 * 16 * 5);
        cfg.rollout_steps = 16; // episodes (100 steps) straddle iterations and checkpoints
        cfg.minibatch_size = 300; // a partial last minibatch
        cfg.checkpoint_every_iters = 1;
        let straight_dir = tmp("straight");
        let mut a = Trainer::new(cfg.clone(), nn_cfg.clone(), env(&cfg), &straight_dir, "x = 1\n").unwrap();
        a.set_quiet(true);
        a.run().unwrap();

        let dir = tmp("resumed");
        let mut b = Trainer::new(cfg.clone(), nn_cfg.clone(), env(&cfg), &dir, "x = 1\n").unwrap();
        b.set_quiet(true);
        b.train_iteration().unwrap();
        b.train_iteration().unwrap();
        b.save_checkpoint().unwrap();
        b.train_iteration().unwrap(); // past the checkpoint: discarded by the resume
        drop(b);
        assert_eq!(Trainer::checkpoint_config(&dir).unwrap(), "x = 1\n");
        {
            // Another fresh run matches the straight one (a run is reproducible).
            let d2 = tmp("fresh2");
            let mut f = Trainer::new(cfg.clone(), nn_cfg.clone(), env(&cfg), &d2, "").unwrap();
            f.set_quiet(true);
            f.run().unwrap();
            assert!(f.parameters() == a.parameters(), "two fresh runs differ");
            std::fs::remove_dir_all(&d2).ok();
        }
        let mut c = Trainer::resume(&dir, env(&cfg)).unwrap();
        c.set_quiet(true);
        assert_eq!(c.iteration(), 2);
        c.run().unwrap();
        assert!(a.parameters() == c.parameters(), "resumed run differs from the straight one");
        assert_eq!(a.learner.adam_actor.m, c.learner.adam_actor.m);
        assert_eq!(a.env_steps(), c.env_steps());
        // metrics.csv matches row for row except the timing columns.
        let strip = |p: &Path| -> Vec<String> {
            std::fs::read_to_string(p)
                .unwrap()
                .lines()
                .map(|l| {
                    l.split(',')
                        .enumerate()
                        .filter(|(i, _)| ![2usize, 3, 16].contains(i))
                        .map(|(_, v)| v)
                        .collect::<Vec<_>>()
                        .join(",")
                })
                .collect()
        };
        assert_eq!(strip(&straight_dir.join(METRICS_FILE)), strip(&dir.join(METRICS_FILE)));
        // A second fresh run into a run directory is refused.
        assert!(Trainer::new(cfg.clone(), nn_cfg, env(&cfg), &dir, "").is_err());
        std::fs::remove_dir_all(&dir).ok();
        std::fs::remove_dir_all(&straight_dir).ok();
    }

    #[test]
    fn stop_flag_checkpoints_and_stops() {
        let (cfg, nn_cfg) = small_cfg(64 * 64 * 100);
        let dir = tmp("stop");
        let mut t = Trainer::new(cfg.clone(), nn_cfg, env(&cfg), &dir, "").unwrap();
        t.set_quiet(true);
        let flag = Arc::new(AtomicBool::new(true));
        t.set_stop_flag(flag);
        let s = t.run().unwrap();
        assert!(s.stopped && s.iterations == 1);
        assert!(dir.join(CHECKPOINT_FILE).exists());
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn explained_variance_cases() {
        assert!((explained_variance(&[1.0, 2.0, 3.0], &[1.0, 2.0, 3.0]) - 1.0).abs() < 1e-12);
        assert!(explained_variance(&[0.0, 0.0, 0.0], &[1.0, 2.0, 3.0]).abs() < 1e-12);
        assert!(explained_variance(&[0.0, 0.0], &[1.0, 1.0]).is_nan());
    }

    #[test]
    fn log_std_ceiling_binds_after_an_iteration() {
        // log_std_init −0.5 lies above the ceiling −2.0: the first gradient step clamps it to −2.0;
        // the later ones (Adam, learning rate 1e-3, 16 steps) can move it at most ~0.02 below.
        let (mut cfg, nn_cfg) = small_cfg(64 * 64 * 4);
        cfg.log_std_init = -0.5;
        cfg.log_std_max = -2.0;
        let mut t = Trainer::new(cfg.clone(), nn_cfg, env(&cfg), &tmp("ceiling"), "").unwrap();
        t.train_iteration().unwrap();
        let (_, _, log_std) = t.parameters();
        assert!(log_std.iter().all(|&l| l <= -2.0 && l > -2.05), "{log_std:?}");
    }

    #[test]
    fn invalid_config_names_field() {
        let (mut cfg, nn_cfg) = small_cfg(1000);
        cfg.gamma = 1.5;
        let e = Trainer::new(cfg.clone(), nn_cfg, env(&cfg), &tmp("bad"), "").err().unwrap();
        assert!(e.to_string().contains("ppo.gamma"), "{e}");
        let (mut cfg, nn_cfg) = small_cfg(1000);
        cfg.log_std_min = -3.0;
        cfg.log_std_max = -3.5;
        let e = Trainer::new(cfg.clone(), nn_cfg, env(&cfg), &tmp("bad_max"), "").err().unwrap();
        assert!(e.to_string().contains("ppo.log_std_max"), "{e}");
    }
}
