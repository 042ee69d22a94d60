//! `aerodash.Sim`: one simulated vehicle (`sim::Quadrotor`: rigid body, motors, RK4 at `sim.dt_s`)
//! stepped with collective thrust and body rates through the rate controller, or with motor speed
//! commands.

use crate::{error, from_error, load_config};
use pyo3::prelude::*;
use std::path::PathBuf;

/// One vehicle of the `[sim]` configuration (nominal parameters), hovering at the origin.
#[pyclass(module = "aerodash._native", subclass)]
pub struct Sim {
    quad: sim::Quadrotor,
    params: sim::VehicleParams,
    dt_s: f64,
    time_s: f64,
}

/// Three finite values named `name`.
fn finite<const N: usize>(name: &str, v: [f64; N]) -> PyResult<[f64; N]> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(k) => Err(error(format!("{name}[{k}]: must be finite, got {}", v[k]))),
        None => Ok(v),
    }
}

impl Sim {
    fn after(&mut self, result: Result<(), sim::SimError>, steps: usize) -> PyResult<()> {
        result.map_err(|e| from_error(&e))?;
        self.time_s += steps as f64 * self.dt_s;
        Ok(())
    }
}

#[pymethods]
impl Sim {
    /// The vehicle of `config` (a TOML file; default `configs/default.toml`) with `overrides`
    /// (`key.path=value`, e.g. `sim.vehicle=a300-km-as-kappa`).
    #[new]
    #[pyo3(signature = (config=None, overrides=Vec::new()))]
    fn new(config: Option<PathBuf>, overrides: Vec<String>) -> PyResult<Self> {
        let cfg = load_config(config.as_ref(), &overrides)?;
        let quad = cfg.sim.make_quadrotor([0.0; 3]).map_err(|e| from_error(&e))?;
        Ok(Self { params: quad.params, quad, dt_s: cfg.sim.dt_s, time_s: 0.0 })
    }

    /// Puts the vehicle at `pos_world` [m] with heading `yaw_rad` [rad] and velocity `vel_world`
    /// [m/s], level, motors at hover speed, controller memory cleared; the clock back to 0.
    #[pyo3(signature = (pos_world=[0.0; 3], yaw_rad=0.0, vel_world=[0.0; 3]))]
    fn reset(&mut self, pos_world: [f64; 3], yaw_rad: f64, vel_world: [f64; 3]) -> PyResult<()> {
        let pos_world = finite("pos_world", pos_world)?;
        let [yaw_rad] = finite("yaw_rad", [yaw_rad])?;
        let vel_world = finite("vel_world", vel_world)?;
        let mut state = sim::State::hover_at_yaw(pos_world, yaw_rad, &self.params);
        state.vel_world = vel_world;
        self.quad.reset(state, self.params);
        self.time_s = 0.0;
        Ok(())
    }

    /// `steps` simulator steps with the rate controller tracking collective mass-normalised thrust
    /// `thrust_mps2` [m/s²] and body rates `rates_body_rad_s` [rad/s].
    #[pyo3(signature = (thrust_mps2, rates_body_rad_s, steps=1))]
    fn step_ctbr(&mut self, thrust_mps2: f64, rates_body_rad_s: [f64; 3], steps: usize) -> PyResult<()> {
        let [thrust_mps2] = finite("thrust_mps2", [thrust_mps2])?;
        let rates_body_rad_s = finite("rates_body_rad_s", rates_body_rad_s)?;
        let cmd = sim::Ctbr { thrust_mps2, rates_body_rad_s };
        let r = self.quad.step_ctbr_n(&cmd, steps, self.dt_s);
        self.after(r, steps)
    }

    /// `steps` simulator steps with motor speed commands `motor_speed_cmd_rad_s` [rad/s] (motors
    /// 1–4: front-left, front-right, rear-right, rear-left; clamped to the vehicle's limits).
    #[pyo3(signature = (motor_speed_cmd_rad_s, steps=1))]
    fn step_motors(&mut self, motor_speed_cmd_rad_s: [f64; 4], steps: usize) -> PyResult<()> {
        let cmd = finite("motor_speed_cmd_rad_s", motor_speed_cmd_rad_s)?;
        for _ in 0..steps {
            let r = self.quad.step_motor_cmd(cmd, self.dt_s);
            self.after(r, 1)?;
        }
        Ok(())
    }

    /// Simulated time since the last reset [s].
    #[getter]
    fn time_s(&self) -> f64 {
        self.time_s
    }

    /// Integration step [s].
    #[getter]
    fn dt_s(&self) -> f64 {
        self.dt_s
    }

    /// Mass of the vehicle [kg].
    #[getter]
    fn mass_kg(&self) -> f64 {
        self.params.mass_kg
    }

    /// Motor speed that hovers the vehicle [rad/s].
    #[getter]
    fn hover_motor_speed_rad_s(&self) -> f64 {
        self.params.hover_motor_speed_rad_s()
    }

    /// Position of the centre of mass [m, world, z up].
    #[getter]
    fn pos_world(&self) -> [f64; 3] {
        self.quad.state.pos_world
    }

    /// Velocity [m/s, world].
    #[getter]
    fn vel_world(&self) -> [f64; 3] {
        self.quad.state.vel_world
    }

    /// Attitude, unit quaternion body→world (w, x, y, z).
    #[getter]
    fn quat_body_to_world(&self) -> [f64; 4] {
        self.quad.state.quat_body_to_world
    }

    /// Angular velocity in the body frame [rad/s].
    #[getter]
    fn omega_body(&self) -> [f64; 3] {
        self.quad.state.omega_body
    }

    /// Speeds of motors 1–4 [rad/s].
    #[getter]
    fn motor_speed_rad_s(&self) -> [f64; 4] {
        self.quad.state.motor_speed_rad_s
    }

    /// Heading, the twist of the attitude about world z [rad].
    #[getter]
    fn heading_rad(&self) -> f64 {
        self.quad.state.heading_rad()
    }
}
