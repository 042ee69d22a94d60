//! `pmm`: point-mass minimum-time planner (after Teissing et al., RA-L 2024, and eqs. 12–13 of the
//! Aerodash paper), written from the published description; no code of the GPL reference is used.
//!
//! The vehicle is a point mass with mass-normalised thrust `f = a − g_vec`, `g_vec = (0, 0, −g)`
//! (world frame, z up), limited to `‖f‖ ≤ max_acc_norm_mps2`, and a **per-axis** speed limit
//! `|v_i| ≤ max_vel_mps` (as in the reference planner; the speed norm may reach √3 of it).
//!
//! Layers:
//! - [`axis`]: one axis, one segment — bang-bang and bang-coast-bang candidates, the least-time
//!   valid one, its gradients with respect to the boundary velocities, and fixed-duration fits.
//! - [`segment`]: three axes — synchronisation to the slowest axis by scaling the others'
//!   accelerations (with a fallback to a longer common time), and the limited thrust decomposition
//!   (LTD) that splits the thrust ball into per-axis limits.
//! - [`multi`]: many waypoints — initial waypoint velocities from a heuristic, then two
//!   gradient-descent runs on the total time (fixed per-axis limits, then with LTD per segment).
//!
//! # API used by the RL task
//! ```
//! use pmm::{state_to_state, Limits};
//! let limits = Limits::default(); // 34.32 m/s², 90 m/s per axis, g = 9.8066 m/s²
//! let seg = state_to_state([5.0, -3.0, 2.0], [1.0, 0.0, 0.0], [0.0; 3], &limits)?; // allocates nothing
//! let t_s = seg.duration_s();
//! let s = seg.sample(0.5 * t_s); // s.p, s.v, s.a: constant time per query
//! assert!(t_s > 0.0 && s.p[0] < 5.0);
//! # Ok::<(), pmm::PmmError>(())
//! ```
//! - `pub struct Limits { max_acc_norm_mps2, max_vel_mps, g_mps2 }`, [`Limits::validate`].
//! - `pub fn state_to_state(p0: [f64; 3], v0: [f64; 3], goal: [f64; 3], limits: &Limits) -> Result<Segment3, PmmError>`:
//!   one segment to the goal at rest; [`Segment3`] is `Copy`, with
//!   `Segment3::sample(t_s) -> Sample { p, v, a }` and `Segment3::duration_s()`.
//! - [`segment`] and [`segment_scanned`]: one segment between two states (the second also tries
//!   the short solution that LTD can miss when the end point is just ahead of a moving start).
//! - `pub fn plan(waypoints: &[[f64; 3]], start_vel: [f64; 3], end_vel: [f64; 3], limits: &Limits, opts: &PmmConfig) -> Result<Trajectory, PmmError>`
//!   with [`Trajectory::total_time_s`], [`Trajectory::segment_times_s`],
//!   [`Trajectory::waypoint_velocities`], [`Trajectory::sample`].
//!
//! Sampling before the start gives the start state; at or after the end, the end state with zero
//! acceleration (at rest when the end velocity is zero).

#![forbid(unsafe_code)]

pub mod axis;
pub mod multi;
pub mod problems;
pub mod segment;

pub use multi::{plan, Trajectory};
pub use segment::{segment, segment_scanned, state_to_state, LtdSettings, Segment3};

use serde::{Deserialize, Serialize};

/// Errors of the planner. Each names the offending field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PmmError {
    /// A scalar or vector argument is out of its domain.
    #[error("invalid `{field}`: {reason}")]
    Invalid {
        /// Name of the offending argument or config field.
        field: &'static str,
        /// What is wrong with its value.
        reason: &'static str,
    },
    /// One element of a list argument is out of its domain.
    #[error("invalid `{field}[{index}]`: {reason}")]
    InvalidAt {
        /// Name of the offending list argument.
        field: &'static str,
        /// Index of the bad element in that list.
        index: usize,
        /// What is wrong with its value.
        reason: &'static str,
    },
    /// No profile was found (not expected for validated input; reported rather than panicking).
    #[error("no solution: {what}")]
    NoSolution {
        /// Which profile or segment had no solution.
        what: &'static str,
    },
}

/// State of a trajectory at one time: position (m), velocity (m/s), acceleration (m/s²), world.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Sample {
    /// Position (m, world).
    pub p: [f64; 3],
    /// Velocity (m/s, world).
    pub v: [f64; 3],
    /// Acceleration (m/s², world; thrust acceleration is `a + (0, 0, g)`).
    pub a: [f64; 3],
}

/// Dynamic limits of the point mass.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Limits {
    /// Limit on the norm of the mass-normalised thrust `‖a − g_vec‖` (m/s²); must exceed `g_mps2`.
    pub max_acc_norm_mps2: f64,
    /// Per-axis speed limit `|v_i|` (m/s); must be positive.
    pub max_vel_mps: f64,
    /// Gravity (m/s², acting along −z); must be ≥ 0.
    pub g_mps2: f64,
}

impl Default for Limits {
    fn default() -> Self {
        Self { max_acc_norm_mps2: 34.32, max_vel_mps: 90.0, g_mps2: 9.8066 }
    }
}

impl Limits {
    /// Checks the domain of every field.
    pub fn validate(&self) -> Result<(), PmmError> {
        if !self.g_mps2.is_finite() || self.g_mps2 < 0.0 {
            return Err(PmmError::Invalid { field: "g", reason: "must be finite and >= 0" });
        }
        if !self.max_acc_norm_mps2.is_finite() || self.max_acc_norm_mps2 <= self.g_mps2 {
            return Err(PmmError::Invalid { field: "max_acc_norm", reason: "must be finite and greater than g" });
        }
        if !self.max_vel_mps.is_finite() || self.max_vel_mps <= 0.0 {
            return Err(PmmError::Invalid { field: "max_vel", reason: "must be finite and > 0" });
        }
        Ok(())
    }

    /// The default limits of a config section.
    pub fn from_config(cfg: &PmmConfig) -> Self {
        Self { max_acc_norm_mps2: cfg.max_acc_norm_mps2, max_vel_mps: cfg.max_vel_mps, g_mps2: cfg.g_mps2 }
    }
}

/// Settings of the `pmm` crate: the `[pmm]` table of the config tree.
///
/// The optimiser defaults follow the reference planner's shipped configuration (LTD 0.01 m/s² /
/// 20 iterations; run 1 α 10, reduction 0.2, min 0.001, 30 sweeps; run 2 α 35, 0.1, 0.01, 10
/// sweeps; dT precision 0.001 s) except where docs/PMM.md says otherwise.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PmmConfig {
    /// Default thrust-acceleration norm limit (m/s²).
    pub max_acc_norm_mps2: f64,
    /// Default per-axis speed limit (m/s).
    pub max_vel_mps: f64,
    /// Default gravity (m/s²).
    pub g_mps2: f64,
    /// LTD stops when the used thrust norm is within this of the limit (m/s²).
    pub ltd_precision_mps2: f64,
    /// Most synchronised solves per segment in the LTD (count).
    pub ltd_max_iter: u32,
    /// Run 1 (fixed per-axis limits): initial gradient step (m²/s³: step in m/s per s/(m/s) of gradient).
    pub run1_alpha: f64,
    /// Run 1: factor applied to a waypoint's step after a step that did not shorten the time (1).
    pub run1_reduction: f64,
    /// Run 1: a waypoint is frozen once its step falls below this (m²/s³).
    pub run1_min_alpha: f64,
    /// Run 1: most sweeps over all waypoints (count).
    pub run1_sweeps: u32,
    /// Run 2 (with LTD): initial gradient step (m²/s³).
    pub run2_alpha: f64,
    /// Run 2: step reduction factor (1).
    pub run2_reduction: f64,
    /// Run 2: smallest step (m²/s³).
    pub run2_min_alpha: f64,
    /// Run 2: most sweeps (count).
    pub run2_sweeps: u32,
    /// A run stops when one sweep shortens the total time by less than this (s).
    pub dt_precision_s: f64,
}

impl Default for PmmConfig {
    fn default() -> Self {
        Self {
            max_acc_norm_mps2: 34.32,
            max_vel_mps: 90.0,
            g_mps2: 9.8066,
            ltd_precision_mps2: 0.01,
            ltd_max_iter: 20,
            run1_alpha: 10.0,
            run1_reduction: 0.2,
            run1_min_alpha: 0.001,
            run1_sweeps: 30,
            run2_alpha: 35.0,
            run2_reduction: 0.1,
            run2_min_alpha: 0.01,
            run2_sweeps: 10,
            dt_precision_s: 0.001,
        }
    }
}

impl PmmConfig {
    /// Checks every field; the error names it (as `pmm.<field>`).
    pub fn validate(&self) -> Result<(), PmmError> {
        let lim = Limits::from_config(self);
        lim.validate().map_err(|e| match e {
            PmmError::Invalid { field: "g", reason } => PmmError::Invalid { field: "pmm.g_mps2", reason },
            PmmError::Invalid { field: "max_acc_norm", reason } => {
                PmmError::Invalid { field: "pmm.max_acc_norm_mps2", reason }
            }
            PmmError::Invalid { field: "max_vel", reason } => PmmError::Invalid { field: "pmm.max_vel_mps", reason },
            other => other,
        })?;
        let pos = |x: f64, field: &'static str| {
            if x.is_finite() && x > 0.0 {
                Ok(())
            } else {
                Err(PmmError::Invalid { field, reason: "must be finite and > 0" })
            }
        };
        let frac = |x: f64, field: &'static str| {
            if x.is_finite() && x > 0.0 && x < 1.0 {
                Ok(())
            } else {
                Err(PmmError::Invalid { field, reason: "must be in (0, 1)" })
            }
        };
        pos(self.ltd_precision_mps2, "pmm.ltd_precision_mps2")?;
        if self.ltd_max_iter == 0 {
            return Err(PmmError::Invalid { field: "pmm.ltd_max_iter", reason: "must be >= 1" });
        }
        pos(self.run1_alpha, "pmm.run1_alpha")?;
        frac(self.run1_reduction, "pmm.run1_reduction")?;
        pos(self.run1_min_alpha, "pmm.run1_min_alpha")?;
        pos(self.run2_alpha, "pmm.run2_alpha")?;
        frac(self.run2_reduction, "pmm.run2_reduction")?;
        pos(self.run2_min_alpha, "pmm.run2_min_alpha")?;
        if !(self.dt_precision_s.is_finite() && self.dt_precision_s >= 0.0) {
            return Err(PmmError::Invalid { field: "pmm.dt_precision_s", reason: "must be finite and >= 0" });
        }
        Ok(())
    }

    /// The LTD settings of this section.
    pub fn ltd(&self) -> LtdSettings {
        LtdSettings { precision_mps2: self.ltd_precision_mps2, max_iter: self.ltd_max_iter }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_round_trips_and_validates() {
        let c = PmmConfig::default();
        c.validate().unwrap();
        let text = toml::to_string(&c).unwrap();
        let back: PmmConfig = toml::from_str(&text).unwrap();
        assert_eq!(back, c);
        let partial: PmmConfig = toml::from_str("run2_alpha = 5.0").unwrap();
        assert_eq!(partial.run2_alpha, 5.0);
        assert_eq!(partial.run1_alpha, 10.0);
        assert!(toml::from_str::<PmmConfig>("bogus = 1").is_err());
        for (bad, field) in [
            (PmmConfig { max_acc_norm_mps2: 9.0, ..c.clone() }, "pmm.max_acc_norm_mps2"),
            (PmmConfig { max_vel_mps: 0.0, ..c.clone() }, "pmm.max_vel_mps"),
            (PmmConfig { g_mps2: f64::NAN, ..c.clone() }, "pmm.g_mps2"),
            (PmmConfig { run1_reduction: 1.5, ..c.clone() }, "pmm.run1_reduction"),
            (PmmConfig { ltd_max_iter: 0, ..c.clone() }, "pmm.ltd_max_iter"),
            (PmmConfig { run2_min_alpha: -1.0, ..c.clone() }, "pmm.run2_min_alpha"),
        ] {
            let e = bad.validate().unwrap_err().to_string();
            assert!(e.contains(field), "{e} should name {field}");
        }
    }

    #[test]
    fn limits_reject_each_field() {
        let l = Limits::default();
        l.validate().unwrap();
        for (bad, field) in [
            (Limits { max_acc_norm_mps2: 9.8066, ..l }, "max_acc_norm"),
            (Limits { max_acc_norm_mps2: f64::NAN, ..l }, "max_acc_norm"),
            (Limits { max_vel_mps: -1.0, ..l }, "max_vel"),
            (Limits { g_mps2: -9.8, ..l }, "`g`"),
        ] {
            let e = bad.validate().unwrap_err().to_string();
            assert!(e.contains(field), "{e} should name {field}");
        }
    }
}
