//! What a caller of [`crate::Trainer::run`] is told as the run goes (progress display, plots).

use crate::metrics::IterationRecord;
use std::path::Path;

/// Callbacks of [`crate::Trainer::run`]; every method has an empty default.
pub trait TrainObserver {
    /// Called once before the first iteration of a call to `run`, with the run's present step
    /// count and the step count it trains to.
    fn on_start(&mut self, _env_steps: u64, _total_env_steps: u64) {}
    /// Called after each iteration, once its row is in `metrics.csv` (and after the checkpoint and
    /// snapshot of that iteration, if any), with the run directory.
    fn on_iteration(&mut self, _rec: &IterationRecord, _run_dir: &Path) {}
    /// Called after each checkpoint (`checkpoint.safetensors` and `policy.safetensors` written).
    fn on_checkpoint(&mut self, _run_dir: &Path, _env_steps: u64) {}
    /// Called once at the end of a call to `run`, with whether any iteration ran.
    fn on_finish(&mut self, _run_dir: &Path, _trained: bool) {}
}

/// An observer that does nothing.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoObserver;

impl TrainObserver for NoObserver {}
