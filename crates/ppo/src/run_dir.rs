//! The run directory's files: configuration text, `metrics.csv`, policy snapshots.
//!
//! Layout:
//! - `config.resolved.toml`: the resolved configuration tree (text given by the caller).
//! - `metrics.csv`: one row per iteration, columns [`crate::METRIC_COLUMNS`] then the
//!   environment's metrics.
//! - `checkpoint.safetensors`: a [`crate::Checkpoint`] (written atomically).
//! - `policy.safetensors`: the policy artefact (`nn::GaussianPolicy`), written with each checkpoint.
//! - `snapshots/policy_<env steps>.safetensors`: a kept copy of the policy every
//!   `snapshot_every_iters` iterations (0 = none).

use crate::metrics::IterationRecord;
use crate::PpoError;
use std::path::{Path, PathBuf};

/// The checkpoint's file name inside a run directory.
pub const CHECKPOINT_FILE: &str = "checkpoint.safetensors";
/// The policy artefact's file name inside a run directory.
pub const POLICY_FILE: &str = "policy.safetensors";
/// Directory of the periodic policy snapshots inside a run directory.
pub const SNAPSHOT_DIR: &str = "snapshots";
/// The metrics file's name inside a run directory.
pub const METRICS_FILE: &str = "metrics.csv";
/// The resolved configuration's file name inside a run directory.
pub const CONFIG_FILE: &str = "config.resolved.toml";

pub(crate) fn io_err(path: &Path, source: std::io::Error) -> PpoError {
    PpoError::File { path: path.to_path_buf(), source }
}

/// A run directory.
#[derive(Debug, Clone)]
pub struct RunDir {
    root: PathBuf,
    /// Extra metadata entries written into every policy file (what the environment's
    /// observations and actions mean; supplied by the caller, who knows the environment).
    policy_metadata: Vec<(String, String)>,
}

impl RunDir {
    /// The run directory at `root` (nothing is created or read).
    pub fn new(root: &Path) -> Self {
        Self { root: root.to_path_buf(), policy_metadata: Vec::new() }
    }

    /// The directory's path.
    pub fn path(&self) -> &Path {
        &self.root
    }

    /// `checkpoint.safetensors`'s path.
    pub fn checkpoint_path(&self) -> PathBuf {
        self.root.join(CHECKPOINT_FILE)
    }

    /// `policy.safetensors`'s path.
    pub fn policy_path(&self) -> PathBuf {
        self.root.join(POLICY_FILE)
    }

    /// Creates the directory for a fresh run: refuses one that holds a checkpoint, writes
    /// `config.resolved.toml` and removes a stale `metrics.csv`.
    pub fn create(&self, config_toml: &str) -> Result<(), PpoError> {
        if self.checkpoint_path().exists() {
            return Err(PpoError::Config(format!(
                "{} already holds a run (use --resume to continue it, or another --out)",
                self.root.display()
            )));
        }
        std::fs::create_dir_all(&self.root).map_err(|e| io_err(&self.root, e))?;
        self.write_config(config_toml)?;
        match std::fs::remove_file(self.root.join(METRICS_FILE)) {
            Ok(()) => Ok(()),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
            Err(e) => Err(io_err(&self.root.join(METRICS_FILE), e)),
        }
    }

    /// Writes `config.resolved.toml`.
    pub fn write_config(&self, config_toml: &str) -> Result<(), PpoError> {
        let path = self.root.join(CONFIG_FILE);
        std::fs::write(&path, config_toml).map_err(|e| io_err(&path, e))
    }

    /// Appends `rec` to `metrics.csv` (with the header first when the file is new).
    pub fn append_metrics(&self, rec: &IterationRecord) -> Result<(), PpoError> {
        use std::io::Write;
        let path = self.root.join(METRICS_FILE);
        let mut s = String::new();
        if !path.exists() {
            s.push_str(&rec.csv_header());
            s.push('\n');
        }
        s.push_str(&rec.csv_row());
        s.push('\n');
        let mut f = std::fs::OpenOptions::new().create(true).append(true).open(&path).map_err(|e| io_err(&path, e))?;
        f.write_all(s.as_bytes()).map_err(|e| io_err(&path, e))
    }

    /// Drops the `metrics.csv` rows of iterations after `iteration` (a resumed run recomputes
    /// them identically).
    pub fn truncate_metrics(&self, iteration: u64) -> Result<(), PpoError> {
        let path = self.root.join(METRICS_FILE);
        let Ok(text) = std::fs::read_to_string(&path) else { return Ok(()) };
        let mut out = String::new();
        for (i, line) in text.lines().enumerate() {
            let keep = i == 0
                || line.split(',').next().and_then(|v| v.parse::<f64>().ok()).is_some_and(|it| it <= iteration as f64);
            if keep {
                out.push_str(line);
                out.push('\n');
            }
        }
        nn::io::write_atomic(&path, out.as_bytes())?;
        Ok(())
    }

    /// Sets the metadata entries every policy file of this run carries from now on.
    pub fn set_policy_metadata(&mut self, entries: Vec<(String, String)>) {
        self.policy_metadata = entries;
    }

    /// Writes `policy` as `policy.safetensors`, with the run's policy metadata.
    pub fn save_policy(&self, policy: &nn::GaussianPolicy) -> Result<(), PpoError> {
        Ok(policy.save_with_metadata(&self.policy_path(), &self.policy_metadata)?)
    }

    /// Writes `policy` as `snapshots/policy_<env steps, 12 digits>.safetensors` with the run's
    /// policy metadata; returns its path.
    pub fn save_snapshot(&self, policy: &nn::GaussianPolicy, env_steps: u64) -> Result<PathBuf, PpoError> {
        let dir = self.root.join(SNAPSHOT_DIR);
        std::fs::create_dir_all(&dir).map_err(|e| io_err(&dir, e))?;
        let path = dir.join(format!("policy_{env_steps:012}.safetensors"));
        policy.save_with_metadata(&path, &self.policy_metadata)?;
        Ok(path)
    }
}
