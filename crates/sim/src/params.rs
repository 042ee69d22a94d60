//! Vehicle parameters, the presets `a300` and `lol`, and TOML vehicle files.

use crate::{invalid, SimError, STANDARD_GRAVITY_MPS2};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// rad/s per rpm: `2π / 60`.
pub const RAD_S_PER_RPM: f64 = std::f64::consts::PI / 30.0;

/// Physical parameters of one quadrotor (X frame, diagonal inertia).
///
/// All fields are SI. Thrust of motor i is `c_f Ω_i²`; the torque map is documented in
/// [`crate::dynamics`]. A vehicle TOML file holds exactly these keys (`gravity_mps2` may be
/// left out: it defaults to 9.8066 m/s² and [`crate::SimConfig::resolve_vehicle`] replaces it
/// by `[sim].gravity_mps2`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleParams {
    /// Mass [kg].
    pub mass_kg: f64,
    /// Diagonal of the inertia tensor in the body frame, (Jxx, Jyy, Jzz) [kg m²].
    pub inertia_kg_m2: [f64; 3],
    /// Distance from the centre of mass to each motor axis `l` [m] (X frame: motors at ±45°).
    pub arm_length_m: f64,
    /// Thrust coefficient `c_f`: thrust per squared motor speed [N/(rad/s)²].
    pub thrust_coeff_n_per_rad_s2: f64,
    /// Torque constant `κ`: yaw reaction torque per newton of thrust [m] (= N m / N).
    pub torque_coeff_m: f64,
    /// First-order motor time constant `k_mot` [s].
    pub motor_time_constant_s: f64,
    /// Lowest motor speed a command can ask for `Ω_min` [rad/s].
    pub motor_speed_min_rad_s: f64,
    /// Highest motor speed `Ω_max` [rad/s].
    pub motor_speed_max_rad_s: f64,
    /// Linear drag per body axis: `f_D = −D ⊙ v_body` [N/(m/s)].
    pub drag_coeff_body_n_per_mps: [f64; 3],
    /// Gravitational acceleration along −z world [m/s²].
    #[serde(default = "default_gravity")]
    pub gravity_mps2: f64,
}

fn default_gravity() -> f64 {
    STANDARD_GRAVITY_MPS2
}

/// Default drag for both presets: lol_nmpc's identified linear drag [0.26, 0.28, 0.42] N/(m/s)
/// (ctu-mrs/lol_nmpc, a 1.2 kg CTU quadrotor of the same class as the paper's 1.2 kg, 300 mm
/// vehicle). The MRS a300 model identifies none; zero drag would let the policy reach speeds the
/// real vehicle cannot, so the same values are used for `a300`.
pub const DEFAULT_DRAG_N_PER_MPS: [f64; 3] = [0.26, 0.28, 0.42];

/// The a300's yaw torque per newton of thrust κ [m], as the MRS model computes it from its
/// config: `km · 3 · r_prop` with km = 0.012 and r_prop = 0.089 m.
pub const MRS_A300_TORQUE_COEFF_M: f64 = 0.012 * 3.0 * 0.089;

impl Default for VehicleParams {
    fn default() -> Self {
        Self::a300()
    }
}

impl VehicleParams {
    /// The MRS multirotor simulator's `a300` (ctu-mrs/mrs_multirotor_simulator,
    /// config/uavs/a300.yaml): mass 1.21 kg, arm 0.15 m, body height 0.05 m, motor time constant
    /// 0.05 s, kf 4.5e-8 N/rpm², km 0.012, propeller radius 0.089 m, 3200–21400 rpm.
    ///
    /// Yaw torque: MRS scales the yaw row of its allocation matrix by `km · (3 r_prop) · kf`
    /// (include/mrs_multirotor_simulator/uav_system/multirotor_model.hpp), so
    /// κ = km · 3 · r_prop = 0.012 · 0.267 = 0.003204 m ([`MRS_A300_TORQUE_COEFF_M`]); reading km
    /// itself as κ would give 3.7× the yaw torque.
    ///
    /// Conversions: `c_f = kf · (30/π)²` = 4.5e-8 · 91.19 ≈ 4.1035e-6 N/(rad/s)²;
    /// Ω = rpm · π/30 → 335.1–2241.0 rad/s (per motor 0.46–20.6 N, thrust-to-weight ≈ 6.9).
    /// Inertia by MRS's own formula for a box: `Jxx = Jyy = m(3l² + h²)/12` = 0.0070583,
    /// `Jzz = m l²/2` = 0.0136125 kg m². Drag: [`DEFAULT_DRAG_N_PER_MPS`].
    pub fn a300() -> Self {
        let m = 1.21;
        let l = 0.15;
        let h = 0.05;
        let jxy = m * (3.0 * l * l + h * h) / 12.0;
        Self {
            mass_kg: m,
            inertia_kg_m2: [jxy, jxy, m * l * l / 2.0],
            arm_length_m: l,
            thrust_coeff_n_per_rad_s2: 4.5e-8 / (RAD_S_PER_RPM * RAD_S_PER_RPM),
            torque_coeff_m: MRS_A300_TORQUE_COEFF_M,
            motor_time_constant_s: 0.05,
            motor_speed_min_rad_s: 3200.0 * RAD_S_PER_RPM,
            motor_speed_max_rad_s: 21400.0 * RAD_S_PER_RPM,
            drag_coeff_body_n_per_mps: DEFAULT_DRAG_N_PER_MPS,
            gravity_mps2: STANDARD_GRAVITY_MPS2,
        }
    }

    /// CTU's NMPC model (ctu-mrs/lol_nmpc): mass 1.2 kg, inertia [0.007, 0.007, 0.010] kg m²,
    /// torque coefficient 0.012 m, per-motor thrust 0.5–17 N, motor time constant 0.03 s, linear
    /// drag [0.26, 0.28, 0.42] N/(m/s).
    ///
    /// lol_nmpc works in thrusts and gives no motor constant or arm, so this preset chooses:
    /// arm 0.15 m (the paper's 300 mm motor-to-motor diagonal), `c_f` equal to a300's
    /// 4.1035e-6 N/(rad/s)² (same motor/propeller class), and Ω limits from the thrust limits:
    /// `Ω = sqrt(f / c_f)` → 349.1 rad/s (0.5 N) to 2035.4 rad/s (17 N).
    pub fn lol() -> Self {
        let cf = 4.5e-8 / (RAD_S_PER_RPM * RAD_S_PER_RPM);
        Self {
            mass_kg: 1.2,
            inertia_kg_m2: [0.007, 0.007, 0.010],
            arm_length_m: 0.15,
            thrust_coeff_n_per_rad_s2: cf,
            torque_coeff_m: 0.012,
            motor_time_constant_s: 0.03,
            motor_speed_min_rad_s: (0.5 / cf).sqrt(),
            motor_speed_max_rad_s: (17.0 / cf).sqrt(),
            drag_coeff_body_n_per_mps: DEFAULT_DRAG_N_PER_MPS,
            gravity_mps2: STANDARD_GRAVITY_MPS2,
        }
    }

    /// The `a300` with the MRS config's km = 0.012 read as κ [m] itself: 3.7× the yaw torque of the
    /// MRS model ([`MRS_A300_TORQUE_COEFF_M`]), the yaw torque coefficient of CTU's lol_nmpc model
    /// of a vehicle of the same class ([`VehicleParams::lol`]). The vehicle the shipped policies
    /// were trained on (docs/SIM.md); every other value is the `a300`'s.
    pub fn a300_km_as_kappa() -> Self {
        Self { torque_coeff_m: 0.012, ..Self::a300() }
    }

    /// A preset by name (`a300`, `a300-km-as-kappa`, `lol`), or `None`.
    pub fn preset(name: &str) -> Option<Self> {
        match name {
            "a300" => Some(Self::a300()),
            "a300-km-as-kappa" => Some(Self::a300_km_as_kappa()),
            "lol" => Some(Self::lol()),
            _ => None,
        }
    }

    /// A preset name, or else a path to a TOML vehicle file (must end in `.toml` or exist).
    pub fn from_name_or_path(name: &str) -> Result<Self, SimError> {
        if let Some(p) = Self::preset(name) {
            return Ok(p);
        }
        let path = Path::new(name);
        if name.ends_with(".toml") || path.exists() {
            return Self::from_toml_file(path);
        }
        Err(SimError::UnknownVehicle { name: name.to_string() })
    }

    /// Parses and validates a vehicle TOML text; `origin` names it in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, SimError> {
        let p: Self = toml::from_str(text)
            .map_err(|e| SimError::VehicleFile { path: origin.to_string(), message: e.to_string() })?;
        p.validate()?;
        Ok(p)
    }

    /// Reads, parses and validates a vehicle TOML file.
    pub fn from_toml_file(path: &Path) -> Result<Self, SimError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| SimError::Io { path: path.display().to_string(), message: e.to_string() })?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// Checks every field; the error names the first offending one.
    pub fn validate(&self) -> Result<(), SimError> {
        fn pos(field: &str, x: f64) -> Result<(), SimError> {
            if x.is_finite() && x > 0.0 {
                Ok(())
            } else {
                Err(invalid(field, format!("must be finite and > 0, got {x}")))
            }
        }
        pos("mass_kg", self.mass_kg)?;
        for (i, j) in self.inertia_kg_m2.iter().enumerate() {
            pos(&format!("inertia_kg_m2[{i}]"), *j)?;
        }
        pos("arm_length_m", self.arm_length_m)?;
        pos("thrust_coeff_n_per_rad_s2", self.thrust_coeff_n_per_rad_s2)?;
        pos("torque_coeff_m", self.torque_coeff_m)?;
        pos("motor_time_constant_s", self.motor_time_constant_s)?;
        let (lo, hi) = (self.motor_speed_min_rad_s, self.motor_speed_max_rad_s);
        if !(lo.is_finite() && lo >= 0.0) {
            return Err(invalid("motor_speed_min_rad_s", format!("must be finite and >= 0, got {lo}")));
        }
        if !(hi.is_finite() && hi > lo) {
            return Err(invalid(
                "motor_speed_max_rad_s",
                format!("must be finite and > motor_speed_min_rad_s ({lo}), got {hi}"),
            ));
        }
        for (i, d) in self.drag_coeff_body_n_per_mps.iter().enumerate() {
            if !(d.is_finite() && *d >= 0.0) {
                return Err(invalid(
                    format!("drag_coeff_body_n_per_mps[{i}]"),
                    format!("must be finite and >= 0, got {d}"),
                ));
            }
        }
        if !(self.gravity_mps2.is_finite() && self.gravity_mps2 >= 0.0) {
            return Err(invalid("gravity_mps2", format!("must be finite and >= 0, got {}", self.gravity_mps2)));
        }
        Ok(())
    }

    /// Motor speed at which the four motors together carry the weight [rad/s]:
    /// `sqrt(m g / (4 c_f))`.
    pub fn hover_motor_speed_rad_s(&self) -> f64 {
        (self.mass_kg * self.gravity_mps2 / (4.0 * self.thrust_coeff_n_per_rad_s2)).sqrt()
    }

    /// Thrust of one motor at `Ω_min` and at `Ω_max` [N].
    pub fn motor_thrust_range_n(&self) -> (f64, f64) {
        let c = self.thrust_coeff_n_per_rad_s2;
        (c * self.motor_speed_min_rad_s.powi(2), c * self.motor_speed_max_rad_s.powi(2))
    }

    /// The TOML text of these parameters (as in `configs/vehicles/`).
    pub fn to_toml_string(&self) -> String {
        toml::to_string(self).expect("VehicleParams always serialises")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_match_notes() {
        let a = VehicleParams::a300();
        a.validate().unwrap();
        assert!((a.thrust_coeff_n_per_rad_s2 - 4.1035e-6).abs() < 1e-9);
        assert!((a.motor_speed_max_rad_s - 2241.0).abs() < 0.1);
        assert!((a.inertia_kg_m2[0] - 0.00706).abs() < 1e-5);
        assert!((a.inertia_kg_m2[2] - 0.0136).abs() < 1e-4);
        let (fmin, fmax) = a.motor_thrust_range_n();
        assert!((fmin - 0.46).abs() < 0.01 && (fmax - 20.6).abs() < 0.05, "{fmin} {fmax}");
        let l = VehicleParams::lol();
        l.validate().unwrap();
        let (fmin, fmax) = l.motor_thrust_range_n();
        assert!((fmin - 0.5).abs() < 1e-9 && (fmax - 17.0).abs() < 1e-9);
    }

    #[test]
    fn invalid_fields_are_named() {
        let mut p = VehicleParams::a300();
        p.mass_kg = -1.0;
        assert!(p.validate().unwrap_err().to_string().contains("mass_kg"));
        let mut p = VehicleParams::a300();
        p.inertia_kg_m2[1] = 0.0;
        assert!(p.validate().unwrap_err().to_string().contains("inertia_kg_m2[1]"));
        let mut p = VehicleParams::a300();
        p.motor_speed_max_rad_s = p.motor_speed_min_rad_s;
        assert!(p.validate().unwrap_err().to_string().contains("motor_speed_max_rad_s"));
        let mut p = VehicleParams::a300();
        p.motor_speed_min_rad_s = -1.0;
        assert!(p.validate().unwrap_err().to_string().contains("motor_speed_min_rad_s"));
        let mut p = VehicleParams::a300();
        p.torque_coeff_m = f64::NAN;
        assert!(p.validate().unwrap_err().to_string().contains("torque_coeff_m"));
    }

    #[test]
    fn toml_round_trip_and_errors() {
        let a = VehicleParams::a300();
        let back = VehicleParams::from_toml_str(&a.to_toml_string(), "mem").unwrap();
        assert_eq!(a, back);
        // Unknown key, missing key, wrong type, invalid value: each names the field.
        let text = a.to_toml_string();
        let e = VehicleParams::from_toml_str(&format!("{text}\nwingspan_m = 1.0\n"), "x").unwrap_err();
        assert!(matches!(e, SimError::VehicleFile { .. }) && e.to_string().contains("wingspan_m"), "{e}");
        let missing: String = text.lines().filter(|l| !l.starts_with("mass_kg")).collect::<Vec<_>>().join("\n");
        let e = VehicleParams::from_toml_str(&missing, "x").unwrap_err();
        assert!(e.to_string().contains("mass_kg"), "{e}");
        let wrong = text.replace("arm_length_m = 0.15", "arm_length_m = \"long\"");
        let e = VehicleParams::from_toml_str(&wrong, "x").unwrap_err();
        assert!(e.to_string().contains("arm_length_m"), "{e}");
        let neg = text.replace("arm_length_m = 0.15", "arm_length_m = -0.15");
        let e = VehicleParams::from_toml_str(&neg, "x").unwrap_err();
        assert!(matches!(e, SimError::InvalidParam { ref field, .. } if field == "arm_length_m"), "{e}");
    }

    /// A trace of the MRS model, derived: from hover, motors 3 and 4 (MRS numbering, yaw row
    /// `[-1, -1, 1, 1]`) commanded 8 % faster and motors 1 and 2 8 % slower than hover, held open
    /// loop. MRS integrates `d rpm/dt = (rpm_cmd − rpm)/k_mot` and
    /// `ψ̈ = km·(3 r_prop)·kf·Σ ±rpm² / Jzz` (pure yaw: diagonal inertia, no roll or pitch torque).
    /// Our motors 1 and 3 push yaw positive (`τz = κ (f1 − f2 + f3 − f4)`), so they take the
    /// faster command. The simulator must reproduce the yaw to 1e-4 rad over 1.5 s (the motor
    /// tips 0.15 m out then agree to 0.02 mm), and reading km as κ must not.
    #[test]
    fn a300_yaw_manoeuvre_matches_the_mrs_model() {
        let p = VehicleParams::a300();
        let (km, r_prop, kf_rpm, k_mot, jzz) = (0.012, 0.089, 4.5e-8, 0.05, p.inertia_kg_m2[2]);
        let hover_rpm = p.hover_motor_speed_rad_s() / RAD_S_PER_RPM;
        let (up, down) = (1.08 * hover_rpm, 0.92 * hover_rpm);
        // MRS trace, RK4 at 0.1 ms on (rpm_up, rpm_down, ψ, ψ̇).
        let f = |x: [f64; 4]| {
            let tz = km * 3.0 * r_prop * kf_rpm * 2.0 * (x[0] * x[0] - x[1] * x[1]);
            [(up - x[0]) / k_mot, (down - x[1]) / k_mot, x[3], tz / jzz]
        };
        let mut x = [hover_rpm, hover_rpm, 0.0, 0.0];
        let h = 1e-4;
        let mut mrs = Vec::new();
        for k in 1..=15_000 {
            let a = f(x);
            let b = f(std::array::from_fn(|i| x[i] + 0.5 * h * a[i]));
            let c = f(std::array::from_fn(|i| x[i] + 0.5 * h * b[i]));
            let d = f(std::array::from_fn(|i| x[i] + h * c[i]));
            x = std::array::from_fn(|i| x[i] + h / 6.0 * (a[i] + 2.0 * b[i] + 2.0 * c[i] + d[i]));
            if k % 5000 == 0 {
                mrs.push(x[2]);
            }
        }
        let fly = |params: VehicleParams| {
            let state = crate::State::hover_at([0.0; 3], &params);
            let mut q = crate::Quadrotor::new(params, crate::RateControllerConfig::default(), state);
            let cmd = [up, down, up, down].map(|rpm| rpm * RAD_S_PER_RPM);
            let mut yaw = Vec::new();
            for k in 1..=1500 {
                q.step_motor_cmd(cmd, 1e-3).unwrap();
                if k % 500 == 0 {
                    yaw.push(2.0 * q.state.quat_body_to_world[3].atan2(q.state.quat_body_to_world[0]));
                }
            }
            yaw
        };
        let ours = fly(p);
        for (a, b) in ours.iter().zip(&mrs) {
            assert!((a - b).abs() < 1e-4, "yaw {a} rad, MRS {b} rad");
        }
        assert!(mrs[2] > 0.4, "the manoeuvre turns: {mrs:?}");
        let km_as_kappa = fly(VehicleParams { torque_coeff_m: 0.012, ..p });
        assert!((km_as_kappa[2] / mrs[2] - 0.012 / MRS_A300_TORQUE_COEFF_M).abs() < 0.05, "{km_as_kappa:?}");
    }

    #[test]
    fn hover_speed_balances_weight() {
        let p = VehicleParams::a300();
        let w = p.hover_motor_speed_rad_s();
        let f = 4.0 * p.thrust_coeff_n_per_rad_s2 * w * w;
        assert!((f - p.mass_kg * p.gravity_mps2).abs() < 1e-12);
    }
}
