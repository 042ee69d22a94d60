//! From a resolved config to the controllers `fly`, `eval`, `imitate` and `report` fly, and the one
//! loader of a policy with the config it was trained with.

use crate::{Config, SetupError, RESOLVED_FILE};
use eval::{Controller, EvalError};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Which controller flies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ControllerKind {
    /// NMPC tracking a PMM minimum-time plan (the paper's baseline).
    Nmpc,
    /// The learned policy.
    Policy,
    /// NMPC tracking a PMM plan re-made from the measured state at every control step (the
    /// expert of `aerodash imitate`).
    NmpcReplan,
}

impl ControllerKind {
    /// Every kind, in the order the command line lists them.
    pub const ALL: [ControllerKind; 3] = [ControllerKind::Nmpc, ControllerKind::Policy, ControllerKind::NmpcReplan];

    /// The name on the command line and in results.
    pub fn name(self) -> &'static str {
        match self {
            ControllerKind::Nmpc => "nmpc",
            ControllerKind::Policy => "policy",
            ControllerKind::NmpcReplan => "nmpc-replan",
        }
    }
}

/// A controller to build: its kind, the policy path for [`ControllerKind::Policy`], and a reduced
/// per-axis velocity limit [m/s] of the PMM plan the NMPC tracks (the paper's "reduced velocity"
/// variant; the time ratio stays against the unreduced PMM time).
#[derive(Debug, Clone, PartialEq)]
pub struct ControllerChoice {
    /// Which controller.
    pub kind: ControllerKind,
    /// Policy directory or file (for `Policy`).
    pub policy: Option<PathBuf>,
    /// Per-axis velocity limit of the tracked PMM plan [m/s]; `None`: `pmm.max_vel_mps`.
    pub pmm_max_vel_mps: Option<f64>,
}

/// A factory of fresh controllers (one per flight, used from several threads).
pub type Factory = Box<dyn Fn() -> Result<Box<dyn Controller>, EvalError> + Sync>;

/// A policy with the configuration it flies under.
#[derive(Debug, Clone)]
pub struct LoadedPolicy {
    /// The network and what its inputs and outputs mean.
    pub bundle: task::PolicyBundle,
    /// The resolved config (the training config unless another was given), checked against the bundle.
    pub config: Config,
    /// The policy file read.
    pub file: PathBuf,
}

/// The weights file of a policy path: the path itself when it is a file, else `DIR/policy.safetensors`.
pub fn policy_file(path: &Path) -> PathBuf {
    if path.is_file() {
        path.to_path_buf()
    } else {
        path.join("policy.safetensors")
    }
}

/// The training config of a policy: `DIR/config.resolved.toml` for a policy directory; for a
/// policy file, the one beside it or, for a run's snapshot (`RUN/snapshots/policy_N.safetensors`),
/// the run's.
pub fn training_config_of(path: &Path) -> Option<PathBuf> {
    let candidates: Vec<PathBuf> = if path.is_file() {
        path.ancestors().skip(1).take(2).map(|d| d.join(RESOLVED_FILE)).collect()
    } else {
        vec![path.join(RESOLVED_FILE)]
    };
    candidates.into_iter().find(|p| p.is_file())
}

/// The config a policy flies under: `config_file` when given, else its training config
/// ([`training_config_of`]), else the defaults; `sets` (`key.path=value`) on top.
pub fn policy_config(path: &Path, config_file: Option<&Path>, sets: &[String]) -> Result<Config, SetupError> {
    match (config_file, training_config_of(path)) {
        (Some(f), _) => Config::load(Some(f), sets),
        (None, Some(trained)) => Config::load(Some(&trained), sets),
        (None, None) => Config::load(None, sets),
    }
}

/// Loads a policy directory or file ([`policy_file`]) with its config ([`policy_config`]) and
/// checks that the config flies the policy as it was trained: the same control period, vehicle and
/// action map as its bundle says. A difference is an error naming both values.
pub fn load_policy(path: &Path, config_file: Option<&Path>, sets: &[String]) -> Result<LoadedPolicy, SetupError> {
    if !path.exists() {
        return Err(SetupError::NoPolicy(path.to_path_buf()));
    }
    LoadedPolicy::with_config(path, policy_config(path, config_file, sets)?)
}

impl LoadedPolicy {
    /// Loads the policy at `path` ([`policy_file`]) to fly under `config`, checked as in [`load_policy`].
    pub fn with_config(path: &Path, config: Config) -> Result<Self, SetupError> {
        let file = policy_file(path);
        let bundle = task::PolicyBundle::load(&file).map_err(SetupError::Bundle)?;
        let lp = LoadedPolicy { bundle, config, file };
        lp.check()?;
        Ok(lp)
    }

    /// Loads the policy at `path` as the starting point of training on `config`'s vehicle
    /// (`imitate --init`): checked as in [`load_policy`] except that the vehicle may differ (the
    /// control period and the action map must not: they give the network's outputs their meaning).
    pub fn init_for_training(path: &Path, config: Config) -> Result<Self, SetupError> {
        let file = policy_file(path);
        let bundle = task::PolicyBundle::load(&file).map_err(SetupError::Bundle)?;
        let lp = LoadedPolicy { bundle, config, file };
        lp.check_outputs()?;
        Ok(lp)
    }

    fn check(&self) -> Result<(), SetupError> {
        self.check_outputs()?;
        let spec = &self.bundle.spec;
        let cfg = &self.config;
        let mismatch = |what: &'static str, file: String, config: String| {
            Err(SetupError::PolicyMismatch { path: self.file.clone(), what, file, config })
        };
        if cfg.sim.vehicle != spec.vehicle.name {
            return mismatch("vehicle (sim.vehicle)", spec.vehicle.name.clone(), cfg.sim.vehicle.clone());
        }
        let vehicle = cfg.sim.resolve_vehicle().map_err(SetupError::Sim)?;
        if let Some((field, file, config)) = first_difference(&spec.vehicle.params, &vehicle) {
            return mismatch(
                "vehicle parameters (sim.vehicle)",
                format!("{} with {field} = {file}", spec.vehicle.name),
                format!("{} with {field} = {config}", cfg.sim.vehicle),
            );
        }
        Ok(())
    }

    /// The control period and the action map.
    fn check_outputs(&self) -> Result<(), SetupError> {
        let spec = &self.bundle.spec;
        let cfg = &self.config;
        let mismatch = |what: &'static str, file: String, config: String| {
            Err(SetupError::PolicyMismatch { path: self.file.clone(), what, file, config })
        };
        let period = cfg.sim.dt_s * cfg.task.substeps as f64;
        if (period - spec.control_period_s).abs() > 1e-12 {
            return mismatch(
                "control period (sim.dt_s × task.substeps)",
                format!("{} s", spec.control_period_s),
                format!("{period} s"),
            );
        }
        let vehicle = cfg.sim.resolve_vehicle().map_err(SetupError::Sim)?;
        let map = task::action_map_for(&cfg.task.action, &vehicle).map_err(SetupError::Task)?;
        if map != spec.action_map {
            return mismatch(
                "action map ([task.action] for the vehicle)",
                format!("{:?}", spec.action_map),
                format!("{map:?}"),
            );
        }
        Ok(())
    }
}

/// The first field (in declaration order) in which two vehicles differ, with both values.
fn first_difference(a: &sim::VehicleParams, b: &sim::VehicleParams) -> Option<(String, String, String)> {
    let (ta, tb) = (a.to_toml_string(), b.to_toml_string());
    ta.lines().zip(tb.lines()).find(|(x, y)| x != y).map(|(x, y)| {
        let (key, va) = x.split_once(" = ").unwrap_or((x, ""));
        let vb = y.split_once(" = ").map(|p| p.1).unwrap_or(y);
        (key.to_string(), va.to_string(), vb.to_string())
    })
}

/// Simulator steps per control step, and a factory of fresh controllers of `choice` built from
/// `cfg` (for a policy, `policy` is the loaded policy; its config should be `cfg`).
pub fn controller_factory(
    cfg: &Config,
    choice: &ControllerChoice,
    policy: Option<&LoadedPolicy>,
) -> Result<(usize, Factory), SetupError> {
    cfg.eval.validate().map_err(SetupError::Eval)?;
    let nominal = cfg.sim.resolve_vehicle().map_err(SetupError::Sim)?;
    let substeps_eval = || cfg.eval.substeps(cfg.sim.dt_s).map_err(SetupError::Eval);
    match choice.kind {
        ControllerKind::Nmpc | ControllerKind::NmpcReplan => {
            let mut limits = pmm::Limits::from_config(&cfg.pmm);
            if let Some(v) = choice.pmm_max_vel_mps {
                if !(v.is_finite() && v > 0.0) {
                    return Err(SetupError::Argument {
                        flag: "--pmm-max-vel",
                        reason: format!("must be a positive speed in m/s, got {v}"),
                    });
                }
                limits.max_vel_mps = v;
            }
            limits.validate().map_err(SetupError::Pmm)?;
            cfg.mpc.validate().map_err(SetupError::Mpc)?;
            let model = eval::mpc_model_for(&nominal, &cfg.mpc.model, cfg.sim.gravity_mps2);
            // Fail early on a bad model rather than once per task.
            mpc::Nmpc::new(&cfg.mpc, model.clone()).map_err(SetupError::Mpc)?;
            let mcfg = cfg.mpc.clone();
            let substeps = substeps_eval()?;
            let make: Factory = if choice.kind == ControllerKind::Nmpc {
                let pcfg = cfg.pmm.clone();
                Box::new(move || {
                    Ok(Box::new(eval::NmpcController::new(&mcfg, model.clone(), limits, pcfg.clone())?)
                        as Box<dyn Controller>)
                })
            } else {
                let radius = cfg.eval.waypoint_switch_radius_m;
                let pcfg = cfg.pmm.clone();
                Box::new(move || {
                    Ok(Box::new(eval::ReplanningNmpc::new(&mcfg, model.clone(), limits, &pcfg, radius)?)
                        as Box<dyn Controller>)
                })
            };
            Ok((substeps, make))
        }
        ControllerKind::Policy => {
            let lp = policy.ok_or(SetupError::Argument {
                flag: "--policy",
                reason: "--controller policy needs --policy DIR".into(),
            })?;
            let net = Arc::new(lp.bundle.policy.clone());
            let map = lp.bundle.spec.action_map;
            let radius = cfg.eval.waypoint_switch_radius_m;
            let frame = eval::passing_frame(&cfg.eval, &cfg.pmm);
            eval::PolicyController::new(net.clone(), map, radius).map_err(SetupError::Eval)?;
            Ok((
                cfg.task.substeps,
                Box::new(move || {
                    Ok(Box::new(
                        eval::PolicyController::new(net.clone(), map, radius)?.with_passing_frame(frame.clone()),
                    ) as Box<dyn Controller>)
                }),
            ))
        }
    }
}

/// Simulator steps per control step and a factory of controllers flying the policy file `path`
/// under `cfg` (its training config), checked as in [`load_policy`].
pub(crate) fn policy_file_factory(cfg: &Config, path: &Path) -> Result<(usize, Factory), SetupError> {
    let lp = LoadedPolicy::with_config(path, cfg.clone())?;
    let choice =
        ControllerChoice { kind: ControllerKind::Policy, policy: Some(path.to_path_buf()), pmm_max_vel_mps: None };
    controller_factory(cfg, &choice, Some(&lp))
}

/// Length [s] of the flight of [`rest_point`], and the window at its end that is averaged [s].
pub const REST_POINT_FLIGHT_S: (f64, f64) = (10.0, 2.0);

/// The rest point ([`eval::rest_point`]) of the policy file `path` read with `cfg` (its training
/// config): on the nominal vehicle, at goal heading 0, over the last 2 s of a 10 s hover
/// ([`REST_POINT_FLIGHT_S`]). What `aerodash train` logs at every snapshot (`rest_point.csv`).
pub fn rest_point(cfg: &Config, path: &std::path::Path) -> Result<eval::RestPoint, SetupError> {
    let (substeps, make) = policy_file_factory(cfg, path)?;
    let mut c = make().map_err(SetupError::Eval)?;
    let vehicle = cfg.sim.resolve_vehicle().map_err(SetupError::Sim)?;
    let setup = eval::FlightSetup { vehicle, sim_cfg: &cfg.sim, eval_cfg: &cfg.eval, substeps, pmm_time_s: 0.0 };
    let (duration_s, window_s) = REST_POINT_FLIGHT_S;
    eval::rest_point(c.as_mut(), &setup, 0.0, duration_s, window_s).map_err(SetupError::Eval)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn training_config_is_found_for_a_directory_a_file_and_a_snapshot() {
        let run = std::env::temp_dir().join(format!("aerodash_cfg_of_{}", std::process::id()));
        let snaps = run.join("snapshots");
        std::fs::create_dir_all(&snaps).unwrap();
        let cfg = run.join(RESOLVED_FILE);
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
        let near = snaps.join(RESOLVED_FILE);
        std::fs::write(&near, "").unwrap();
        assert_eq!(training_config_of(&snap).as_deref(), Some(near.as_path()));
        std::fs::remove_dir_all(&run).ok();
    }

    #[test]
    fn a_vehicle_file_that_no_longer_matches_the_policy_is_refused_naming_the_field() {
        let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../policies/s2s/stage1");
        let dir = std::env::temp_dir().join(format!("aerodash_vehicle_mismatch_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let vehicle_file = dir.join("vehicle.toml");
        let name = vehicle_file.display().to_string();
        let mut b = task::PolicyBundle::load(&src.join("policy.safetensors")).unwrap();
        assert_eq!(b.spec.vehicle.params.torque_coeff_m, 0.012);
        b.spec.vehicle.name = name.clone();
        b.save(&dir.join("policy.safetensors")).unwrap();
        std::fs::copy(src.join(RESOLVED_FILE), dir.join(RESOLVED_FILE)).unwrap();
        let set = vec![format!("sim.vehicle={name:?}")];
        // The file as the policy was trained with: accepted; the same file with the a300's κ: refused.
        std::fs::write(&vehicle_file, b.spec.vehicle.params.to_toml_string()).unwrap();
        load_policy(&dir, None, &set).unwrap();
        std::fs::write(&vehicle_file, sim::VehicleParams::a300().to_toml_string()).unwrap();
        let e = load_policy(&dir, None, &set).unwrap_err().to_string();
        assert!(e.contains("vehicle parameters") && e.contains("torque_coeff_m = 0.012"), "{e}");
        assert!(e.contains(&format!("torque_coeff_m = {}", sim::params::MRS_A300_TORQUE_COEFF_M)), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn the_shipped_policy_loads_and_a_config_that_flies_it_otherwise_is_refused() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../policies/s2s");
        let lp = load_policy(&dir, None, &[]).unwrap();
        assert_eq!(lp.bundle.spec.vehicle.name, "a300-km-as-kappa");
        assert_eq!(lp.bundle.spec.control_period_s, 0.01);
        let e = load_policy(&dir, None, &["task.substeps=5".into()]).unwrap_err().to_string();
        assert!(e.contains("control period") && e.contains("0.01 s") && e.contains("0.005 s"), "{e}");
        let e = load_policy(&dir, None, &["task.action.rate_max_body_rad_s=[8.0, 8.0, 2.0]".into()]).unwrap_err();
        assert!(e.to_string().contains("action map"), "{e}");
        let e = load_policy(Path::new("/no/such/policy"), None, &[]).unwrap_err().to_string();
        assert!(e.contains("/no/such/policy"), "{e}");
    }
}
