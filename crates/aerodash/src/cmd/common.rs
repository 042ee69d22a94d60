//! What `fly` and `eval` share: the controller flags and their translation into
//! `setup`'s controller choice.

use crate::Global;
use anyhow::{bail, Context, Result};
use setup::{Config, ControllerChoice, ControllerKind, Factory, LoadedPolicy};
use std::path::{Path, PathBuf};

/// Which controller flies (the command-line names of [`setup::ControllerKind`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ControllerFlag {
    /// NMPC tracking a PMM minimum-time plan (the paper's baseline).
    Nmpc,
    /// The learned policy (needs --policy DIR).
    Policy,
    /// NMPC tracking a PMM plan re-made from the measured state at every control step (the
    /// expert of `aerodash imitate`).
    NmpcReplan,
}

impl From<ControllerFlag> for ControllerKind {
    fn from(f: ControllerFlag) -> Self {
        match f {
            ControllerFlag::Nmpc => ControllerKind::Nmpc,
            ControllerFlag::Policy => ControllerKind::Policy,
            ControllerFlag::NmpcReplan => ControllerKind::NmpcReplan,
        }
    }
}

/// Controller options shared by `fly` and `eval`.
#[derive(Debug, Clone, clap::Args)]
pub struct ControllerArgs {
    /// The controller to fly.
    #[arg(long, value_enum)]
    pub controller: ControllerFlag,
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

impl ControllerArgs {
    /// The controller kind.
    pub fn kind(&self) -> ControllerKind {
        self.controller.into()
    }

    /// The choice in `setup`'s terms.
    pub fn choice(&self) -> ControllerChoice {
        ControllerChoice { kind: self.kind(), policy: self.policy.clone(), pmm_max_vel_mps: self.pmm_max_vel }
    }
}

/// The config of a run: for a policy without an explicit `--config`, the policy's own training
/// config (same vehicle, step, action scaling), with `--set` overrides on top.
pub fn resolve_config(global: &Global, args: &ControllerArgs) -> Result<Config> {
    if args.kind() == ControllerKind::Policy {
        let path = policy_path(args)?;
        return Ok(setup::policy_config(path, global.config.as_deref(), &global.set)?);
    }
    global.config()
}

fn policy_path(args: &ControllerArgs) -> Result<&Path> {
    match &args.policy {
        Some(p) => Ok(p.as_path()),
        None => bail!("--controller policy needs --policy DIR"),
    }
}

/// Simulator steps per control step, and a factory of fresh controllers flying under `cfg`.
pub fn factory(cfg: &Config, args: &ControllerArgs) -> Result<(usize, Factory)> {
    let lp = match args.kind() {
        ControllerKind::Policy => {
            let path = policy_path(args)?;
            if !path.exists() {
                bail!("--policy {}: no such file or directory", path.display());
            }
            Some(LoadedPolicy::with_config(path, cfg.clone())?)
        }
        _ => None,
    };
    Ok(setup::controller_factory(cfg, &args.choice(), lp.as_ref())?)
}

/// Loads a policy directory or file with its config (`--config`, or the one it was trained with,
/// with `--set` on top), checked against the policy file's own description.
pub fn load_policy(global: &Global, path: &Path) -> Result<LoadedPolicy> {
    setup::load_policy(path, global.config.as_deref(), &global.set)
        .with_context(|| format!("--policy {}", path.display()))
}

/// The scenarios of `--scenarios FILE`, or the built-in paper shapes without it, with a name of
/// where they came from for messages.
pub fn scenarios(file: Option<&Path>) -> Result<(Vec<eval::FlightTask>, String)> {
    eval::load_scenarios(file).context("--scenarios")
}

/// The vehicle of a flight: the config's nominal one, or (`randomize`) one drawn from
/// `sim.randomization` with `seed`.
pub fn flight_vehicle(cfg: &Config, randomize: bool, seed: u64) -> Result<sim::VehicleParams> {
    let nominal = cfg.sim.resolve_vehicle()?;
    Ok(if randomize {
        use rand::SeedableRng;
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(seed);
        cfg.sim.randomization.sample(&nominal, &mut rng)
    } else {
        nominal
    })
}
