//! The inputs and statistics of `aerodash report` besides its flights: a training run's
//! `metrics.csv` (the curriculum ablation's curves) and the small statistics the report tabulates.

use crate::flight::FlightResult;
use crate::EvalError;

/// The columns of a training run's `metrics.csv` (one row per PPO iteration; written by
/// `ppo::Trainer`, leading columns `ppo::METRIC_COLUMNS`, then the environment's metrics such as
/// `stage`). Unparsable cells are NaN.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainingMetrics {
    /// Column names from the header, in file order.
    pub columns: Vec<String>,
    /// Data rows, one per PPO iteration, each with one value per column.
    pub rows: Vec<Vec<f64>>,
}

impl TrainingMetrics {
    /// Parses the CSV text; `origin` (the file name) goes into errors. Needs a header with
    /// `env_steps` and at least one data row.
    pub fn parse(text: &str, origin: &str) -> Result<Self, EvalError> {
        let mut lines = text.lines().filter(|l| !l.trim().is_empty());
        let header = lines.next().ok_or_else(|| bad(format!("{origin}: empty metrics file")))?;
        let columns: Vec<String> = header.split(',').map(|c| c.trim().to_string()).collect();
        if !columns.iter().any(|c| c == "env_steps") {
            return Err(bad(format!("{origin}: no `env_steps` column in the header")));
        }
        let rows: Vec<Vec<f64>> =
            lines.map(|l| l.split(',').map(|v| v.trim().parse::<f64>().unwrap_or(f64::NAN)).collect()).collect();
        if rows.is_empty() {
            return Err(bad(format!("{origin}: no rows")));
        }
        Ok(Self { columns, rows })
    }

    /// Reads and parses `path`.
    pub fn read(path: &std::path::Path) -> Result<Self, EvalError> {
        let text = std::fs::read_to_string(path).map_err(|e| bad(format!("cannot read {}: {e}", path.display())))?;
        Self::parse(&text, &path.display().to_string())
    }

    fn index(&self, name: &str) -> Option<usize> {
        self.columns.iter().position(|c| c == name)
    }

    /// `(env_steps, column)` for every row with both finite; `None` without that column.
    pub fn series(&self, column: &str) -> Option<Vec<(f64, f64)>> {
        let (x, y) = (self.index("env_steps")?, self.index(column)?);
        Some(
            self.rows
                .iter()
                .filter(|r| r.len() > x.max(y) && r[x].is_finite() && r[y].is_finite())
                .map(|r| (r[x], r[y]))
                .collect(),
        )
    }

    /// The last finite value of `column`.
    pub fn last(&self, column: &str) -> Option<f64> {
        let i = self.index(column)?;
        self.rows.iter().rev().filter_map(|r| r.get(i).copied()).find(|v| v.is_finite())
    }

    /// For each value the `stage` column takes, the first `env_steps` at which it does (the
    /// curriculum's step-ups); empty without a `stage` column.
    pub fn stage_starts(&self) -> Vec<(f64, f64)> {
        let mut out: Vec<(f64, f64)> = Vec::new();
        for (steps, stage) in self.series("stage").unwrap_or_default() {
            if out.last().is_none_or(|l| l.0 != stage) {
                out.push((stage, steps));
            }
        }
        out
    }
}

fn bad(reason: String) -> EvalError {
    EvalError::Invalid { field: "metrics.csv", reason }
}

/// The time ratios of the flights that arrived, in order.
pub fn arrived_ratios(results: &[FlightResult]) -> Vec<f64> {
    results.iter().filter_map(|r| r.time_ratio).collect()
}

/// The time ratios of the flights that succeeded, in order.
pub fn successful_ratios(results: &[FlightResult]) -> Vec<f64> {
    results.iter().filter(|r| r.success).filter_map(|r| r.time_ratio).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    const CSV: &str =
        "iteration,env_steps,ep_return_mean,stage\n1,100,-5.0,0\n2,200,x,0\n3,300,-3.0,1\n4,400,-2.0,1\n5,500,-1.5,2\n";

    #[test]
    fn parses_series_last_and_stages() {
        let m = TrainingMetrics::parse(CSV, "m.csv").unwrap();
        assert_eq!(
            m.series("ep_return_mean").unwrap(),
            vec![(100.0, -5.0), (300.0, -3.0), (400.0, -2.0), (500.0, -1.5)]
        );
        assert_eq!(m.series("nope"), None);
        assert_eq!(m.last("ep_return_mean"), Some(-1.5));
        assert_eq!(m.stage_starts(), vec![(0.0, 100.0), (1.0, 300.0), (2.0, 500.0)]);
    }

    #[test]
    fn refuses_files_without_steps_or_rows() {
        for (text, needle) in [("", "empty"), ("a,b\n1,2\n", "env_steps"), ("env_steps,x\n", "no rows")] {
            let e = TrainingMetrics::parse(text, "m.csv").unwrap_err().to_string();
            assert!(e.contains(needle) && e.contains("m.csv"), "{e}");
        }
    }
}
