//! The vectorised-environment interface the trainer drives. It lives in `ppo` (not in the task crate)
//! so that dependencies point one way: `task` depends on `ppo`, never the reverse.

/// Output buffers of one batched step (all envs). Allocated once by the trainer.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StepBuffers {
    /// num_envs * obs_dim: next observation (after auto-reset for envs that ended).
    pub obs: Vec<f32>,
    /// num_envs: reward of this step.
    pub reward: Vec<f32>,
    /// num_envs: true terminal (no bootstrap).
    pub terminated: Vec<bool>,
    /// num_envs: time limit (bootstrap from `final_obs`).
    pub truncated: Vec<bool>,
    /// num_envs * obs_dim: the observation at the end of an episode that ended this step (valid where
    /// terminated | truncated).
    pub final_obs: Vec<f32>,
}

impl StepBuffers {
    /// Buffers sized for `num_envs` environments with `obs_dim`-long observations, zero-filled.
    pub fn new(num_envs: usize, obs_dim: usize) -> Self {
        Self {
            obs: vec![0.0; num_envs * obs_dim],
            reward: vec![0.0; num_envs],
            terminated: vec![false; num_envs],
            truncated: vec![false; num_envs],
            final_obs: vec![0.0; num_envs * obs_dim],
        }
    }
}

/// A batch of environments stepped together.
pub trait VecEnv: Send {
    /// Number of environments stepped together.
    fn num_envs(&self) -> usize;
    /// Number of observation values per environment.
    fn obs_dim(&self) -> usize;
    /// Number of action values per environment.
    fn act_dim(&self) -> usize;
    /// Resets every env; writes the first observations.
    fn reset_all(&mut self, obs: &mut [f32]);
    /// Steps every env with `actions` (num_envs * act_dim, unsquashed policy samples, the env clips to
    /// [-1,1] itself), auto-resetting envs whose episode ended.
    fn step(&mut self, actions: &[f32], out: &mut StepBuffers);
    /// Named scalar metrics accumulated since the last call (e.g. mean per-term rewards, curriculum
    /// stage), called once per iteration; written as extra metrics.csv columns (stable set of names).
    fn take_metrics(&mut self) -> Vec<(String, f64)>;
    /// Everything needed to continue bit for bit (RNG states, curriculum, per-env states) — serialised
    /// by the env itself; stored inside the checkpoint.
    fn save_state(&self) -> Vec<u8>;
    /// Restores what [`VecEnv::save_state`] wrote; the error says what does not fit.
    fn load_state(&mut self, bytes: &[u8]) -> Result<(), String>;
}
