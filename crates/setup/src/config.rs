//! The one configuration tree of Aerodash.
//!
//! A run's configuration is built in three layers: the defaults of every section (each crate owns
//! its section's struct and documents every field with its unit), then a TOML file given with
//! `--config FILE`, then `--set a.b=value` overrides in the order given. Every table rejects unknown
//! keys, and the error names the full path of the offending key. The resolved tree is written next
//! to every run's output (`config.resolved.toml`).

use crate::SetupError;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The name of the resolved config written into run, policy and report directories.
pub const RESOLVED_FILE: &str = "config.resolved.toml";

type Result<T> = std::result::Result<T, SetupError>;

/// The whole configuration tree. Each field is one crate's section.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Which environment `aerodash train` trains on, and run-level settings.
    pub train: TrainSection,
    /// Simulator settings (vehicle, integration step, randomisation).
    pub sim: sim::SimConfig,
    /// PMM planner settings.
    pub pmm: pmm::PmmConfig,
    /// Neural-network settings.
    pub nn: nn::NnConfig,
    /// PPO trainer settings.
    pub ppo: ppo::PpoConfig,
    /// The learning task (observation, reward, curriculum).
    pub task: task::TaskConfig,
    /// The NMPC baseline.
    pub mpc: mpc::MpcConfig,
    /// Evaluation settings.
    pub eval: eval::EvalConfig,
    /// `aerodash imitate`: DAgger from the re-planning NMPC.
    pub imitate: imitate::ImitateConfig,
}

/// The `[train]` table: run-level choices of `aerodash train`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainSection {
    /// Environment to train on: `pointmass` (PPO's built-in test environment) or `quadrotor`.
    pub env: String,
}

impl Default for TrainSection {
    fn default() -> Self {
        Self { env: "pointmass".to_string() }
    }
}

impl Config {
    /// Builds the tree from defaults, an optional TOML file and `key.path=value` overrides.
    pub fn load(file: Option<&Path>, overrides: &[String]) -> Result<Self> {
        let mut table: toml::Table = match file {
            Some(path) => {
                let text = std::fs::read_to_string(path)
                    .map_err(|source| SetupError::Read { path: path.to_path_buf(), source })?;
                text.parse::<toml::Table>()
                    .map_err(|source| SetupError::Toml { what: format!("config file {}", path.display()), source })?
            }
            None => toml::Table::new(),
        };
        for item in overrides {
            apply_override(&mut table, item)?;
        }
        let source = match file {
            Some(p) => format!("config file {} with overrides", p.display()),
            None => "defaults with overrides".to_string(),
        };
        Self::from_table(table, &source)
    }

    /// Parses a stored config's text (a checkpoint's, a policy's), naming `what` in errors.
    pub fn from_text(text: &str, what: &str) -> Result<Self> {
        let table =
            text.parse::<toml::Table>().map_err(|source| SetupError::Toml { what: what.to_string(), source })?;
        Self::from_table(table, what)
    }

    /// Deserialises a TOML table, naming the full key path of any error and `source_name`, where
    /// the table came from.
    pub fn from_table(table: toml::Table, source_name: &str) -> Result<Self> {
        let value = toml::Value::Table(table);
        serde_path_to_error::deserialize(value).map_err(|e| SetupError::Invalid {
            source_name: source_name.to_string(),
            key: e.path().to_string(),
            message: e.into_inner().to_string(),
        })
    }

    /// The resolved tree as TOML text.
    pub fn to_toml(&self) -> Result<String> {
        toml::to_string_pretty(self).map_err(SetupError::Serialise)
    }

    /// Writes [`RESOLVED_FILE`] into `dir` (created if needed).
    pub fn write_resolved(&self, dir: &Path) -> Result<()> {
        std::fs::create_dir_all(dir).map_err(|source| SetupError::Write { path: dir.to_path_buf(), source })?;
        let path = dir.join(RESOLVED_FILE);
        std::fs::write(&path, self.to_toml()?).map_err(|source| SetupError::Write { path, source })
    }

    /// Writes the resolved tree beside the output file `out`, as `STEM.config.resolved.toml`
    /// (`flight.csv` → `flight.config.resolved.toml`). A per-file name, so that
    /// an output written into a policy or run directory never replaces that directory's own
    /// `config.resolved.toml` (the policy's training config), and two outputs in one directory keep
    /// a config each.
    pub fn write_resolved_beside(&self, out: &Path) -> Result<()> {
        let stem = out.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "out".into());
        let path = out.with_file_name(format!("{stem}.config.resolved.toml"));
        std::fs::write(&path, self.to_toml()?).map_err(|source| SetupError::Write { path, source })
    }
}

/// Applies one `a.b.c=value` override. The value is read as a TOML value (number, bool, string in
/// quotes, array, inline table); anything that does not parse as one is taken as a bare string.
pub fn apply_override(table: &mut toml::Table, item: &str) -> Result<()> {
    let bad = |reason: String| SetupError::Override { item: item.to_string(), reason };
    let Some((key, raw)) = item.split_once('=') else {
        return Err(bad("expected key.path=value".into()));
    };
    let key = key.trim();
    if key.is_empty() || key.split('.').any(|p| p.is_empty()) {
        return Err(bad(format!("empty key segment in `{key}`")));
    }
    let raw = raw.trim();
    let value: toml::Value = match format!("v = {raw}").parse::<toml::Table>() {
        Ok(mut t) => t.remove("v").expect("key v was just parsed"),
        Err(_) => toml::Value::String(raw.to_string()),
    };
    let parts: Vec<&str> = key.split('.').collect();
    let mut cur = table;
    for (i, part) in parts.iter().enumerate() {
        if i + 1 == parts.len() {
            cur.insert((*part).to_string(), value);
            break;
        }
        let entry = cur.entry((*part).to_string()).or_insert_with(|| toml::Value::Table(toml::Table::new()));
        cur = match entry {
            toml::Value::Table(t) => t,
            _ => return Err(bad(format!("`{}` is not a table", parts[..=i].join(".")))),
        };
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_key_is_named() {
        let err = Config::load(None, &["sim.no_such_key=1".into()]).unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("sim.no_such_key"), "{msg}");
        let err = Config::load(None, &["nosection.x=1".into()]).unwrap_err();
        assert!(err.to_string().contains("nosection"));
    }

    #[test]
    fn override_syntax_errors() {
        assert!(Config::load(None, &["novalue".into()]).is_err());
        assert!(Config::load(None, &["a..b=1".into()]).is_err());
    }

    /// The acceleration penalty is the one deliberate reward change of `configs/default.toml`
    /// (docs/TASK.md): the code default and `configs/paper.toml` keep the paper's K_a, and the
    /// shipped policy was trained with `configs/default.toml`'s reward, term for term.
    #[test]
    fn committed_configs_load_and_the_shipped_policy_used_the_default_reward() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let default = Config::load(Some(&root.join("configs/default.toml")), &[]).unwrap();
        let paper = Config::load(Some(&root.join("configs/paper.toml")), &[]).unwrap();
        assert_eq!(default.task.reward.k_acc, -0.05);
        assert_eq!(paper.task.reward.k_acc, -0.15);
        assert_eq!(Config::default().task.reward.k_acc, -0.15);
        let shipped = Config::load(Some(&root.join("policies/s2s/config.resolved.toml")), &[]).unwrap();
        // Its last stages trained with half the starts moving (policies/s2s/README.md, stage 4) and
        // 30 % of them near-vertical (stage 5).
        let mut task = default.task.clone();
        task.start.moving_share = 0.5;
        task.start.speed_max_mps = 3.0;
        task.start.vertical_share = 0.3;
        assert_eq!(shipped.task, task);
        // The shipped policy flies the vehicle it was trained on (docs/SIM.md), the rest is the default's.
        assert_eq!(shipped.sim, sim::SimConfig { vehicle: "a300-km-as-kappa".into(), ..default.sim });
        assert_eq!(shipped.nn, default.nn);
    }

    #[test]
    fn defaults_round_trip() {
        let cfg = Config::default();
        let text = cfg.to_toml().unwrap();
        let back = Config::from_text(&text, "test").unwrap();
        assert_eq!(cfg, back);
    }
}
