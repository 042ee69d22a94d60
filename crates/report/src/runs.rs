//! The training runs of the curriculum ablation (Fig. 2): their `metrics.csv`, whether their
//! configs had the curriculum on, and how the two configs differ.

use crate::ReportError;
use eval::TrainingMetrics;
use setup::Config;
use std::path::{Path, PathBuf};

/// A training run's curves and whether its config had the curriculum on.
pub(crate) struct Run {
    pub dir: PathBuf,
    pub metrics: TrainingMetrics,
    pub curriculum: Option<bool>,
    /// The run's resolved config as a TOML table, when readable (for the list of differences).
    pub config: Option<toml::Table>,
}

/// Reads the run in `dir` (its `metrics.csv`, and `config.resolved.toml` when there is a readable
/// one); errors name `flag` and the directory.
pub(crate) fn read_run(dir: &Path, flag: &str) -> Result<Run, ReportError> {
    let path = dir.join("metrics.csv");
    let metrics = TrainingMetrics::read(&path).map_err(ReportError::eval(format!("{flag} {}", dir.display())))?;
    let cfg_path = dir.join("config.resolved.toml");
    let loaded = cfg_path.is_file().then(|| Config::load(Some(&cfg_path), &[]).ok()).flatten();
    let curriculum = loaded.as_ref().map(|c| c.task.curriculum.enabled);
    let config = loaded.and_then(|c| c.to_toml().ok()).and_then(|t| t.parse::<toml::Table>().ok());
    Ok(Run { dir: dir.to_path_buf(), metrics, curriculum, config })
}

/// The leaf keys (dotted paths) whose values differ between two config tables, in key order,
/// with both values as TOML text (`—` where a key is missing on one side).
pub(crate) fn config_differences(a: &toml::Table, b: &toml::Table) -> Vec<(String, String, String)> {
    fn walk(prefix: &str, a: Option<&toml::Value>, b: Option<&toml::Value>, out: &mut Vec<(String, String, String)>) {
        match (a, b) {
            (Some(toml::Value::Table(x)), Some(toml::Value::Table(y))) => {
                let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
                for k in keys {
                    let path = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
                    walk(&path, x.get(k), y.get(k), out);
                }
            }
            (x, y) if x != y => {
                let show = |v: Option<&toml::Value>| v.map(|v| v.to_string()).unwrap_or_else(|| "—".into());
                out.push((prefix.to_string(), show(x), show(y)));
            }
            _ => {}
        }
    }
    let mut out = Vec::new();
    walk("", Some(&toml::Value::Table(a.clone())), Some(&toml::Value::Table(b.clone())), &mut out);
    out
}

#[cfg(test)]
mod tests {
    use super::config_differences;

    #[test]
    fn config_differences_lists_changed_added_and_removed_leaves() {
        let a: toml::Table =
            "[task.reward]\nk_acc = -0.05\nscale = 0.02\n[task.curriculum]\nenabled = true\n[ppo]\nseed = 1\n"
                .parse()
                .unwrap();
        let b: toml::Table = "[task.reward]\nk_acc = -0.15\nscale = 0.02\n[task.curriculum]\nenabled = false\n[ppo]\nseed = 1\nextra = [1, 2]\n".parse().unwrap();
        let d = config_differences(&a, &b);
        let keys: Vec<&str> = d.iter().map(|(k, _, _)| k.as_str()).collect();
        assert_eq!(keys, ["ppo.extra", "task.curriculum.enabled", "task.reward.k_acc"]);
        assert_eq!(d[0].1, "—");
        assert_eq!((d[2].1.as_str(), d[2].2.as_str()), ("-0.05", "-0.15"));
        assert!(config_differences(&a, &a).is_empty());
    }
}
