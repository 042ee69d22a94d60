//! Per-episode domain randomisation of the vehicle parameters.

use crate::{invalid, SimError, VehicleParams};
use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};

/// Relative half-widths of uniform parameter draws: a parameter `x` becomes
/// `x · (1 + r (2u − 1))`, `u ~ U[0, 1)`, i.e. uniform in `[x(1 − r), x(1 + r))`; `r = 0` is off.
///
/// Mass and inertia default to ±30 % (the paper). Each diagonal inertia element is drawn
/// independently by default (`inertia_independent`): the paper does not say, and independent draws
/// also cover asymmetric payloads; set it false to scale all three by one factor.
/// Every call consumes exactly 11 draws in a fixed order (mass, Jxx, Jyy, Jzz, k_mot, c_f, κ,
/// drag x, y, z, gravity) whatever the ranges, so turning one range on does not shift the others.
/// Motor speed limits are not changed (with `c_f` randomised the thrust range moves with it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Randomization {
    /// Relative range of the mass [-] (0.3 = ±30 %).
    pub mass_rel: f64,
    /// Relative range of each diagonal inertia element [-].
    pub inertia_rel: f64,
    /// Draw Jxx, Jyy, Jzz independently (true) or scale them by one factor (false).
    pub inertia_independent: bool,
    /// Relative range of the motor time constant [-].
    pub motor_time_constant_rel: f64,
    /// Relative range of the thrust coefficient c_f [-].
    pub thrust_coeff_rel: f64,
    /// Relative range of the torque constant κ [-].
    pub torque_coeff_rel: f64,
    /// Relative range of each body-axis drag coefficient (independent per axis) [-].
    pub drag_rel: f64,
    /// Relative range of gravity [-].
    pub gravity_rel: f64,
}

impl Default for Randomization {
    fn default() -> Self {
        Self {
            mass_rel: 0.3,
            inertia_rel: 0.3,
            inertia_independent: true,
            motor_time_constant_rel: 0.0,
            thrust_coeff_rel: 0.0,
            torque_coeff_rel: 0.0,
            drag_rel: 0.0,
            gravity_rel: 0.0,
        }
    }
}

impl Randomization {
    /// No randomisation at all.
    pub fn off() -> Self {
        Self { mass_rel: 0.0, inertia_rel: 0.0, ..Self::default() }
    }

    /// Checks every range is in [0, 1); the error names the field.
    pub fn validate(&self) -> Result<(), SimError> {
        let fields = [
            ("sim.randomization.mass_rel", self.mass_rel),
            ("sim.randomization.inertia_rel", self.inertia_rel),
            ("sim.randomization.motor_time_constant_rel", self.motor_time_constant_rel),
            ("sim.randomization.thrust_coeff_rel", self.thrust_coeff_rel),
            ("sim.randomization.torque_coeff_rel", self.torque_coeff_rel),
            ("sim.randomization.drag_rel", self.drag_rel),
            ("sim.randomization.gravity_rel", self.gravity_rel),
        ];
        for (name, r) in fields {
            if !(r.is_finite() && (0.0..1.0).contains(&r)) {
                return Err(invalid(name, format!("must be in [0, 1), got {r}")));
            }
        }
        Ok(())
    }

    /// One episode's parameters drawn around `nominal` from `rng`.
    pub fn sample(&self, nominal: &VehicleParams, rng: &mut impl Rng) -> VehicleParams {
        let mut f = |r: f64| {
            let u: f64 = rng.random();
            1.0 + r * (2.0 * u - 1.0)
        };
        let mut p = *nominal;
        p.mass_kg *= f(self.mass_rel);
        let j = [f(self.inertia_rel), f(self.inertia_rel), f(self.inertia_rel)];
        for i in 0..3 {
            p.inertia_kg_m2[i] *= if self.inertia_independent { j[i] } else { j[0] };
        }
        p.motor_time_constant_s *= f(self.motor_time_constant_rel);
        p.thrust_coeff_n_per_rad_s2 *= f(self.thrust_coeff_rel);
        p.torque_coeff_m *= f(self.torque_coeff_rel);
        for i in 0..3 {
            p.drag_coeff_body_n_per_mps[i] *= f(self.drag_rel);
        }
        p.gravity_mps2 *= f(self.gravity_rel);
        p
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_pcg::Pcg64Mcg;

    #[test]
    fn samples_in_range_and_reproducible() {
        let nom = VehicleParams::a300();
        let r = Randomization { drag_rel: 0.2, motor_time_constant_rel: 0.1, ..Randomization::default() };
        let mut rng = Pcg64Mcg::seed_from_u64(7);
        let draws: Vec<_> = (0..2000).map(|_| r.sample(&nom, &mut rng)).collect();
        let (mut mmin, mut mmax) = (f64::MAX, f64::MIN);
        for p in &draws {
            p.validate().unwrap();
            let rm = p.mass_kg / nom.mass_kg;
            assert!((0.7..1.3).contains(&rm), "{rm}");
            mmin = mmin.min(rm);
            mmax = mmax.max(rm);
            for i in 0..3 {
                let rj = p.inertia_kg_m2[i] / nom.inertia_kg_m2[i];
                assert!((0.7..1.3).contains(&rj));
                let rd = p.drag_coeff_body_n_per_mps[i] / nom.drag_coeff_body_n_per_mps[i];
                assert!((0.8..1.2).contains(&rd));
            }
            assert!((0.9..1.1).contains(&(p.motor_time_constant_s / nom.motor_time_constant_s)));
            assert_eq!(p.thrust_coeff_n_per_rad_s2, nom.thrust_coeff_n_per_rad_s2);
            assert_eq!(p.gravity_mps2, nom.gravity_mps2);
        }
        // The range is actually used (not a constant).
        assert!(mmin < 0.72 && mmax > 1.28, "{mmin} {mmax}");
        // Independent inertia: Jxx and Jyy differ.
        assert!(draws.iter().any(|p| p.inertia_kg_m2[0] != p.inertia_kg_m2[1]));
        // Same seed, same bits; another seed, other values.
        let mut rng2 = Pcg64Mcg::seed_from_u64(7);
        let again: Vec<_> = (0..2000).map(|_| r.sample(&nom, &mut rng2)).collect();
        assert_eq!(draws, again);
        let mut rng3 = Pcg64Mcg::seed_from_u64(8);
        assert_ne!(draws[0], r.sample(&nom, &mut rng3));
    }

    #[test]
    fn joint_inertia_keeps_ratios_and_off_is_identity() {
        let nom = VehicleParams::a300();
        let r = Randomization { inertia_independent: false, ..Randomization::default() };
        let mut rng = Pcg64Mcg::seed_from_u64(1);
        let p = r.sample(&nom, &mut rng);
        let k0 = p.inertia_kg_m2[0] / nom.inertia_kg_m2[0];
        let k2 = p.inertia_kg_m2[2] / nom.inertia_kg_m2[2];
        assert!((k0 - k2).abs() < 1e-12 && (k0 - 1.0).abs() > 1e-6);
        assert_eq!(Randomization::off().sample(&nom, &mut rng), nom);
    }

    #[test]
    fn validation_names_field() {
        let r = Randomization { gravity_rel: -0.1, ..Randomization::default() };
        assert!(r.validate().unwrap_err().to_string().contains("gravity_rel"));
    }
}
