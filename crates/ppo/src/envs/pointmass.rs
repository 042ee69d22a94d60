//! A 3-D point mass that must reach a goal: PPO's built-in test environment.
//!
//! State per env: position `pos_m` and velocity `vel_m_s` (world frame), goal `goal_m`. The action
//! (3, clipped to [−1, 1]) is an acceleration command `a = max_accel_m_s2 · action`, integrated with
//! semi-implicit Euler (`v += a·dt; p += v·dt`). Observation (6): goal − position (m), velocity (m/s).
//! Reward per step: `progress_weight · (d_before − d_after) − action_cost · |action|²`, plus
//! `success_bonus` on reaching the goal ball (terminated), minus `crash_penalty` when leaving the
//! `bound_m` box (terminated); the episode is truncated after `max_steps`. Episodes start at rest at
//! the origin with the goal drawn uniformly in direction and in distance within
//! [`goal_min_dist_m`, `goal_max_dist_m`]. A perfect policy earns ≈ d₀ − goal_radius + bonus (≈ 2.3
//! with the defaults); PPO's initial policy (σ = 1 noise) drifts out of the box and earns about −5.

use crate::{PpoError, StepBuffers, VecEnv};
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_pcg::Pcg64Mcg;
use serde::{Deserialize, Serialize};

/// The `[ppo.pointmass]` table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PointMassConfig {
    /// Integration step (s).
    pub dt_s: f64,
    /// Episode length limit (steps); reaching it truncates the episode.
    pub max_steps: u32,
    /// Acceleration at action ±1 (m/s²).
    pub max_accel_m_s2: f64,
    /// Nearest goal distance at reset (m).
    pub goal_min_dist_m: f64,
    /// Farthest goal distance at reset (m).
    pub goal_max_dist_m: f64,
    /// The goal counts as reached within this distance (m).
    pub goal_radius_m: f64,
    /// Leaving the box |x|,|y|,|z| ≤ bound_m terminates the episode (m).
    pub bound_m: f64,
    /// Reward per metre of progress towards the goal (1/m).
    pub progress_weight: f64,
    /// Penalty per unit squared action per step (dimensionless).
    pub action_cost: f64,
    /// Reward on reaching the goal (dimensionless).
    pub success_bonus: f64,
    /// Penalty on leaving the box (dimensionless).
    pub crash_penalty: f64,
}

impl Default for PointMassConfig {
    fn default() -> Self {
        Self {
            dt_s: 0.05,
            max_steps: 100,
            max_accel_m_s2: 4.0,
            goal_min_dist_m: 1.0,
            goal_max_dist_m: 2.0,
            goal_radius_m: 0.2,
            bound_m: 4.0,
            progress_weight: 1.0,
            action_cost: 0.01,
            success_bonus: 1.0,
            crash_penalty: 1.0,
        }
    }
}

impl PointMassConfig {
    /// Checks every field; the error names the offending one.
    pub fn validate(&self) -> Result<(), PpoError> {
        let pos = |f: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(PpoError::Config(format!("ppo.pointmass.{f} must be finite and > 0, got {v}")))
            }
        };
        let nonneg = |f: &str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(PpoError::Config(format!("ppo.pointmass.{f} must be finite and ≥ 0, got {v}")))
            }
        };
        pos("dt_s", self.dt_s)?;
        pos("max_accel_m_s2", self.max_accel_m_s2)?;
        pos("goal_min_dist_m", self.goal_min_dist_m)?;
        pos("goal_radius_m", self.goal_radius_m)?;
        pos("bound_m", self.bound_m)?;
        nonneg("progress_weight", self.progress_weight)?;
        nonneg("action_cost", self.action_cost)?;
        nonneg("success_bonus", self.success_bonus)?;
        nonneg("crash_penalty", self.crash_penalty)?;
        if self.max_steps == 0 {
            return Err(PpoError::Config("ppo.pointmass.max_steps must be ≥ 1".into()));
        }
        if !(self.goal_max_dist_m.is_finite()
            && self.goal_max_dist_m >= self.goal_min_dist_m
            && self.goal_max_dist_m < self.bound_m)
        {
            return Err(PpoError::Config(format!(
                "ppo.pointmass.goal_max_dist_m must be in [goal_min_dist_m, bound_m), got {}",
                self.goal_max_dist_m
            )));
        }
        Ok(())
    }
}

/// Everything that evolves: saved and restored by `save_state`/`load_state`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct State {
    rng: Pcg64Mcg,
    pos_m: Vec<[f64; 3]>,
    vel_m_s: Vec<[f64; 3]>,
    goal_m: Vec<[f64; 3]>,
    steps: Vec<u32>,
    /// Metric accumulators since the last `take_metrics`.
    ended: u64,
    succeeded: u64,
    final_dist_sum_m: f64,
}

/// `num_envs` independent point masses.
#[derive(Debug, Clone)]
pub struct PointMassEnv {
    cfg: PointMassConfig,
    s: State,
}

impl PointMassEnv {
    /// Observation width: position relative to the goal and velocity [m, m/s].
    pub const OBS_DIM: usize = 6;
    /// Action width: acceleration per axis, in units of `max_accel_m_s2`.
    pub const ACT_DIM: usize = 3;

    /// `num_envs` environments with their own random streams derived from `seed`.
    pub fn new(cfg: PointMassConfig, num_envs: usize, seed: u64) -> Result<Self, PpoError> {
        cfg.validate()?;
        if num_envs == 0 {
            return Err(PpoError::Config("ppo.num_envs must be ≥ 1".into()));
        }
        let z = vec![[0.0; 3]; num_envs];
        let s = State {
            rng: Pcg64Mcg::seed_from_u64(seed ^ 0x005E_ED0F_E4F1_0000),
            pos_m: z.clone(),
            vel_m_s: z.clone(),
            goal_m: z,
            steps: vec![0; num_envs],
            ended: 0,
            succeeded: 0,
            final_dist_sum_m: 0.0,
        };
        Ok(Self { cfg, s })
    }

    fn reset_one(&mut self, i: usize) {
        let s = &mut self.s;
        let mut dir = [0.0f64; 3];
        loop {
            for d in dir.iter_mut() {
                *d = s.rng.sample(StandardNormal);
            }
            let n = (dir[0] * dir[0] + dir[1] * dir[1] + dir[2] * dir[2]).sqrt();
            if n > 1e-6 {
                dir.iter_mut().for_each(|d| *d /= n);
                break;
            }
        }
        let u: f64 = s.rng.random();
        let dist = self.cfg.goal_min_dist_m + u * (self.cfg.goal_max_dist_m - self.cfg.goal_min_dist_m);
        s.goal_m[i] = [dir[0] * dist, dir[1] * dist, dir[2] * dist];
        s.pos_m[i] = [0.0; 3];
        s.vel_m_s[i] = [0.0; 3];
        s.steps[i] = 0;
    }

    fn write_obs(&self, i: usize, out: &mut [f32]) {
        let s = &self.s;
        for k in 0..3 {
            out[k] = (s.goal_m[i][k] - s.pos_m[i][k]) as f32;
            out[3 + k] = s.vel_m_s[i][k] as f32;
        }
    }

    fn dist(&self, i: usize) -> f64 {
        let s = &self.s;
        (0..3).map(|k| (s.goal_m[i][k] - s.pos_m[i][k]).powi(2)).sum::<f64>().sqrt()
    }
}

impl VecEnv for PointMassEnv {
    fn num_envs(&self) -> usize {
        self.s.steps.len()
    }
    fn obs_dim(&self) -> usize {
        Self::OBS_DIM
    }
    fn act_dim(&self) -> usize {
        Self::ACT_DIM
    }
    fn reset_all(&mut self, obs: &mut [f32]) {
        for i in 0..self.num_envs() {
            self.reset_one(i);
            self.write_obs(i, &mut obs[i * 6..(i + 1) * 6]);
        }
    }
    fn step(&mut self, actions: &[f32], out: &mut StepBuffers) {
        let c = self.cfg.clone();
        for i in 0..self.num_envs() {
            let d0 = self.dist(i);
            let mut a2 = 0.0;
            for k in 0..3 {
                let a = (actions[i * 3 + k] as f64).clamp(-1.0, 1.0);
                a2 += a * a;
                self.s.vel_m_s[i][k] += c.max_accel_m_s2 * a * c.dt_s;
                self.s.pos_m[i][k] += self.s.vel_m_s[i][k] * c.dt_s;
            }
            self.s.steps[i] += 1;
            let d1 = self.dist(i);
            let mut r = c.progress_weight * (d0 - d1) - c.action_cost * a2;
            let success = d1 < c.goal_radius_m;
            let crashed = self.s.pos_m[i].iter().any(|p| p.abs() > c.bound_m);
            if success {
                r += c.success_bonus;
            } else if crashed {
                r -= c.crash_penalty;
            }
            let terminated = success || crashed;
            let truncated = !terminated && self.s.steps[i] >= c.max_steps;
            out.reward[i] = r as f32;
            out.terminated[i] = terminated;
            out.truncated[i] = truncated;
            if terminated || truncated {
                self.write_obs(i, &mut out.final_obs[i * 6..(i + 1) * 6]);
                self.s.ended += 1;
                self.s.succeeded += success as u64;
                self.s.final_dist_sum_m += d1;
                self.reset_one(i);
            }
            self.write_obs(i, &mut out.obs[i * 6..(i + 1) * 6]);
        }
    }
    fn take_metrics(&mut self) -> Vec<(String, f64)> {
        let n = self.s.ended.max(1) as f64;
        let m = vec![
            ("pm_success_rate".to_string(), if self.s.ended == 0 { f64::NAN } else { self.s.succeeded as f64 / n }),
            ("pm_final_dist_m".to_string(), if self.s.ended == 0 { f64::NAN } else { self.s.final_dist_sum_m / n }),
        ];
        self.s.ended = 0;
        self.s.succeeded = 0;
        self.s.final_dist_sum_m = 0.0;
        m
    }
    fn save_state(&self) -> Vec<u8> {
        serde_json::to_vec(&self.s).expect("point-mass state is always serialisable")
    }
    fn load_state(&mut self, bytes: &[u8]) -> Result<(), String> {
        let s: State = serde_json::from_slice(bytes).map_err(|e| format!("point-mass state: {e}"))?;
        if s.steps.len() != self.num_envs() {
            return Err(format!("point-mass state has {} envs, this env has {}", s.steps.len(), self.num_envs()));
        }
        self.s = s;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pushing_towards_the_goal_reaches_it_and_state_round_trips() {
        let mut env = PointMassEnv::new(PointMassConfig::default(), 4, 1).unwrap();
        let mut obs = vec![0.0; 24];
        env.reset_all(&mut obs);
        let mut buf = StepBuffers::new(4, 6);
        let mut successes = 0;
        let saved = env.save_state();
        for _ in 0..60 {
            // PD law: accelerate towards the goal, damp velocity.
            let act: Vec<f32> = (0..4)
                .flat_map(|i| (0..3).map(move |k| (i, k)))
                .map(|(i, k)| 2.0 * obs[i * 6 + k] - 0.8 * obs[i * 6 + 3 + k])
                .collect();
            env.step(&act, &mut buf);
            for i in 0..4 {
                if buf.terminated[i] {
                    successes += 1;
                    let d: f32 = buf.final_obs[i * 6..i * 6 + 3].iter().map(|x| x * x).sum::<f32>().sqrt();
                    assert!(d < 0.2, "terminal obs must be the pre-reset one, d = {d}");
                }
            }
            obs.copy_from_slice(&buf.obs);
        }
        assert!(successes >= 4, "{successes}");
        let m = env.take_metrics();
        assert_eq!(m[0].0, "pm_success_rate");
        assert!(m[0].1 > 0.5);
        // Restoring the saved state replays the same trajectory.
        let mut env2 = PointMassEnv::new(PointMassConfig::default(), 4, 99).unwrap();
        env2.load_state(&saved).unwrap();
        let mut b1 = StepBuffers::new(4, 6);
        let mut b2 = StepBuffers::new(4, 6);
        let mut env1 = PointMassEnv::new(PointMassConfig::default(), 4, 99).unwrap();
        env1.load_state(&saved).unwrap();
        for _ in 0..150 {
            env1.step(&[0.3; 12], &mut b1);
            env2.step(&[0.3; 12], &mut b2);
            assert_eq!(b1, b2);
        }
        assert!(env2.load_state(b"garbage").is_err());
    }

    #[test]
    fn bad_config_names_field() {
        let c = PointMassConfig { goal_max_dist_m: 10.0, ..Default::default() };
        assert!(c.validate().unwrap_err().to_string().contains("goal_max_dist_m"));
    }
}
