//! The start-distance curriculum (paper section 4.3.4).
//!
//! Four stages sample the start position uniformly in ±1, ±5, ±10, ±20 m per axis around the goal.
//! The stage steps up when the RMSE of the final position error (distance from the goal at the end
//! of an episode) over the latest `window_episodes` finished episodes that *started in the current
//! stage* falls below `promote_rmse_m`. Counting only episodes of the current stage keeps episodes
//! started under the easier range from promoting the next stage too early. The window is checked
//! after every environment step, in environment order, so promotion is deterministic; it is emptied
//! at each promotion. With the curriculum disabled the last stage's range is used from the start (the
//! paper's ablation).

use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// The `[task.curriculum]` table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CurriculumConfig {
    /// Use the curriculum; `false` trains at the last stage's range from the start.
    pub enabled: bool,
    /// Start-position half-range per axis of each stage [m].
    pub ranges_m: Vec<f64>,
    /// Step up when the final-position RMSE over the window is below this [m].
    pub promote_rmse_m: f64,
    /// Number of finished episodes in the window [episodes].
    pub window_episodes: usize,
}

impl Default for CurriculumConfig {
    fn default() -> Self {
        Self { enabled: true, ranges_m: vec![1.0, 5.0, 10.0, 20.0], promote_rmse_m: 2.0, window_episodes: 100 }
    }
}

impl CurriculumConfig {
    /// Checks every value; the error names the offending field.
    pub fn validate(&self) -> Result<(), crate::TaskError> {
        use crate::TaskError::Invalid;
        if self.ranges_m.is_empty() {
            return Err(Invalid { field: "task.curriculum.ranges_m", reason: "needs at least one stage".into() });
        }
        if self.ranges_m.iter().any(|r| !r.is_finite() || *r < 0.0) {
            return Err(Invalid {
                field: "task.curriculum.ranges_m",
                reason: format!("must be finite and ≥ 0, got {:?}", self.ranges_m),
            });
        }
        if !(self.promote_rmse_m.is_finite() && self.promote_rmse_m > 0.0) {
            return Err(Invalid {
                field: "task.curriculum.promote_rmse_m",
                reason: format!("must be > 0, got {}", self.promote_rmse_m),
            });
        }
        if self.window_episodes == 0 {
            return Err(Invalid { field: "task.curriculum.window_episodes", reason: "must be ≥ 1".into() });
        }
        Ok(())
    }
}

/// Curriculum state: the stage and the window of final errors. Serialised into checkpoints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Curriculum {
    /// The configuration it runs with.
    pub cfg: CurriculumConfig,
    /// Current stage, 0-based.
    pub stage: usize,
    /// Final position errors [m] of the latest finished episodes of this stage.
    pub window: VecDeque<f64>,
    /// Environment steps at which each promotion happened (index i: promotion to stage i+1).
    pub promoted_at_steps: Vec<u64>,
}

impl Curriculum {
    /// Starts at stage 0, or at the last stage when the curriculum is disabled.
    pub fn new(cfg: CurriculumConfig) -> Self {
        let stage = if cfg.enabled { 0 } else { cfg.ranges_m.len() - 1 };
        Self { cfg, stage, window: VecDeque::new(), promoted_at_steps: Vec::new() }
    }

    /// Start half-range per axis of the current stage [m].
    pub fn range_m(&self) -> f64 {
        self.cfg.ranges_m[self.stage]
    }

    /// Whether the last stage has been reached.
    pub fn is_last(&self) -> bool {
        self.stage + 1 >= self.cfg.ranges_m.len()
    }

    /// RMSE of the window [m] (NaN when empty).
    pub fn rmse_m(&self) -> f64 {
        if self.window.is_empty() {
            return f64::NAN;
        }
        (self.window.iter().map(|e| e * e).sum::<f64>() / self.window.len() as f64).sqrt()
    }

    /// Records one finished episode that started in `episode_stage`; returns true on promotion.
    pub fn record(&mut self, episode_stage: usize, final_error_m: f64, env_steps: u64) -> bool {
        if episode_stage != self.stage || !self.cfg.enabled {
            return false;
        }
        let e = if final_error_m.is_finite() { final_error_m } else { f64::MAX.sqrt() };
        self.window.push_back(e);
        while self.window.len() > self.cfg.window_episodes {
            self.window.pop_front();
        }
        if !self.is_last() && self.window.len() == self.cfg.window_episodes && self.rmse_m() < self.cfg.promote_rmse_m {
            self.stage += 1;
            self.window.clear();
            self.promoted_at_steps.push(env_steps);
            return true;
        }
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn promotes_only_on_a_full_window_below_threshold() {
        let mut c = Curriculum::new(CurriculumConfig { window_episodes: 4, ..Default::default() });
        assert_eq!(c.range_m(), 1.0);
        for _ in 0..3 {
            assert!(!c.record(0, 0.5, 10));
        }
        assert!(c.record(0, 0.5, 11));
        assert_eq!(c.stage, 1);
        assert_eq!(c.range_m(), 5.0);
        assert!(c.window.is_empty());
        assert_eq!(c.promoted_at_steps, vec![11]);
        // Episodes that started in stage 0 no longer count.
        for _ in 0..10 {
            assert!(!c.record(0, 0.0, 12));
        }
        // RMSE of [1, 1, 1, 3] = sqrt(12/4) = 1.73 < 2: promotes; [1,1,3,3] = sqrt(5) = 2.24 would not.
        for e in [3.0, 3.0, 1.0, 1.0] {
            c.record(1, e, 20);
        }
        assert_eq!(c.stage, 1, "rmse {}", c.rmse_m());
        c.record(1, 1.0, 21); // window now [3, 1, 1, 1]
        assert_eq!(c.stage, 2);
    }

    #[test]
    fn last_stage_stays_and_disabled_starts_there() {
        let mut c = Curriculum::new(CurriculumConfig { window_episodes: 1, ..Default::default() });
        for s in 0..3 {
            assert!(c.record(s, 0.0, 0));
        }
        assert!(c.is_last());
        assert!(!c.record(3, 0.0, 0));
        assert_eq!(c.stage, 3);
        let d = Curriculum::new(CurriculumConfig { enabled: false, ..Default::default() });
        assert_eq!(d.range_m(), 20.0);
    }

    #[test]
    fn non_finite_errors_block_promotion() {
        let mut c = Curriculum::new(CurriculumConfig { window_episodes: 2, ..Default::default() });
        c.record(0, f64::NAN, 0);
        assert!(!c.record(0, 0.0, 0));
        assert_eq!(c.stage, 0);
    }

    #[test]
    fn validate_names_fields() {
        let bad = CurriculumConfig { ranges_m: vec![], ..Default::default() };
        assert!(format!("{}", bad.validate().unwrap_err()).contains("ranges_m"));
        let bad = CurriculumConfig { promote_rmse_m: -1.0, ..Default::default() };
        assert!(format!("{}", bad.validate().unwrap_err()).contains("promote_rmse_m"));
    }
}
