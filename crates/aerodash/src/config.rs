//! The one configuration tree of Aerodash.
//!
//! A run's configuration is built in three layers: the defaults of every section (each crate owns
//! its section's struct and documents every field with its unit), then a TOML file given with
//! `--config FILE`, then `--set a.b=value` overrides in the order given. Every table rejects unknown
//! keys, and the error names the full path of the offending key. The resolved tree is written next
//! to every run's output (`config.resolved.toml`).

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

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
                    .with_context(|| format!("cannot read config file {}", path.display()))?;
                text.parse::<toml::Table>()
                    .with_context(|| format!("malformed TOML in config file {}", path.display()))?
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
        Self::from_table(table).with_context(|| format!("invalid configuration ({source})"))
    }

    /// Deserialises a TOML table, naming the full key path of any error.
    pub fn from_table(table: toml::Table) -> Result<Self> {
        let value = toml::Value::Table(table);
        let cfg: Config = serde_path_to_error::deserialize(value).map_err(|e| {
            let path = e.path().to_string();
            anyhow::anyhow!("at key `{}`: {}", path, e.into_inner())
        })?;
        Ok(cfg)
    }

    /// The resolved tree as TOML text.
    pub fn to_toml(&self) -> Result<String> {
        toml::to_string_pretty(self).context("cannot serialise the resolved config")
    }

    /// Writes `config.resolved.toml` into `dir` (created if needed).
    pub fn write_resolved(&self, dir: &Path) -> Result<()> {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create output directory {}", dir.display()))?;
        let path = dir.join("config.resolved.toml");
        std::fs::write(&path, self.to_toml()?).with_context(|| format!("cannot write {}", path.display()))
    }

    /// Writes the resolved tree beside the output file `out`, as `STEM.config.resolved.toml`
    /// (`flight.csv` → `flight.config.resolved.toml`). A per-file name, so that
    /// an output written into a policy or run directory never replaces that directory's own
    /// `config.resolved.toml` (the policy's training config), and two outputs in one directory keep
    /// a config each.
    pub fn write_resolved_beside(&self, out: &Path) -> Result<()> {
        let stem = out.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "out".into());
        let path = out.with_file_name(format!("{stem}.config.resolved.toml"));
        std::fs::write(&path, self.to_toml()?).with_context(|| format!("cannot write {}", path.display()))
    }
}

/// Applies one `a.b.c=value` override. The value is read as a TOML value (number, bool, string in
/// quotes, array, inline table); anything that does not parse as one is taken as a bare string.
pub fn apply_override(table: &mut toml::Table, item: &str) -> Result<()> {
    let Some((key, raw)) = item.split_once('=') else {
        bail!("--set expects key.path=value, got `{item}`");
    };
    let key = key.trim();
    if key.is_empty() || key.split('.').any(|p| p.is_empty()) {
        bail!("--set: empty key segment in `{key}`");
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
            _ => bail!("--set {key}: `{}` is not a table", parts[..=i].join(".")),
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
        let msg = format!("{err:#}");
        assert!(msg.contains("no_such_key"), "{msg}");
        let err = Config::load(None, &["nosection.x=1".into()]).unwrap_err();
        assert!(format!("{err:#}").contains("nosection"));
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
        assert_eq!(shipped.task, default.task);
        assert_eq!(shipped.sim, default.sim);
        assert_eq!(shipped.nn, default.nn);
    }

    #[test]
    fn defaults_round_trip() {
        let cfg = Config::default();
        let text = cfg.to_toml().unwrap();
        let back = Config::from_table(text.parse().unwrap()).unwrap();
        assert_eq!(cfg, back);
    }
}
