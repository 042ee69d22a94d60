//! The training loop over a run directory: [`Trainer`] drives the algorithm ([`crate::algorithm`])
//! for `total_env_steps`, appends each [`IterationRecord`] to `metrics.csv`, writes checkpoints
//! ([`crate::Checkpoint`]) and policy snapshots ([`crate::run_dir`]), and tells a
//! [`TrainObserver`] (progress display, plots: the caller's) what happened.
//!
//! Determinism: a run is reproducible bit for bit, whatever the thread count, and a resumed run
//! equals a straight one (see [`crate::algorithm`]).

use crate::algorithm::Ppo;
use crate::checkpoint::{AdamMoments, Checkpoint, CHECKPOINT_VERSION};
use crate::learner::Learner;
use crate::metrics::IterationRecord;
use crate::observer::TrainObserver;
use crate::run_dir::RunDir;
use crate::{PpoConfig, PpoError, VecEnv};
use nn::NnConfig;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// How a call to [`Trainer::run`] ended.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSummary {
    /// Iterations of the run completed (count, all calls together).
    pub iterations: u64,
    /// Environment steps of the run.
    pub env_steps: u64,
    /// True when the stop flag (Ctrl-C) or the pause point ended the run early (a checkpoint was
    /// written).
    pub stopped: bool,
    /// The metrics of the last iteration of this call (none if it trained nothing).
    pub last: Option<IterationRecord>,
}

/// PPO trainer over any [`VecEnv`], keeping a run directory.
pub struct Trainer {
    algo: Ppo,
    nn_cfg: NnConfig,
    config_toml: String,
    env: Box<dyn VecEnv>,
    dir: RunDir,
    stop: Option<Arc<AtomicBool>>,
    /// Stop (with a checkpoint) once `env_steps` reaches this, whatever `total_env_steps` says.
    pause_at_env_steps: Option<u64>,
    env_metric_names: Option<Vec<String>>,
}

fn adam_moments(a: &nn::Adam) -> AdamMoments {
    AdamMoments { m: a.m.clone(), v: a.v.clone(), t: a.t }
}

fn restore_adam(name: &str, dst: &mut nn::Adam, src: AdamMoments) -> Result<(), PpoError> {
    len_check(&format!("adam_{name}.m"), src.m.len(), dst.m.len())?;
    len_check(&format!("adam_{name}.v"), src.v.len(), dst.v.len())?;
    dst.m = src.m;
    dst.v = src.v;
    dst.t = src.t;
    Ok(())
}

fn len_check(name: &str, got: usize, want: usize) -> Result<(), PpoError> {
    if got == want {
        Ok(())
    } else {
        Err(PpoError::Checkpoint(format!("{name}: length {got}, expected {want}")))
    }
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
        let mut t = Self::skeleton(cfg, nn_cfg, env, run_dir, config_toml)?;
        t.dir.create(config_toml)?;
        t.env.reset_all(&mut t.algo.obs);
        Ok(t)
    }

    /// The resolved configuration text stored in `run_dir`'s checkpoint (to rebuild the
    /// environment before [`Trainer::resume`]).
    pub fn checkpoint_config(run_dir: &Path) -> Result<String, PpoError> {
        Checkpoint::read_config_toml(&RunDir::new(run_dir).checkpoint_path())
    }

    /// Continues the run in `run_dir` from its checkpoint; `env` must be built from the same
    /// configuration (its state is restored from the checkpoint).
    pub fn resume(run_dir: &Path, env: Box<dyn VecEnv>) -> Result<Self, PpoError> {
        Self::resume_amended(run_dir, env, None)
    }

    /// [`Trainer::resume`] with an amended configuration: `amended = (ppo config, resolved config
    /// text)` replaces the stored ones from here on (learning-rate schedule, σ floor, epochs, ...;
    /// the new text is written to `config.resolved.toml` and stored in later checkpoints), and a
    /// new leg of the learning-rate schedule starts at the checkpoint's step. What the
    /// checkpoint's tensors are shaped by cannot change: `ppo.num_envs` is refused here, and the
    /// network (the stored `nn` config is kept) is checked by the tensor lengths. Without an
    /// amendment the run continues bit for bit as if never stopped.
    pub fn resume_amended(
        run_dir: &Path,
        env: Box<dyn VecEnv>,
        amended: Option<(PpoConfig, String)>,
    ) -> Result<Self, PpoError> {
        let dir = RunDir::new(run_dir);
        let ck = Checkpoint::load(&dir.checkpoint_path())?;
        let (mut cfg, mut config_toml) = (ck.ppo_config.clone(), ck.config_toml.clone());
        let amend = amended.is_some();
        if let Some((new_cfg, new_toml)) = amended {
            if new_cfg.num_envs != cfg.num_envs {
                return Err(PpoError::Config(format!(
                    "ppo.num_envs cannot change on resume (the checkpoint has {}, the amendment {})",
                    cfg.num_envs, new_cfg.num_envs
                )));
            }
            cfg = new_cfg;
            config_toml = new_toml;
        }
        let mut t = Self::skeleton(cfg, ck.nn_config.clone(), env, run_dir, &config_toml)?;
        t.restore(ck)?;
        if amend {
            t.algo.leg_start_env_steps = t.algo.env_steps;
        }
        // Drop metric rows past the checkpoint (they will be recomputed identically).
        t.dir.truncate_metrics(t.algo.iteration)?;
        if amend {
            // Only now that the amended config validated and the checkpoint loaded.
            t.dir.write_config(&t.config_toml)?;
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
        if env.num_envs() != cfg.num_envs {
            return Err(PpoError::Config(format!(
                "ppo.num_envs is {} but the environment has {} envs",
                cfg.num_envs,
                env.num_envs()
            )));
        }
        let algo = Ppo::new(cfg, &nn_cfg, env.obs_dim(), env.act_dim())?;
        Ok(Self {
            algo,
            nn_cfg,
            config_toml: config_toml.to_string(),
            env,
            dir: RunDir::new(run_dir),
            stop: None,
            pause_at_env_steps: None,
            env_metric_names: None,
        })
    }

    /// Puts a checkpoint's state into a skeleton built from its configuration.
    fn restore(&mut self, ck: Checkpoint) -> Result<(), PpoError> {
        let a = &mut self.algo;
        let l = &mut a.learner;
        for (name, dst, src) in [
            ("actor", &mut l.actor.params, ck.actor),
            ("critic", &mut l.critic.params, ck.critic),
            ("log_std", &mut l.log_std, ck.log_std),
            ("obs", &mut a.obs, ck.obs),
        ] {
            len_check(name, src.len(), dst.len())?;
            *dst = src;
        }
        restore_adam("actor", &mut l.adam_actor, ck.adam_actor)?;
        restore_adam("critic", &mut l.adam_critic, ck.adam_critic)?;
        restore_adam("log_std", &mut l.adam_log_std, ck.adam_log_std)?;
        len_check("obs_norm.mean", ck.obs_norm_mean.len(), l.obs_norm.mean.len())?;
        len_check("obs_norm.var", ck.obs_norm_var.len(), l.obs_norm.var.len())?;
        if !ck.obs_asinh_scale.is_empty() {
            len_check("obs_norm.asinh_scale", ck.obs_asinh_scale.len(), l.obs_norm.mean.len())?;
        }
        l.obs_norm.mean = ck.obs_norm_mean;
        l.obs_norm.var = ck.obs_norm_var;
        l.obs_norm.count = ck.obs_norm_count;
        l.obs_norm.asinh_scale = ck.obs_asinh_scale;
        len_check("ep_return", ck.ep_return.len(), a.ep_return.len())?;
        len_check("ep_length", ck.ep_length.len(), a.ep_length.len())?;
        a.ep_return = ck.ep_return;
        a.ep_length = ck.ep_length;
        a.wall_time_s = ck.wall_time_s;
        a.iteration = ck.iteration;
        a.env_steps = ck.env_steps;
        a.leg_start_env_steps = ck.leg_start_env_steps;
        a.rng = ck.rng;
        let names = ck.env_metric_names;
        self.env_metric_names = if names.is_empty() && a.iteration == 0 { None } else { Some(names) };
        self.env.load_state(&ck.env_state).map_err(PpoError::EnvState)?;
        Ok(())
    }

    /// The run's state as a checkpoint.
    pub fn to_checkpoint(&self) -> Checkpoint {
        let a = &self.algo;
        let l = &a.learner;
        Checkpoint {
            version: CHECKPOINT_VERSION,
            iteration: a.iteration,
            env_steps: a.env_steps,
            leg_start_env_steps: a.leg_start_env_steps,
            wall_time_s: a.wall_time_s,
            ppo_config: a.cfg.clone(),
            nn_config: self.nn_cfg.clone(),
            config_toml: self.config_toml.clone(),
            rng: a.rng.clone(),
            env_metric_names: self.env_metric_names.clone().unwrap_or_default(),
            actor: l.actor.params.clone(),
            critic: l.critic.params.clone(),
            log_std: l.log_std.clone(),
            adam_actor: adam_moments(&l.adam_actor),
            adam_critic: adam_moments(&l.adam_critic),
            adam_log_std: adam_moments(&l.adam_log_std),
            obs_norm_mean: l.obs_norm.mean.clone(),
            obs_norm_var: l.obs_norm.var.clone(),
            obs_norm_count: l.obs_norm.count,
            obs_asinh_scale: l.obs_norm.asinh_scale.clone(),
            obs: a.obs.clone(),
            ep_return: a.ep_return.clone(),
            ep_length: a.ep_length.clone(),
            env_state: self.env.save_state(),
        }
    }

    /// Replaces the actor network, log-std and observation normaliser (mean, variance, count,
    /// asinh scale) with `policy`'s, resets the Adam state of actor and log-std, and starts a new
    /// leg of the learning-rate schedule at the present step. The critic, its Adam state, the
    /// environments and the counters are kept. Refused when the policy's layer sizes, activation,
    /// observation or action width or observation clip differ from the run's network.
    pub fn init_actor(&mut self, policy: &nn::GaussianPolicy) -> Result<(), PpoError> {
        let l = &mut self.algo.learner;
        let mismatch = |what: &str, run: String, file: String| {
            Err(PpoError::ActorMismatch(format!("{what}: the run has {run}, the policy file {file}")))
        };
        if policy.actor.sizes() != l.actor.sizes() {
            return mismatch(
                "actor layer sizes [obs, hidden..., act]",
                format!("{:?}", l.actor.sizes()),
                format!("{:?}", policy.actor.sizes()),
            );
        }
        if policy.actor.activation() != l.actor.activation() {
            return mismatch(
                "activation",
                format!("{:?}", l.actor.activation()),
                format!("{:?}", policy.actor.activation()),
            );
        }
        if policy.log_std.len() != l.log_std.len() || policy.obs_norm.mean.len() != l.obs_norm.mean.len() {
            return mismatch(
                "observation/action width",
                format!("{}/{}", l.obs_norm.mean.len(), l.log_std.len()),
                format!("{}/{}", policy.obs_norm.mean.len(), policy.log_std.len()),
            );
        }
        if policy.obs_norm.clip != l.obs_norm.clip {
            return mismatch(
                "observation clip (nn.obs_clip)",
                l.obs_norm.clip.to_string(),
                policy.obs_norm.clip.to_string(),
            );
        }
        l.actor.params.clone_from(&policy.actor.params);
        l.log_std.clone_from(&policy.log_std);
        l.obs_norm = policy.obs_norm.clone();
        l.adam_actor = nn::Adam::new(l.actor.params.len());
        l.adam_log_std = nn::Adam::new(l.log_std.len());
        self.algo.leg_start_env_steps = self.algo.env_steps;
        Ok(())
    }

    /// Sets the flag that stops the run (with a checkpoint) after the current iteration.
    pub fn set_stop_flag(&mut self, flag: Arc<AtomicBool>) {
        self.stop = Some(flag);
    }

    /// Stops the run (with a checkpoint, resumable) once it has `env_steps` steps; `None` = never.
    /// The learning-rate schedule still runs to `total_env_steps`.
    pub fn set_pause_at(&mut self, env_steps: Option<u64>) {
        self.pause_at_env_steps = env_steps;
    }

    /// Iterations completed (count).
    pub fn iteration(&self) -> u64 {
        self.algo.iteration
    }
    /// Environment steps taken.
    pub fn env_steps(&self) -> u64 {
        self.algo.env_steps
    }
    /// Environment step at which the current learning-rate leg started.
    pub fn leg_start_env_steps(&self) -> u64 {
        self.algo.leg_start_env_steps
    }
    /// The `[ppo]` settings in force.
    pub fn config(&self) -> &PpoConfig {
        &self.algo.cfg
    }
    /// The run directory.
    pub fn run_dir(&self) -> &Path {
        self.dir.path()
    }
    /// The networks, Adam states and normaliser.
    pub fn learner(&self) -> &Learner {
        &self.algo.learner
    }

    fn done(&self) -> bool {
        self.algo.env_steps >= self.algo.cfg.total_env_steps
    }

    /// Trains until `total_env_steps` (or the stop flag, or the pause point), checkpointing every
    /// `checkpoint_every_iters` iterations and at the end, and telling `observer` as it goes.
    pub fn run(&mut self, observer: &mut dyn TrainObserver) -> Result<RunSummary, PpoError> {
        observer.on_start(self.algo.env_steps, self.algo.cfg.total_env_steps);
        let mut last = None;
        let mut stopped = self.pause_at_env_steps.is_some_and(|n| self.algo.env_steps >= n) && !self.done();
        while !self.done() && !stopped {
            let rec = self.train_iteration()?;
            let stop_now = self.stop.as_ref().is_some_and(|f| f.load(Ordering::SeqCst))
                || self.pause_at_env_steps.is_some_and(|n| self.algo.env_steps >= n);
            let it = self.algo.iteration;
            if it.is_multiple_of(self.algo.cfg.checkpoint_every_iters) || self.done() || stop_now {
                self.save_checkpoint()?;
                observer.on_checkpoint(self.dir.path(), self.algo.env_steps);
            }
            let snap = self.algo.cfg.snapshot_every_iters;
            if snap > 0 && it.is_multiple_of(snap) {
                self.save_snapshot()?;
            }
            observer.on_iteration(&rec, self.dir.path());
            last = Some(rec);
            stopped = stop_now;
        }
        observer.on_finish(self.dir.path(), last.is_some());
        Ok(RunSummary { iterations: self.algo.iteration, env_steps: self.algo.env_steps, stopped, last })
    }

    /// One iteration ([`Ppo::iterate`]); appends its row to `metrics.csv`.
    pub fn train_iteration(&mut self) -> Result<IterationRecord, PpoError> {
        let rec = self.algo.iterate(self.env.as_mut());
        let names: Vec<String> = rec.env_metrics.iter().map(|(n, _)| n.clone()).collect();
        match &self.env_metric_names {
            None => self.env_metric_names = Some(names),
            Some(prev) if *prev != names => {
                return Err(PpoError::Config(format!(
                    "the environment changed its metric names from {prev:?} to {names:?} (they must be a stable set)"
                )))
            }
            _ => {}
        }
        self.dir.append_metrics(&rec)?;
        Ok(rec)
    }

    /// Writes `checkpoint.safetensors` and `policy.safetensors` atomically.
    pub fn save_checkpoint(&self) -> Result<(), PpoError> {
        self.to_checkpoint().save(&self.dir.checkpoint_path())?;
        self.dir.save_policy(&self.algo.learner.policy())?;
        Ok(())
    }

    /// Sets metadata entries that every policy file of the run carries from now on
    /// (`policy.safetensors` and the snapshots): what the environment's observations and actions
    /// mean, which only the caller knows.
    pub fn set_policy_metadata(&mut self, entries: Vec<(String, String)>) {
        self.dir.set_policy_metadata(entries);
    }

    /// Writes `snapshots/policy_<env steps>.safetensors` (see `PpoConfig::snapshot_every_iters`).
    pub fn save_snapshot(&self) -> Result<std::path::PathBuf, PpoError> {
        self.dir.save_snapshot(&self.algo.learner.policy(), self.algo.env_steps)
    }

    /// Parameters of actor, critic and log-std (for tests comparing runs).
    pub fn parameters(&self) -> (&[f32], &[f32], &[f32]) {
        let l = &self.algo.learner;
        (&l.actor.params, &l.critic.params, &l.log_std)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::envs::{PointMassConfig, PointMassEnv};
    use crate::run_dir::{CHECKPOINT_FILE, CONFIG_FILE, METRICS_FILE, POLICY_FILE};
    use crate::{NoObserver, StepBuffers};
    use std::path::PathBuf;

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
        let first = t.train_iteration().unwrap();
        let s = t.run(&mut NoObserver).unwrap();
        let last = s.last.unwrap();
        let r0 = first.get("ep_return_mean").unwrap();
        let r1 = last.get("ep_return_mean").unwrap();
        let succ = last.get("pm_success_rate").unwrap();
        assert!(r1 > 1.8 && succ > 0.8, "return {r0} -> {r1}, success {succ}");
        // Run directory contents.
        for f in [METRICS_FILE, CHECKPOINT_FILE, POLICY_FILE, CONFIG_FILE] {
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
        a.run(&mut NoObserver).unwrap();

        let dir = tmp("resumed");
        let mut b = Trainer::new(cfg.clone(), nn_cfg.clone(), env(&cfg), &dir, "x = 1\n").unwrap();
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
            f.run(&mut NoObserver).unwrap();
            assert!(f.parameters() == a.parameters(), "two fresh runs differ");
            std::fs::remove_dir_all(&d2).ok();
        }
        let mut c = Trainer::resume(&dir, env(&cfg)).unwrap();
        assert_eq!(c.iteration(), 2);
        c.run(&mut NoObserver).unwrap();
        assert!(a.parameters() == c.parameters(), "resumed run differs from the straight one");
        assert_eq!(a.learner().adam_actor.m, c.learner().adam_actor.m);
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
        let flag = Arc::new(AtomicBool::new(true));
        t.set_stop_flag(flag);
        let s = t.run(&mut NoObserver).unwrap();
        assert!(s.stopped && s.iterations == 1);
        assert!(dir.join(CHECKPOINT_FILE).exists());
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn log_std_ceiling_binds_after_an_iteration() {
        // log_std_init −0.5 lies above the ceiling −2.0: the first gradient step clamps it to −2.0;
        // the later ones (Adam, learning rate 1e-3, 16 steps) can move it at most ~0.02 below.
        let (mut cfg, nn_cfg) = small_cfg(64 * 64 * 4);
        cfg.log_std_init = -0.5;
        cfg.log_std_max = -2.0;
        let dir = tmp("ceiling");
        let mut t = Trainer::new(cfg.clone(), nn_cfg, env(&cfg), &dir, "").unwrap();
        t.train_iteration().unwrap();
        let (_, _, log_std) = t.parameters();
        assert!(log_std.iter().all(|&l| l <= -2.0 && l > -2.05), "{log_std:?}");
        std::fs::remove_dir_all(&dir).ok();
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

    #[test]
    fn checkpoint_round_trips_and_refuses_an_unknown_version() {
        let (cfg, nn_cfg) = small_cfg(64 * 64 * 4);
        let dir = tmp("ck_version");
        let mut t = Trainer::new(cfg.clone(), nn_cfg, env(&cfg), &dir, "a = 1\n").unwrap();
        t.train_iteration().unwrap();
        t.save_checkpoint().unwrap();
        let path = dir.join(CHECKPOINT_FILE);
        let ck = Checkpoint::load(&path).unwrap();
        assert_eq!(ck.version, CHECKPOINT_VERSION);
        assert_eq!((ck.iteration, ck.env_steps, ck.leg_start_env_steps), (1, 4096, 0));
        assert_eq!(ck, t.to_checkpoint());
        // The same file with another version number in its header is refused, naming both.
        let bytes = std::fs::read(&path).unwrap();
        // The header is a JSON string inside the file's JSON header (quotes escaped).
        let (from, to) = (br#"{\"version\":2}"#, br#"{\"version\":7}"#);
        let at = bytes.windows(from.len()).position(|w| w == from).expect("format header");
        let mut edited = bytes.clone();
        edited[at..at + to.len()].copy_from_slice(to);
        std::fs::write(&path, &edited).unwrap();
        let e = Checkpoint::load(&path).unwrap_err().to_string();
        assert!(e.contains("version 7") && e.contains("writes version 2"), "{e}");
        let e = Trainer::resume(&dir, env(&cfg)).err().unwrap().to_string();
        assert!(e.contains("version 7"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn an_amended_resume_starts_a_learning_rate_leg_that_a_plain_resume_keeps() {
        let (cfg, nn_cfg) = small_cfg(64 * 64 * 2);
        let dir = tmp("leg");
        let mut t = Trainer::new(cfg.clone(), nn_cfg, env(&cfg), &dir, "").unwrap();
        let first = t.run(&mut NoObserver).unwrap();
        assert_eq!(first.last.unwrap().learning_rate, (1e-3 + (3e-4 - 1e-3) * 0.5) as f32 as f64);
        drop(t);
        // Extended to 4 iterations with a new rate: the leg starts at 8192 steps, at lr_start.
        let amended = PpoConfig { total_env_steps: 64 * 64 * 4, lr_start: 2e-4, lr_end: 1e-4, ..cfg.clone() };
        let mut t = Trainer::resume_amended(&dir, env(&cfg), Some((amended, String::new()))).unwrap();
        assert_eq!(t.leg_start_env_steps(), 8192);
        let rec = t.train_iteration().unwrap();
        assert_eq!(rec.learning_rate, 2e-4f32 as f64);
        t.save_checkpoint().unwrap();
        drop(t);
        let mut t = Trainer::resume(&dir, env(&cfg)).unwrap();
        assert_eq!(t.leg_start_env_steps(), 8192);
        let rec = t.train_iteration().unwrap();
        assert_eq!(rec.learning_rate, (2e-4 + (1e-4 - 2e-4) * 0.5) as f32 as f64);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn init_actor_takes_the_policy_and_keeps_the_critic() {
        let (cfg, nn_cfg) = small_cfg(64 * 64 * 3);
        let (da, db) = (tmp("init_a"), tmp("init_b"));
        let other = PpoConfig { seed: 5, ..cfg.clone() };
        let mut a = Trainer::new(other.clone(), nn_cfg.clone(), env(&other), &da, "").unwrap();
        a.train_iteration().unwrap();
        let policy = a.learner().policy();
        let mut b = Trainer::new(cfg.clone(), nn_cfg.clone(), env(&cfg), &db, "").unwrap();
        b.train_iteration().unwrap();
        let critic = b.learner().critic.params.clone();
        let adam_critic_t = b.learner().adam_critic.t;
        let own_mean = b.learner().obs_norm.mean.clone();
        assert!(adam_critic_t > 0 && b.learner().adam_actor.t == adam_critic_t);
        b.init_actor(&policy).unwrap();
        let l = b.learner();
        assert_eq!(l.actor.params, policy.actor.params);
        assert_eq!(l.log_std, policy.log_std);
        assert_eq!((&l.obs_norm.mean, l.obs_norm.count), (&policy.obs_norm.mean, policy.obs_norm.count));
        assert_ne!(l.obs_norm.mean, own_mean);
        assert_eq!(l.critic.params, critic);
        assert_eq!((l.adam_actor.t, l.adam_log_std.t, l.adam_critic.t), (0, 0, adam_critic_t));
        assert!(l.adam_actor.m.iter().all(|&m| m == 0.0));
        assert_eq!(b.leg_start_env_steps(), 4096);
        // The checkpoint keeps the new actor; a network of other sizes is refused.
        b.save_checkpoint().unwrap();
        let resumed = Trainer::resume(&db, env(&cfg)).unwrap();
        assert_eq!(resumed.parameters().0, policy.actor.params.as_slice());
        let small = NnConfig { actor_hidden: vec![32], ..nn_cfg.clone() };
        let dc = tmp("init_c");
        let c = Trainer::new(cfg.clone(), small, env(&cfg), &dc, "").unwrap();
        let e = b.init_actor(&c.learner().policy()).unwrap_err().to_string();
        assert!(e.contains("layer sizes") && e.contains("[6, 64, 64, 3]") && e.contains("[6, 32, 3]"), "{e}");
        for d in [da, db, dc] {
            std::fs::remove_dir_all(&d).ok();
        }
    }
}
