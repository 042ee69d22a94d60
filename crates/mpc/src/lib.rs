//! `mpc`: the NMPC baseline of Aerodash — a multiple-shooting, Gauss-Newton SQP real-time-iteration
//! (SQP-RTI) controller that tracks point-mass (PMM) references with collective thrust and body-rate
//! (CTBR) commands, the way the paper's PMM+NMPC baseline does.
//!
//! # Pieces
//! - [`MpcModel`] (module [`model`]): what the controller believes — CTBR quadrotor with linear
//!   body-frame drag and a first-order rate loop (`ω̇ = (ω_cmd − ω)/τ_rate`), RK4 discretisation and
//!   exact Jacobians by forward-mode dual numbers ([`dual`]).
//! - [`RefPoint`] (module [`reference`]): position/velocity/acceleration/heading of the reference;
//!   the reference attitude and thrust come from the required specific force `a_ref − g`.
//!   [`sampled_reference`] turns samples into a function of time that hovers past its end.
//! - [`Nmpc`] (module [`nmpc`]): the controller. One QP per SQP iteration, solved by the
//!   Riccati-recursion interior-point method of [`riccati`] (default) or by `clarabel` with its
//!   sparsity built once and only values refilled ([`QpSolver`]); one iteration per control step (RTI),
//!   `sqp_iters_first` on a cold start; warm start by shifting the previous solution by the elapsed
//!   control period; a failed QP (or a non-finite state) falls back to the shifted previous solution
//!   and is counted; solve-time statistics in [`SolveStats`].
//! - [`fly_model_plant`] (module [`plant`]): closed loop with the model itself as the plant, and
//!   [`bang_bang_line`], a PMM-like straight-line reference, for tests and benchmarks.
//! - [`MpcConfig`]: the `[mpc]` section of the config tree (horizon, step, weights, QP settings and
//!   a default [`MpcModel`] under `[mpc.model]`).
//!
//! # API
//! ```text
//! Nmpc::new(cfg: &MpcConfig, model: MpcModel) -> Result<Nmpc, MpcError>
//! Nmpc::control(&mut self, x: &MpcState, reference: &dyn Fn(f64) -> RefPoint, t_now_s: f64) -> ControlOut
//! Nmpc::stats(&self) -> SolveStats
//! Nmpc::reset(&mut self)                       // forget the warm start (next call is a cold start)
//! Nmpc::predicted_states(&self) -> &[[f64; 13]] // the current plan x̄_0..x̄_N
//! Nmpc::predicted_inputs(&self) -> &[[f64; 4]]  // ū_0..ū_{N−1}
//! MpcModel::discrete_step / discrete_jacobians / derivative // the model, also usable as a plant
//! fly_model_plant(&mut nmpc, &x0, &reference, t0_s, duration_s, control_dt_s, plant_dt_s) -> ModelPlantRun
//! bang_bang_line(start_world, dir_world, acc_mps2, t_acc_s, yaw_rad) -> impl Fn(f64) -> RefPoint
//! sampled_reference(points: Vec<RefPoint>, t0_s, dt_s) -> impl Fn(f64) -> RefPoint
//! ```
//! The reference is a function of absolute time; the controller samples it at `t_now_s + k·step_s`,
//! `k = 0..=horizon_steps`. See docs/MPC.md for the derivations, the choices and measured figures.

pub mod dual;
pub mod model;
pub mod nmpc;
pub mod plant;
pub mod reference;
pub mod riccati;

pub use model::{MpcModel, MpcState, NU, NX};
pub use nmpc::{thread_cpu_time_s, ControlOut, Nmpc, SolveStats};
pub use plant::{bang_bang_line, fly_model_plant, ModelPlantRun};
pub use reference::{sampled_reference, RefPoint};
pub use riccati::{RiccatiInfo, RiccatiQp, RiccatiStatus};

use serde::{Deserialize, Serialize};

/// Errors of the `mpc` crate.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MpcError {
    /// A configuration or model value is out of range; `field` is its key path below `[mpc]`.
    #[error("invalid mpc config: `{field}` {reason}")]
    InvalidConfig {
        /// Key path of the value below `[mpc]`, e.g. `weights.pos`.
        field: &'static str,
        /// Why the value was rejected.
        reason: String,
    },
    /// `clarabel` refused the QP at setup (should not happen for a validated config).
    #[error("QP solver setup failed: {0}")]
    QpSetup(String),
}

/// Cost weights of the tracking problem. The cost is `½ Σ_k rₖᵀ W rₖ` over the stages
/// `k = 1..=N` (states) and `k = 0..N−1` (inputs); each weight multiplies the square of the residual
/// in the unit stated, so e.g. `pos` is in 1/m². Defaults start from uzh rpg_mpc
/// (Q_pos 200/200/500, Q_vel 10, Q_att 50, R 1): roll/pitch attitude weight lowered to 1, since a
/// PMM reference carries no attitude of its own (it is derived from `a_ref − g`, which jumps where
/// the PMM acceleration switches), the heading kept at 50 (the reference does fix yaw), and the
/// rate and input weights lowered to 0.03–0.05 (closer to lol_nmpc's 0.01–0.1), which cut the
/// closed-loop RMSE on the 28.8 m/s line reference from 0.115 m to 0.035 m (docs/MPC.md) on the
/// model plant. On the full simulator (motor lag + rate controller) commanded-rate weights of
/// 0.03 gave a bang-bang ±10 rad/s limit cycle at ~10 Hz on the zigzag start (RMSE 0.58 m);
/// `rate_cmd` = 1 (0.3: 0.20 m, 1: 0.12 m, 3: 0.14 m) damps it, see docs/EVALUATION.md.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MpcWeights {
    /// Position error, per world axis (1/m²).
    pub pos: [f64; 3],
    /// Velocity error, per world axis ((s/m)²).
    pub vel: [f64; 3],
    /// Attitude error: vector part of `q_ref⁻¹ ⊗ q`, per body axis (dimensionless; ≈ (2/rad)² for
    /// small angles, since the vector part is sin(θ/2)).
    pub att: [f64; 3],
    /// Body rates (reference 0), per body axis ((s/rad)²).
    pub rate: [f64; 3],
    /// Collective thrust minus the reference thrust `‖a_ref − g‖` ((s²/m)²).
    pub thrust: f64,
    /// Commanded body rates (reference 0), per body axis ((s/rad)²).
    pub rate_cmd: [f64; 3],
    /// Factor applied to the state weights of the last shooting node (dimensionless).
    pub terminal_factor: f64,
}

impl Default for MpcWeights {
    fn default() -> Self {
        Self {
            pos: [200.0, 200.0, 500.0],
            vel: [10.0, 10.0, 10.0],
            att: [1.0, 1.0, 50.0],
            rate: [0.05, 0.05, 0.05],
            thrust: 0.03,
            rate_cmd: [1.0, 1.0, 1.0],
            terminal_factor: 2.0,
        }
    }
}

/// The QP solver of the SQP steps. Both solve the same QP to the same tolerance `qp_tol`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum QpSolver {
    /// The hand-written Riccati-recursion interior-point method of [`riccati`] (default; several
    /// times faster than clarabel on this problem, figures in docs/MPC.md).
    Riccati,
    /// The general sparse interior-point solver `clarabel` with a fixed sparsity pattern.
    Clarabel,
}

/// Settings of the `mpc` crate: the `[mpc]` table of the config tree.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MpcConfig {
    /// Number of shooting intervals N (count).
    pub horizon_steps: usize,
    /// Length of one shooting interval (s); the horizon is `horizon_steps · step_s`.
    pub step_s: f64,
    /// RK4 steps per shooting interval in the prediction model (count).
    pub rk4_substeps: usize,
    /// SQP iterations on a cold start (first call or after `reset`) (count).
    pub sqp_iters_first: usize,
    /// SQP iterations per control step once warm (1 = real-time iteration) (count).
    pub sqp_iters: usize,
    /// Cost weights.
    pub weights: MpcWeights,
    /// Weight of the quaternion-norm residual `½(‖q‖² − 1)` (dimensionless); fills the direction
    /// of the 4×4 quaternion Hessian block that the attitude cost leaves rank-deficient.
    pub quat_norm_weight: f64,
    /// Levenberg-style term added to every diagonal of the QP Hessian (units of the weights).
    pub hessian_reg: f64,
    /// Which QP solver runs the SQP steps (`"riccati"`, the default, or `"clarabel"`).
    pub qp_solver: QpSolver,
    /// Interior-point iteration limit of one QP solve (count).
    pub qp_max_iter: u32,
    /// Absolute and relative gap and feasibility tolerance of the QP solver (dimensionless).
    pub qp_tol: f64,
    /// Iterative refinement of the KKT solves inside `clarabel` (`qp_solver = "clarabel"` only; off by default: the RTI step needs
    /// moderate accuracy only, and refinement cost ~30 % of the solve time in our measurements).
    pub qp_iterative_refinement: bool,
    /// Default controller model (used where the caller has no vehicle-derived one).
    pub model: MpcModel,
}

impl Default for MpcConfig {
    fn default() -> Self {
        Self {
            horizon_steps: 20,
            step_s: 0.05,
            rk4_substeps: 2,
            sqp_iters_first: 10,
            sqp_iters: 1,
            weights: MpcWeights::default(),
            quat_norm_weight: 10.0,
            hessian_reg: 1e-6,
            qp_solver: QpSolver::Riccati,
            qp_max_iter: 50,
            qp_tol: 1e-6,
            qp_iterative_refinement: false,
            model: MpcModel::default(),
        }
    }
}

fn check(ok: bool, field: &'static str, reason: impl Into<String>) -> Result<(), MpcError> {
    if ok {
        Ok(())
    } else {
        Err(MpcError::InvalidConfig { field, reason: reason.into() })
    }
}

fn nonneg_all(field: &'static str, v: &[f64]) -> Result<(), MpcError> {
    check(v.iter().all(|x| x.is_finite() && *x >= 0.0), field, format!("must be finite and >= 0, got {v:?}"))
}

impl MpcConfig {
    /// Checks every value; the error names the offending key below `[mpc]`.
    pub fn validate(&self) -> Result<(), MpcError> {
        check(
            (1..=500).contains(&self.horizon_steps),
            "horizon_steps",
            format!("must be in 1..=500, got {}", self.horizon_steps),
        )?;
        check(
            self.step_s.is_finite() && self.step_s > 0.0 && self.step_s <= 1.0,
            "step_s",
            format!("must be in (0, 1] s, got {}", self.step_s),
        )?;
        check(
            (1..=100).contains(&self.rk4_substeps),
            "rk4_substeps",
            format!("must be in 1..=100, got {}", self.rk4_substeps),
        )?;
        check(
            (1..=100).contains(&self.sqp_iters_first),
            "sqp_iters_first",
            format!("must be in 1..=100, got {}", self.sqp_iters_first),
        )?;
        check((1..=100).contains(&self.sqp_iters), "sqp_iters", format!("must be in 1..=100, got {}", self.sqp_iters))?;
        let w = &self.weights;
        nonneg_all("weights.pos", &w.pos)?;
        nonneg_all("weights.vel", &w.vel)?;
        nonneg_all("weights.att", &w.att)?;
        nonneg_all("weights.rate", &w.rate)?;
        nonneg_all("weights.thrust", &[w.thrust])?;
        nonneg_all("weights.rate_cmd", &w.rate_cmd)?;
        nonneg_all("weights.terminal_factor", &[w.terminal_factor])?;
        nonneg_all("quat_norm_weight", &[self.quat_norm_weight])?;
        check(
            self.hessian_reg.is_finite() && self.hessian_reg > 0.0,
            "hessian_reg",
            format!("must be finite and > 0 (keeps the QP Hessian positive definite), got {}", self.hessian_reg),
        )?;
        check(self.qp_max_iter >= 1, "qp_max_iter", format!("must be >= 1, got {}", self.qp_max_iter))?;
        check(
            self.qp_tol.is_finite() && self.qp_tol > 0.0 && self.qp_tol < 1.0,
            "qp_tol",
            format!("must be in (0, 1), got {}", self.qp_tol),
        )?;
        self.model.validate()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate_and_round_trip_through_toml() {
        let cfg = MpcConfig::default();
        cfg.validate().unwrap();
        let text = toml::to_string(&cfg).unwrap();
        let back: MpcConfig = toml::from_str(&text).unwrap();
        assert_eq!(cfg, back);
        let partial: MpcConfig = toml::from_str("horizon_steps = 10\n[model]\nmass_kg = 2.0\n").unwrap();
        assert_eq!(partial.horizon_steps, 10);
        assert_eq!(partial.model.mass_kg, 2.0);
        assert_eq!(partial.step_s, 0.05);
        assert!(toml::from_str::<MpcConfig>("no_such_key = 1").is_err());
    }

    #[test]
    fn invalid_values_name_their_field() {
        type Mutate = Box<dyn Fn(&mut MpcConfig)>;
        let cases: Vec<(Mutate, &str)> = vec![
            (Box::new(|c| c.horizon_steps = 0), "horizon_steps"),
            (Box::new(|c| c.step_s = -0.1), "step_s"),
            (Box::new(|c| c.step_s = f64::NAN), "step_s"),
            (Box::new(|c| c.sqp_iters_first = 0), "sqp_iters_first"),
            (Box::new(|c| c.weights.pos[1] = -1.0), "weights.pos"),
            (Box::new(|c| c.weights.thrust = f64::INFINITY), "weights.thrust"),
            (Box::new(|c| c.hessian_reg = 0.0), "hessian_reg"),
            (Box::new(|c| c.qp_tol = 2.0), "qp_tol"),
            (Box::new(|c| c.model.mass_kg = 0.0), "model.mass_kg"),
        ];
        for (mutate, field) in cases {
            let mut cfg = MpcConfig::default();
            mutate(&mut cfg);
            let err = cfg.validate().unwrap_err();
            match &err {
                MpcError::InvalidConfig { field: f, .. } => assert_eq!(*f, field),
                other => panic!("unexpected error {other:?}"),
            }
            assert!(err.to_string().contains(field), "{err}");
        }
    }
}
