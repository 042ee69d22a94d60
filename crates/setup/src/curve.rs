//! The learning curve of a training run: the deterministic policy of every snapshot
//! (`RUN/snapshots/policy_<env steps>.safetensors`) flown on one fixed set of random tasks of the
//! run's full evaluation distribution (`[eval.random]`, randomised dynamics), against environment
//! steps and training wall time. `aerodash curve` writes it as `RUN/learning_curve.csv` and draws it.

use crate::{Config, SetupError};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// File name of the learning curve inside a run directory.
pub const CURVE_FILE: &str = "learning_curve.csv";

/// Header of [`CURVE_FILE`]; every row is [`CurvePoint::csv_row`].
pub const CURVE_HEADER: &str = "env_steps,wall_time_s,tasks,seed,success_rate,arrived_rate,out_of_bounds_rate,\
time_ratio_median,time_ratio_p90,final_error_median_m,final_heading_error_median_rad";

/// One snapshot's figures.
#[derive(Debug, Clone, PartialEq)]
pub struct CurvePoint {
    /// Environment steps of the snapshot.
    pub env_steps: u64,
    /// Training wall time at that step [s] (`metrics.csv`; NaN when the run has no row for it).
    pub wall_time_s: f64,
    /// Tasks flown (count).
    pub tasks: usize,
    /// Seed of the tasks and vehicles.
    pub seed: u64,
    /// Share of successful flights [0, 1].
    pub success_rate: f64,
    /// Share of flights that arrived [0, 1].
    pub arrived_rate: f64,
    /// Share of flights that left the bounds [0, 1].
    pub out_of_bounds_rate: f64,
    /// Median time ratio of the arrived flights (NaN if none).
    pub time_ratio_median: f64,
    /// 90th percentile of the time ratio (NaN if none).
    pub time_ratio_p90: f64,
    /// Median final position error [m].
    pub final_error_median_m: f64,
    /// Median final heading error [rad].
    pub final_heading_error_median_rad: f64,
}

impl CurvePoint {
    /// The row of [`CURVE_FILE`] (columns of [`CURVE_HEADER`]).
    pub fn csv_row(&self) -> String {
        format!(
            "{},{},{},{},{},{},{},{},{},{},{}",
            self.env_steps,
            self.wall_time_s,
            self.tasks,
            self.seed,
            self.success_rate,
            self.arrived_rate,
            self.out_of_bounds_rate,
            self.time_ratio_median,
            self.time_ratio_p90,
            self.final_error_median_m,
            self.final_heading_error_median_rad
        )
    }

    /// Parses a row of [`CURVE_FILE`]; `None` when it is not one.
    pub fn parse(row: &str) -> Option<Self> {
        let v: Vec<&str> = row.trim().split(',').collect();
        if v.len() != CURVE_HEADER.split(',').count() {
            return None;
        }
        let f = |i: usize| v[i].parse::<f64>().ok();
        Some(Self {
            env_steps: v[0].parse().ok()?,
            wall_time_s: f(1)?,
            tasks: v[2].parse().ok()?,
            seed: v[3].parse().ok()?,
            success_rate: f(4)?,
            arrived_rate: f(5)?,
            out_of_bounds_rate: f(6)?,
            time_ratio_median: f(7)?,
            time_ratio_p90: f(8)?,
            final_error_median_m: f(9)?,
            final_heading_error_median_rad: f(10)?,
        })
    }
}

/// The snapshots of a run directory, `(env steps, file)` in the order of their steps.
pub fn snapshots(run_dir: &Path) -> Result<Vec<(u64, PathBuf)>, SetupError> {
    let dir = run_dir.join("snapshots");
    let entries = std::fs::read_dir(&dir).map_err(|source| SetupError::ReadRun { path: dir.clone(), source })?;
    let mut out = Vec::new();
    for e in entries {
        let path = e.map_err(|source| SetupError::ReadRun { path: dir.clone(), source })?.path();
        let steps = path
            .file_name()
            .and_then(|n| n.to_str())
            .and_then(|n| n.strip_prefix("policy_")?.strip_suffix(".safetensors")?.parse::<u64>().ok());
        if let Some(s) = steps {
            out.push((s, path));
        }
    }
    out.sort();
    Ok(out)
}

/// Training wall time [s] at each environment-step count of the run's `metrics.csv` (empty when
/// the file is missing or unreadable: the curve then has no wall times).
pub fn wall_times(run_dir: &Path) -> BTreeMap<u64, f64> {
    eval::TrainingMetrics::read(&run_dir.join(ppo::run_dir::METRICS_FILE))
        .ok()
        .and_then(|m| m.series("wall_time_s"))
        .map(|s| s.into_iter().map(|(steps, t)| (steps as u64, t)).collect())
        .unwrap_or_default()
}

/// The rows already in `RUN/learning_curve.csv` (empty when there is none).
pub fn read_curve(run_dir: &Path) -> Vec<CurvePoint> {
    std::fs::read_to_string(run_dir.join(CURVE_FILE))
        .map(|t| t.lines().skip(1).filter_map(CurvePoint::parse).collect())
        .unwrap_or_default()
}

/// Flies the policy file `path` under `cfg` (the run's config) on `tasks` with randomised
/// dynamics drawn from `seed`, and summarises the flights.
pub fn evaluate_policy_file(
    cfg: &Config,
    path: &Path,
    tasks: &[eval::FlightTask],
    seed: u64,
) -> Result<eval::Summary, SetupError> {
    let (substeps, make) = crate::flight::policy_file_factory(cfg, path)?;
    let setup = eval::EvalSetup {
        sim_cfg: &cfg.sim,
        eval_cfg: &cfg.eval,
        limits: pmm::Limits::from_config(&cfg.pmm),
        pmm_cfg: &cfg.pmm,
        substeps,
        randomize_dynamics: true,
        seed,
    };
    let results = eval::evaluate(tasks, make.as_ref(), &setup).map_err(SetupError::Eval)?;
    Ok(eval::summarize(&results))
}

/// The curve point of a snapshot from its summary.
pub fn curve_point(env_steps: u64, wall_time_s: f64, seed: u64, s: &eval::Summary) -> CurvePoint {
    let nan = |x: Option<f64>| x.unwrap_or(f64::NAN);
    CurvePoint {
        env_steps,
        wall_time_s,
        tasks: s.n,
        seed,
        success_rate: s.success_rate,
        arrived_rate: s.arrived_rate,
        out_of_bounds_rate: s.out_of_bounds_rate,
        time_ratio_median: nan(s.median_time_ratio),
        time_ratio_p90: nan(s.p90_time_ratio),
        final_error_median_m: nan(s.final_position_error_m.p50),
        final_heading_error_median_rad: nan(s.final_heading_error_rad.p50),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_round_trip_and_malformed_rows_are_skipped() {
        let p = CurvePoint {
            env_steps: 2_000_000,
            wall_time_s: 123.5,
            tasks: 1000,
            seed: 3,
            success_rate: 0.25,
            arrived_rate: 0.9,
            out_of_bounds_rate: 0.001,
            time_ratio_median: 2.5,
            time_ratio_p90: f64::NAN,
            final_error_median_m: 0.3,
            final_heading_error_median_rad: 0.01,
        };
        let q = CurvePoint::parse(&p.csv_row()).unwrap();
        assert_eq!(q.csv_row(), p.csv_row());
        assert!(q.time_ratio_p90.is_nan());
        assert_eq!(CurvePoint::parse(CURVE_HEADER), None);
        assert_eq!(CurvePoint::parse("1,2,3"), None);
    }

    #[test]
    fn snapshots_are_found_in_step_order_and_wall_times_read_from_the_metrics() {
        let dir = std::env::temp_dir().join(format!("aerodash-curve-{}", std::process::id()));
        let snaps = dir.join("snapshots");
        std::fs::create_dir_all(&snaps).unwrap();
        for name in ["policy_000004000000.safetensors", "policy_000002000000.safetensors", "notes.txt"] {
            std::fs::write(snaps.join(name), b"").unwrap();
        }
        std::fs::write(dir.join("metrics.csv"), "iteration,env_steps,wall_time_s\n1,2000000,10.5\n2,4000000,21\n")
            .unwrap();
        let s = snapshots(&dir).unwrap();
        let w = wall_times(&dir);
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(s.iter().map(|(k, _)| *k).collect::<Vec<_>>(), vec![2_000_000, 4_000_000]);
        assert!(s[0].1.ends_with("policy_000002000000.safetensors"));
        assert_eq!(w.get(&4_000_000), Some(&21.0));
        assert!(snapshots(&dir).is_err(), "a run without snapshots is an error");
    }
}
