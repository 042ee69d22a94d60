//! `aerodash inspect`: the rest point of a policy (where its deterministic action holds the
//! vehicle when it starts hovering at the goal), at several goal headings.

use super::common::{factory, resolve_config, ControllerArgs, ControllerFlag};
use crate::Global;
use anyhow::{bail, Result};
use std::path::PathBuf;

/// Arguments of `aerodash inspect`.
#[derive(Debug, clap::Args)]
pub struct InspectArgs {
    /// Policy directory (policy.safetensors + config.resolved.toml) or policy file.
    #[arg(long, value_name = "DIR")]
    pub policy: PathBuf,
    /// Goal headings to fly [rad] (comma-separated); default 0, π/2, π, −π/2.
    #[arg(long, value_name = "RAD,...", value_delimiter = ',', allow_hyphen_values = true)]
    pub goal_heading: Vec<f64>,
    /// Flight length [s].
    #[arg(long, value_name = "S", default_value_t = 10.0)]
    pub duration: f64,
    /// The rest point is the mean over the last this many seconds [s].
    #[arg(long, value_name = "S", default_value_t = 2.0)]
    pub window: f64,
    /// Fly a vehicle sampled from sim.randomization instead of the nominal one.
    #[arg(long)]
    pub randomize_dynamics: bool,
    /// Seed of the randomised vehicle.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: InspectArgs, global: &Global) -> Result<()> {
    let ctl =
        ControllerArgs { controller: ControllerFlag::Policy, policy: Some(args.policy.clone()), pmm_max_vel: None };
    let cfg = resolve_config(global, &ctl)?;
    let (substeps, make) = factory(&cfg, &ctl)?;
    let vehicle = super::common::flight_vehicle(&cfg, args.randomize_dynamics, args.seed)?;
    let pi = std::f64::consts::PI;
    let headings = if args.goal_heading.is_empty() { vec![0.0, 0.5 * pi, pi, -0.5 * pi] } else { args.goal_heading };
    if let Some(h) = headings.iter().find(|h| !h.is_finite()) {
        bail!("--goal-heading must be finite numbers of radians, got {h}");
    }
    let setup = eval::FlightSetup { vehicle, sim_cfg: &cfg.sim, eval_cfg: &cfg.eval, substeps, pmm_time_s: 0.0 };
    let mut points = Vec::with_capacity(headings.len());
    for &h in &headings {
        let mut c = make()?;
        points.push(eval::rest_point(c.as_mut(), &setup, h, args.duration, args.window)?);
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&points)?);
        return Ok(());
    }
    println!(
        "rest point over the last {} s of {} s from a hover at the goal (goal frame: x along the goal heading, z up)",
        args.window, args.duration
    );
    println!("goal heading [rad]   offset x / y / z [m]        |offset| [m]   heading offset [rad]   speed [m/s]");
    for r in &points {
        let o = r.offset_goal_m;
        println!(
            "{:>18.3}   {:>7.3} / {:>7.3} / {:>7.3}   {:>12.3}   {:>20.4}   {:>11.3}",
            r.goal_heading_rad, o[0], o[1], o[2], r.offset_m, r.heading_offset_rad, r.speed_mps
        );
    }
    Ok(())
}
