//! What `fly` and `eval` share: choosing and building a controller, loading a policy directory.

use crate::Global;
use anyhow::{bail, Context, Result};
use eval::{Controller, EvalError};
use setup::Config;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Which controller flies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ControllerKind {
    /// NMPC tracking a PMM minimum-time plan (the paper's baseline).
    Nmpc,
    /// The learned policy (needs --policy DIR).
    Policy,
    /// NMPC tracking a PMM plan re-made from the measured state at every control step (the
    /// expert of `aerodash imitate`).
    NmpcReplan,
}

impl ControllerKind {
    /// The name results carry.
    pub fn name(self) -> &'static str {
        match self {
            ControllerKind::Nmpc => "nmpc",
            ControllerKind::Policy => "policy",
            ControllerKind::NmpcReplan => "nmpc-replan",
        }
    }
}

/// Controller options shared by `fly` and `eval`.
#[derive(Debug, Clone, clap::Args)]
pub struct ControllerArgs {
    /// The controller to fly.
    #[arg(long, value_enum)]
    pub controller: ControllerKind,
    /// Policy directory (policy.safetensors + config.resolved.toml), or a policy file (a run's
    /// `snapshots/policy_N.safetensors` finds the run's config), for --controller policy.
    #[arg(long, value_name = "DIR")]
    pub policy: Option<PathBuf>,
    /// Per-axis velocity limit of the PMM plan the NMPC tracks [m/s] (the paper's "reduced
    /// velocity" variant); default: `pmm.max_vel_mps`. The time ratio is always against the
    /// unreduced PMM time.
    #[arg(long, value_name = "V")]
    pub pmm_max_vel: Option<f64>,
}

/// The config of a run: for a policy without an explicit `--config`, the policy's own training
/// config (same vehicle, step, action scaling), with `--set` overrides on top.
pub fn resolve_config(global: &Global, args: &ControllerArgs) -> Result<Config> {
    if args.controller == ControllerKind::Policy && global.config.is_none() {
        if let Some(path) = training_config_of(policy_dir(args)?) {
            return Ok(Config::load(Some(&path), &global.set)?);
        }
    }
    global.config()
}

/// The training config of a policy: `DIR/config.resolved.toml` for a policy directory; for a
/// policy file, the one beside it or, for a snapshot (`RUN/snapshots/policy_N.safetensors`), the
/// run's.
pub fn training_config_of(path: &Path) -> Option<PathBuf> {
    let name = "config.resolved.toml";
    let candidates: Vec<PathBuf> = if path.is_file() {
        path.ancestors().skip(1).take(2).map(|d| d.join(name)).collect()
    } else {
        vec![path.join(name)]
    };
    candidates.into_iter().find(|p| p.is_file())
}

fn policy_dir(args: &ControllerArgs) -> Result<&Path> {
    match &args.policy {
        Some(p) => Ok(p.as_path()),
        None => bail!("--controller policy needs --policy DIR"),
    }
}

/// The scenarios of `--scenarios FILE`, or the built-in paper shapes without it, with a name of
/// where they came from for messages.
pub fn scenarios(file: Option<&Path>) -> Result<(Vec<eval::FlightTask>, String)> {
    match file {
        None => Ok((eval::paper_shapes(), "data/scenarios/paper_shapes.json".to_string())),
        Some(f) => {
            let text = std::fs::read_to_string(f)
                .with_context(|| format!("--scenarios: cannot read the scenarios file {}", f.display()))?;
            let all = eval::parse_scenarios(&text).with_context(|| format!("--scenarios {}", f.display()))?;
            Ok((all, f.display().to_string()))
        }
    }
}

/// Simulator steps per control step, and a factory of fresh controllers.
pub type Factory = Box<dyn Fn() -> Result<Box<dyn Controller>, EvalError> + Sync>;

pub fn factory(cfg: &Config, args: &ControllerArgs) -> Result<(usize, Factory)> {
    cfg.eval.validate()?;
    let nominal = cfg.sim.resolve_vehicle().context("sim.vehicle")?;
    match args.controller {
        ControllerKind::Nmpc => {
            let mut limits = pmm::Limits::from_config(&cfg.pmm);
            if let Some(v) = args.pmm_max_vel {
                if !(v.is_finite() && v > 0.0) {
                    bail!("--pmm-max-vel must be a positive speed in m/s, got {v}");
                }
                limits.max_vel_mps = v;
            }
            limits.validate().context("PMM limits")?;
            cfg.mpc.validate().context("[mpc]")?;
            let model = eval::mpc_model_for(&nominal, &cfg.mpc.model, cfg.sim.gravity_mps2);
            // Fail early on a bad model rather than once per task.
            mpc::Nmpc::new(&cfg.mpc, model.clone()).context("[mpc]")?;
            let (mcfg, pcfg) = (cfg.mpc.clone(), cfg.pmm.clone());
            let substeps = cfg.eval.substeps(cfg.sim.dt_s)?;
            Ok((
                substeps,
                Box::new(move || {
                    Ok(Box::new(eval::NmpcController::new(&mcfg, model.clone(), limits, pcfg.clone())?)
                        as Box<dyn Controller>)
                }),
            ))
        }
        ControllerKind::NmpcReplan => {
            let limits = pmm::Limits::from_config(&cfg.pmm);
            limits.validate().context("PMM limits")?;
            cfg.mpc.validate().context("[mpc]")?;
            let model = eval::mpc_model_for(&nominal, &cfg.mpc.model, cfg.sim.gravity_mps2);
            mpc::Nmpc::new(&cfg.mpc, model.clone()).context("[mpc]")?;
            let mcfg = cfg.mpc.clone();
            let radius = cfg.eval.waypoint_switch_radius_m;
            let substeps = cfg.eval.substeps(cfg.sim.dt_s)?;
            Ok((
                substeps,
                Box::new(move || {
                    Ok(Box::new(eval::ReplanningNmpc::new(&mcfg, model.clone(), limits, radius)?)
                        as Box<dyn Controller>)
                }),
            ))
        }
        ControllerKind::Policy => {
            let dir = policy_dir(args)?;
            let policy = Arc::new(load_weights(dir)?);
            let (_, f_max) = nominal.motor_thrust_range_n();
            let map = task::ActionMap::new(&cfg.task.action, 4.0 * f_max / nominal.mass_kg, cfg.sim.gravity_mps2)?;
            let radius = cfg.eval.waypoint_switch_radius_m;
            eval::PolicyController::new(policy.clone(), map, radius)?;
            Ok((
                cfg.task.substeps,
                Box::new(move || {
                    Ok(Box::new(eval::PolicyController::new(policy.clone(), map, radius)?) as Box<dyn Controller>)
                }),
            ))
        }
    }
}

/// A saved policy with everything needed to turn its output into commands: the action map, the
/// resolved config and the nominal vehicle it was trained for.
pub struct LoadedPolicy {
    pub policy: nn::GaussianPolicy,
    pub action_map: task::ActionMap,
    pub config: Config,
    pub vehicle: sim::VehicleParams,
    /// The policy.safetensors file read.
    pub file: PathBuf,
}

/// The weights file of a policy path: the path itself when it is a file, else DIR/policy.safetensors.
pub fn policy_file(path: &Path) -> PathBuf {
    if path.is_file() {
        path.to_path_buf()
    } else {
        path.join("policy.safetensors")
    }
}

/// The `nn` policy at a policy path ([`policy_file`]), with the file named in the error.
pub fn load_weights(path: &Path) -> Result<nn::GaussianPolicy> {
    let file = policy_file(path);
    nn::GaussianPolicy::load(&file).with_context(|| format!("cannot load the policy {}", file.display()))
}

/// Loads a policy directory (policy.safetensors + config.resolved.toml) or a policy.safetensors
/// file. Without `--config`, the config is the one trained with (config.resolved.toml in the
/// directory, beside the file, or one directory up for a run's snapshot), with `--set` overrides on top; the action map is built from it
/// as [`factory`] does for `--controller policy`.
pub fn load_policy(global: &Global, path: &Path) -> Result<LoadedPolicy> {
    if !path.exists() {
        bail!("--policy {}: no such file or directory", path.display());
    }
    let file = policy_file(path);
    let config = match training_config_of(path) {
        Some(resolved) if global.config.is_none() => Config::load(Some(&resolved), &global.set)?,
        _ => global.config()?,
    };
    let policy = load_weights(path)?;
    let vehicle = config.sim.resolve_vehicle().context("sim.vehicle")?;
    let (_, f_max) = vehicle.motor_thrust_range_n();
    let action_map = task::ActionMap::new(&config.task.action, 4.0 * f_max / vehicle.mass_kg, config.sim.gravity_mps2)?;
    Ok(LoadedPolicy { policy, action_map, config, vehicle, file })
}

#[cfg(test)]
mod tests {
    use super::training_config_of;

    #[test]
    fn training_config_is_found_for_a_directory_a_file_and_a_snapshot() {
        let run = std::env::temp_dir().join(format!("aerodash_cfg_of_{}", std::process::id()));
        let snaps = run.join("snapshots");
        std::fs::create_dir_all(&snaps).unwrap();
        let cfg = run.join("config.resolved.toml");
        let (pol, snap) = (run.join("policy.safetensors"), snaps.join("policy_000000000256.safetensors"));
        for f in [&pol, &snap] {
            std::fs::write(f, b"x").unwrap();
        }
        assert_eq!(training_config_of(&run), None);
        std::fs::write(&cfg, "").unwrap();
        assert_eq!(training_config_of(&run).as_deref(), Some(cfg.as_path()));
        assert_eq!(training_config_of(&pol).as_deref(), Some(cfg.as_path()));
        assert_eq!(training_config_of(&snap).as_deref(), Some(cfg.as_path()));
        // A config beside the snapshot wins over the run's.
        let near = snaps.join("config.resolved.toml");
        std::fs::write(&near, "").unwrap();
        assert_eq!(training_config_of(&snap).as_deref(), Some(near.as_path()));
        std::fs::remove_dir_all(&run).ok();
    }
}
