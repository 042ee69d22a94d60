//! The action: four values in [−1, 1] mapped to a CTBR command for the rate controller.
//!
//! `a[0]` is the collective thrust (mass-normalised, m/s²), mapped so that 0 is hover:
//! `T = clamp(g + a0 (thrust_max − g), thrust_min, thrust_max)`, one slope everywhere, so that a
//! symmetric exploration noise on `a0` is a symmetric thrust noise and the mean thrust under noise
//! is the thrust of the mean action (until the clamp at `thrust_min`, reached at
//! `a0 = −(g − thrust_min)/(thrust_max − g)` ≈ −0.22 on `a300`). A map with two slopes (hover at
//! 0, the whole range used) raised the mean thrust under a symmetric noise, and training with it
//! stalled (docs/TASK.md). A centred map makes the untrained policy (mean action ≈ 0) hover instead of climbing at half the
//! vehicle's thrust, which is what a plain linear map over [thrust_min, thrust_max] would do.
//! `a[1..4]` are body rates, `ω_i = a_i · rate_max_i` (rad/s). Non-finite actions (NaN from a
//! diverged policy) are replaced by 0 (hover, no rotation) and values outside [−1, 1] are clamped;
//! both are documented in docs/TASK.md and tested.

use serde::{Deserialize, Serialize};

/// The `[task.action]` table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ActionConfig {
    /// Collective mass-normalised thrust at action −1 [m/s²].
    pub thrust_min_mps2: f64,
    /// Collective mass-normalised thrust at action +1 [m/s²]; 0 derives it from the nominal vehicle
    /// as 90 % of its maximum (`0.9 · 4 f_max / m`), leaving a margin for attitude control.
    pub thrust_max_mps2: f64,
    /// Body-rate command at action ±1 per axis [rad/s] (x, y, z of the body frame).
    pub rate_max_body_rad_s: [f64; 3],
}

impl Default for ActionConfig {
    fn default() -> Self {
        Self { thrust_min_mps2: 0.0, thrust_max_mps2: 0.0, rate_max_body_rad_s: [8.0, 8.0, 3.0] }
    }
}

/// The resolved action map (limits known): what a policy file carries to turn actions into commands.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActionMap {
    /// Thrust at and below which the thrust action clamps [m/s², mass-normalised].
    pub thrust_min_mps2: f64,
    /// Thrust at action 0 (gravity) [m/s²].
    pub thrust_hover_mps2: f64,
    /// Thrust at action +1 [m/s²].
    pub thrust_max_mps2: f64,
    /// Body-rate command at action ±1 per axis [rad/s, body frame].
    pub rate_max_body_rad_s: [f64; 3],
}

/// Replaces a non-finite action component by 0 and clamps to [−1, 1].
#[inline]
pub fn sanitize(a: f64) -> f64 {
    if a.is_finite() {
        a.clamp(-1.0, 1.0)
    } else {
        0.0
    }
}

impl ActionMap {
    /// Resolves the config against the vehicle's maximum mass-normalised thrust and gravity.
    pub fn new(cfg: &ActionConfig, vehicle_max_thrust_mps2: f64, gravity_mps2: f64) -> Result<Self, crate::TaskError> {
        use crate::TaskError::Invalid;
        let tmax = if cfg.thrust_max_mps2 == 0.0 { 0.9 * vehicle_max_thrust_mps2 } else { cfg.thrust_max_mps2 };
        if !(cfg.thrust_min_mps2.is_finite() && cfg.thrust_min_mps2 >= 0.0 && cfg.thrust_min_mps2 < gravity_mps2) {
            return Err(Invalid {
                field: "task.action.thrust_min_mps2",
                reason: format!("must be in [0, g = {gravity_mps2}), got {}", cfg.thrust_min_mps2),
            });
        }
        if !(tmax.is_finite() && tmax > gravity_mps2) {
            return Err(Invalid {
                field: "task.action.thrust_max_mps2",
                reason: format!("must exceed g = {gravity_mps2} (the vehicle could not hover), got {tmax}"),
            });
        }
        if tmax > vehicle_max_thrust_mps2 * 1.0001 {
            return Err(Invalid {
                field: "task.action.thrust_max_mps2",
                reason: format!("{tmax} exceeds the vehicle's maximum {vehicle_max_thrust_mps2:.3}"),
            });
        }
        for r in cfg.rate_max_body_rad_s {
            if !(r.is_finite() && r > 0.0) {
                return Err(Invalid {
                    field: "task.action.rate_max_body_rad_s",
                    reason: format!("must be > 0, got {r}"),
                });
            }
        }
        Ok(Self {
            thrust_min_mps2: cfg.thrust_min_mps2,
            thrust_hover_mps2: gravity_mps2,
            thrust_max_mps2: tmax,
            rate_max_body_rad_s: cfg.rate_max_body_rad_s,
        })
    }

    /// Mass-normalised thrust [m/s²] for a sanitised thrust action.
    pub fn thrust_mps2(&self, a0: f64) -> f64 {
        let t = self.thrust_hover_mps2 + a0 * (self.thrust_max_mps2 - self.thrust_hover_mps2);
        t.clamp(self.thrust_min_mps2, self.thrust_max_mps2)
    }

    /// The sanitised action whose command is closest to (thrust [m/s²], body rates [rad/s]): the
    /// inverse of [`ActionMap::map`] where the command is in range, clamped to [−1, 1] where it is
    /// not (a thrust below `thrust_min_mps2` gives the action at which the clamp starts or below;
    /// both map to `thrust_min_mps2`). Used to turn another controller's commands
    /// into actions (`aerodash imitate`'s labels).
    pub fn inverse(&self, thrust_mps2: f64, rates_body_rad_s: [f64; 3]) -> [f64; 4] {
        let (g, hi) = (self.thrust_hover_mps2, self.thrust_max_mps2);
        let a0 = (thrust_mps2 - g) / (hi - g);
        let w = self.rate_max_body_rad_s;
        [a0, rates_body_rad_s[0] / w[0], rates_body_rad_s[1] / w[1], rates_body_rad_s[2] / w[2]].map(sanitize)
    }

    /// (thrust [m/s²], body rates [rad/s]) for a raw action; also returns the sanitised action.
    pub fn map(&self, raw: [f64; 4]) -> (f64, [f64; 3], [f64; 4]) {
        let a = raw.map(sanitize);
        let w = self.rate_max_body_rad_s;
        (self.thrust_mps2(a[0]), [a[1] * w[0], a[2] * w[1], a[3] * w[2]], a)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn map() -> ActionMap {
        ActionMap::new(&ActionConfig { thrust_max_mps2: 30.0, ..Default::default() }, 60.0, 9.8).unwrap()
    }

    #[test]
    fn inverse_undoes_the_map_in_range_and_clamps_outside() {
        let m = map();
        for a in [[0.3, -0.2, 0.9, -1.0], [-0.2, 0.0, 0.1, 0.5], [1.0, 1.0, -1.0, 0.0]] {
            let (t, w, _) = m.map(a);
            let b = m.inverse(t, w);
            for k in 0..4 {
                assert!((a[k] - b[k]).abs() < 1e-12, "{a:?} → {b:?}");
            }
        }
        assert_eq!(m.inverse(100.0, [100.0, -100.0, f64::NAN]), [1.0, 1.0, -1.0, 0.0]);
    }

    #[test]
    fn linear_map_has_one_slope_and_clamps() {
        let m = map();
        assert_eq!(m.map([0.0; 4]).0, 9.8);
        assert_eq!(m.map([1.0, 0.0, 0.0, 0.0]).0, 30.0);
        assert!((m.map([0.25, 0.0, 0.0, 0.0]).0 - (9.8 + 0.25 * 20.2)).abs() < 1e-12);
        assert!((m.map([-0.25, 0.0, 0.0, 0.0]).0 - (9.8 - 0.25 * 20.2)).abs() < 1e-12);
        // Below −g/(T_max − g) the clamp at thrust_min = 0 holds.
        assert_eq!(m.map([-0.6, 0.0, 0.0, 0.0]).0, 0.0);
        assert_eq!(m.map([-1.0, 0.0, 0.0, 0.0]).0, 0.0);
    }

    #[test]
    fn zero_is_hover_and_rates_scale_per_axis() {
        let m = map();
        assert_eq!(m.map([0.0; 4]).0, 9.8);
        assert!((m.map([0.5, 0.0, 0.0, 0.0]).0 - 19.9).abs() < 1e-12);
        assert_eq!(m.map([0.0, 1.0, -0.5, 1.0]).1, [8.0, -4.0, 3.0]);
    }

    #[test]
    fn nan_and_out_of_range_are_sanitised() {
        let m = map();
        let (t, w, a) = m.map([f64::NAN, 5.0, f64::NEG_INFINITY, -2.0]);
        assert_eq!(a, [0.0, 1.0, 0.0, -1.0]);
        assert_eq!(t, 9.8);
        assert_eq!(w, [8.0, 0.0, -3.0]);
    }

    #[test]
    fn derived_and_rejected_limits() {
        let m = ActionMap::new(&ActionConfig::default(), 60.0, 9.8).unwrap();
        assert!((m.thrust_max_mps2 - 54.0).abs() < 1e-12);
        let e = ActionMap::new(&ActionConfig { thrust_max_mps2: 5.0, ..Default::default() }, 60.0, 9.8).unwrap_err();
        assert!(e.to_string().contains("thrust_max_mps2"));
        let e = ActionMap::new(&ActionConfig { thrust_max_mps2: 70.0, ..Default::default() }, 60.0, 9.8).unwrap_err();
        assert!(e.to_string().contains("exceeds"));
        let e = ActionMap::new(&ActionConfig { rate_max_body_rad_s: [1.0, 0.0, 1.0], ..Default::default() }, 60.0, 9.8)
            .unwrap_err();
        assert!(e.to_string().contains("rate_max"));
    }
}
