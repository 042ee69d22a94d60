//! `sim`: the quadrotor simulator of Aerodash.
//!
//! What it holds, file by file:
//! - [`params`]: [`VehicleParams`] (mass, inertia, arm, thrust and torque coefficients, motor
//!   time constant and speed limits, body-frame linear drag, gravity), the presets `a300` (MRS
//!   multirotor simulator, the default) and `lol` (CTU's lol_nmpc), TOML vehicle files.
//! - [`state`]: [`State`] `x = [p, q, v, ω, Ω]` and its helpers (hover, rotation matrix).
//! - [`dynamics`]: the paper's equations 1–3 and one RK4 step with quaternion renormalisation and
//!   a non-finite guard.
//! - [`controller`]: the body-rate controller (PX4's role): collective thrust and body rates
//!   ([`Ctbr`]) in, four motor speed commands out (inertia-scaled PID, gyroscopic feed-forward,
//!   inverse mixing, attitude-first saturation, motor-lag lead).
//! - [`quadrotor`]: [`Quadrotor`], one vehicle: parameters + state + controller memory.
//! - [`lanes`]: `V<L>`, L f64 lanes with lane-wise arithmetic: the controller and RK4 step are
//!   written once over it and run for one vehicle (`L = 1`) or several at once (batched, SIMD).
//! - [`batch`]: [`Batch`], many vehicles stepped in parallel with rayon; results do not depend on
//!   the thread count (vehicles are independent, nothing is reduced across them).
//! - [`randomization`]: [`Randomization`], per-episode parameter sampling from a seeded RNG.
//!
//! Frames: world z up (ENU-like), body x forward, y left, z up; thrust acts along +z body. The
//! quaternion is body→world, stored (w, x, y, z). Motor numbering (from the torque map, see
//! [`dynamics`]): 1 front-left, 2 front-right, 3 rear-right, 4 rear-left; 1 and 3 spin clockwise
//! seen from above, 2 and 4 counter-clockwise. The derivations are in `docs/SIM.md`.

#![forbid(unsafe_code)]

pub mod batch;
pub mod controller;
pub mod dynamics;
pub mod lanes;
pub mod params;
pub mod quadrotor;
pub mod randomization;
pub mod replay;
pub mod state;

pub use batch::Batch;
pub use controller::{Ctbr, RateController, RateControllerConfig, RateControllerState};
pub use params::VehicleParams;
pub use quadrotor::Quadrotor;
pub use randomization::Randomization;
pub use state::State;

use serde::{Deserialize, Serialize};

/// Standard gravity used by default [m/s²].
pub const STANDARD_GRAVITY_MPS2: f64 = 9.8066;

/// Errors of the `sim` crate. Every variant names the offending field or input.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// A NaN or infinity appeared (in an input or in the integrated state); the state was left
    /// as it was before the step.
    #[error("non-finite value in `{field}`")]
    NonFinite {
        /// Which state component or input was not finite.
        field: &'static str,
    },
    /// A parameter or configuration value is out of its valid range.
    #[error("invalid value for `{field}`: {reason}")]
    InvalidParam {
        /// The field, e.g. `mass_kg` or `sim.dt_s`.
        field: String,
        /// Why it is invalid.
        reason: String,
    },
    /// The vehicle name is neither a preset nor a path ending in `.toml`.
    #[error("unknown vehicle `{name}` in `vehicle`: expected a preset (a300, lol) or a path to a .toml file")]
    UnknownVehicle {
        /// The name given.
        name: String,
    },
    /// A vehicle file could not be read.
    #[error("cannot read vehicle file {path}: {message}")]
    Io {
        /// The path.
        path: String,
        /// The operating system's message.
        message: String,
    },
    /// A vehicle file is not valid TOML or does not match [`VehicleParams`] (the message names
    /// the key: unknown, missing or of the wrong type).
    #[error("malformed vehicle file {path}: {message}")]
    VehicleFile {
        /// The path.
        path: String,
        /// The parser's message, naming the key.
        message: String,
    },
    /// A per-vehicle slice given to [`Batch`] has the wrong length.
    #[error("`{field}` has {got} entries but the batch has {expected} vehicles")]
    BatchSize {
        /// Which argument.
        field: &'static str,
        /// Vehicles in the batch.
        expected: usize,
        /// Entries given.
        got: usize,
    },
}

pub(crate) fn invalid(field: impl Into<String>, reason: impl Into<String>) -> SimError {
    SimError::InvalidParam { field: field.into(), reason: reason.into() }
}

/// Settings of the `sim` crate: the `[sim]` table of the config tree.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// Integration step of the RK4 integrator [s] (the rate controller runs every step).
    pub dt_s: f64,
    /// Vehicle: a preset name (`a300`, `lol`) or a path to a vehicle TOML file (see
    /// `configs/vehicles/`). Its drag coefficients come with it.
    pub vehicle: String,
    /// Gravitational acceleration [m/s²] (along −z world); replaces the vehicle's value.
    pub gravity_mps2: f64,
    /// Body-rate controller gains and options.
    pub rate_controller: RateControllerConfig,
    /// Per-episode domain randomisation of the vehicle parameters.
    pub randomization: Randomization,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            dt_s: 0.001,
            vehicle: "a300".to_string(),
            gravity_mps2: STANDARD_GRAVITY_MPS2,
            rate_controller: RateControllerConfig::default(),
            randomization: Randomization::default(),
        }
    }
}

impl SimConfig {
    /// Checks every value; the error names the field (`sim.<field>`).
    pub fn validate(&self) -> Result<(), SimError> {
        if !(self.dt_s.is_finite() && self.dt_s > 0.0 && self.dt_s <= 0.1) {
            return Err(invalid("sim.dt_s", format!("must be in (0, 0.1] s, got {}", self.dt_s)));
        }
        if !(self.gravity_mps2.is_finite() && self.gravity_mps2 >= 0.0) {
            return Err(invalid("sim.gravity_mps2", format!("must be finite and >= 0, got {}", self.gravity_mps2)));
        }
        if self.vehicle.trim().is_empty() {
            return Err(invalid("sim.vehicle", "must name a preset or a .toml file"));
        }
        self.rate_controller.validate()?;
        self.randomization.validate()?;
        Ok(())
    }

    /// The nominal vehicle: the preset or file `vehicle` names, with `gravity_mps2` applied,
    /// validated.
    pub fn resolve_vehicle(&self) -> Result<VehicleParams, SimError> {
        self.validate()?;
        let mut p = VehicleParams::from_name_or_path(&self.vehicle)?;
        p.gravity_mps2 = self.gravity_mps2;
        p.validate()?;
        Ok(p)
    }

    /// A vehicle with the nominal parameters, hovering at `pos_world` [m], with this config's
    /// controller.
    pub fn make_quadrotor(&self, pos_world: [f64; 3]) -> Result<Quadrotor, SimError> {
        let p = self.resolve_vehicle()?;
        Ok(Quadrotor::new(p, self.rate_controller, State::hover_at(pos_world, &p)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_round_trips_through_toml() {
        let mut cfg = SimConfig::default();
        cfg.randomization.drag_rel = 0.1;
        cfg.rate_controller.kp_per_s[2] = 7.5;
        let text = toml::to_string(&cfg).unwrap();
        let back: SimConfig = toml::from_str(&text).unwrap();
        assert_eq!(cfg, back);
    }

    #[test]
    fn config_validation_names_fields() {
        let cfg = SimConfig { dt_s: -1.0, ..SimConfig::default() };
        assert!(cfg.validate().unwrap_err().to_string().contains("sim.dt_s"));
        let mut cfg = SimConfig::default();
        cfg.randomization.mass_rel = 1.5;
        assert!(cfg.validate().unwrap_err().to_string().contains("mass_rel"));
        let cfg = SimConfig { vehicle: "nope".into(), ..SimConfig::default() };
        assert!(matches!(cfg.resolve_vehicle(), Err(SimError::UnknownVehicle { .. })));
        let err = toml::from_str::<SimConfig>("dt_s = 0.001\nbogus = 1\n").unwrap_err();
        assert!(err.to_string().contains("bogus"));
    }

    #[test]
    fn gravity_override_applies() {
        let cfg = SimConfig { gravity_mps2: 3.71, ..SimConfig::default() };
        assert_eq!(cfg.resolve_vehicle().unwrap().gravity_mps2, 3.71);
    }
}
