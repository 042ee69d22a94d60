//! `aerodash sim`: replay open-loop commands from a CSV in the simulator (the file format and the
//! replay are `sim::replay`'s); this command reads the flags, the file and writes the states.

use crate::Global;
use anyhow::{bail, Context, Result};
use sim::{Quadrotor, State};
use std::io::Write;
use std::path::{Path, PathBuf};

/// Arguments of `aerodash sim`.
///
/// Frames: world z up (ENU-like); body x forward, y left, z up (thrust along +z body); quaternion
/// body→world (w, x, y, z). Motors: 1 front-left, 2 front-right, 3 rear-right, 4 rear-left; 1 and
/// 3 spin clockwise seen from above, 2 and 4 counter-clockwise (see docs/SIM.md).
#[derive(Debug, clap::Args)]
#[command(
    after_help = "Command CSV headers: `t,omega_cmd_1,omega_cmd_2,omega_cmd_3,omega_cmd_4` (motor speeds, rad/s) \
or `t,thrust,wx,wy,wz` (CTBR: m/s^2, body rad/s). Each row holds until the next. Output columns: \
t,px,py,pz,qw,qx,qy,qz,vx,vy,vz,wx,wy,wz,o1,o2,o3,o4 (world m, m/s; body rad/s; motor rad/s). \
Motors: 1 front-left, 2 front-right, 3 rear-right, 4 rear-left; 1 and 3 clockwise from above."
)]
pub struct SimArgs {
    /// Command CSV (motor speeds or CTBR, detected by the header).
    #[arg(long, value_name = "FILE")]
    pub commands: PathBuf,
    /// Vehicle: preset `a300` or `lol`, or a vehicle TOML file (default: `[sim].vehicle`).
    #[arg(long, value_name = "NAME|FILE.toml")]
    pub vehicle: Option<String>,
    /// Initial position, world frame [m].
    #[arg(long, value_name = "X,Y,Z", allow_hyphen_values = true, default_value = "0,0,0")]
    pub position: String,
    /// Initial velocity, world frame [m/s].
    #[arg(long, value_name = "X,Y,Z", allow_hyphen_values = true, default_value = "0,0,0")]
    pub velocity: String,
    /// Initial attitude, quaternion body→world (normalised here).
    #[arg(long, value_name = "W,X,Y,Z", allow_hyphen_values = true, default_value = "1,0,0,0")]
    pub quaternion: String,
    /// Initial body rates [rad/s].
    #[arg(long, value_name = "X,Y,Z", allow_hyphen_values = true, default_value = "0,0,0")]
    pub omega: String,
    /// Initial motor speeds [rad/s]: four values, or one for all (default: hover speed).
    #[arg(long, value_name = "O1,O2,O3,O4", allow_hyphen_values = true)]
    pub motor_speed: Option<String>,
    /// Integration step [s] (default: `[sim].dt_s`).
    #[arg(long, value_name = "S")]
    pub dt: Option<f64>,
    /// Simulated time [s] (default: the last row's t).
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
    /// Output CSV of states.
    #[arg(long, value_name = "FILE", default_value = "states.csv")]
    pub out: PathBuf,
    /// Write every N-th step (the initial state is always written).
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub every: usize,
}

fn parse_vec<const N: usize>(flag: &str, s: &str) -> Result<[f64; N]> {
    let parts: Vec<&str> = s.split(',').map(|x| x.trim()).collect();
    if parts.len() != N {
        bail!("{flag}: expected {N} comma-separated numbers, got `{s}`");
    }
    let mut out = [0.0; N];
    for (i, p) in parts.iter().enumerate() {
        let x: f64 = p.parse().map_err(|_| anyhow::anyhow!("{flag}: `{p}` is not a number"))?;
        if !x.is_finite() {
            bail!("{flag}: `{p}` is not finite");
        }
        out[i] = x;
    }
    Ok(out)
}

fn initial_state(args: &SimArgs, p: &sim::VehicleParams) -> Result<State> {
    let mut s = State::hover_at(parse_vec::<3>("--position", &args.position)?, p);
    s.vel_world = parse_vec::<3>("--velocity", &args.velocity)?;
    let q = parse_vec::<4>("--quaternion", &args.quaternion)?;
    let n = q.iter().map(|x| x * x).sum::<f64>().sqrt();
    if !(n > 1e-9) {
        bail!("--quaternion: must not be zero");
    }
    s.quat_body_to_world = q.map(|x| x / n);
    s.omega_body = parse_vec::<3>("--omega", &args.omega)?;
    if let Some(m) = &args.motor_speed {
        s.motor_speed_rad_s = if m.contains(',') {
            parse_vec::<4>("--motor-speed", m)?
        } else {
            [parse_vec::<1>("--motor-speed", m)?[0]; 4]
        };
        if s.motor_speed_rad_s.iter().any(|x| *x < 0.0) {
            bail!("--motor-speed: must be >= 0 rad/s");
        }
    }
    Ok(s)
}

/// Runs the replay; returns the number of steps simulated.
pub fn replay(args: &SimArgs, global: &Global) -> Result<usize> {
    let cfg = global.config()?;
    let mut sc = cfg.sim.clone();
    if let Some(v) = &args.vehicle {
        sc.vehicle = v.clone();
    }
    if let Some(dt) = args.dt {
        if !(dt.is_finite() && dt > 0.0 && dt <= 0.1) {
            bail!("--dt: must be in (0, 0.1] s, got {dt}");
        }
        sc.dt_s = dt;
    }
    if args.every == 0 {
        bail!("--every: must be at least 1");
    }
    let params = sc.resolve_vehicle().context("vehicle")?;
    let text = std::fs::read_to_string(&args.commands)
        .with_context(|| format!("cannot read command file {}", args.commands.display()))?;
    let cmds = sim::replay::parse_commands(&text, &args.commands.display().to_string())?;
    let times = cmds.times();
    let duration = args.duration.unwrap_or(*times.last().expect("non-empty"));
    if !(duration.is_finite() && duration >= 0.0) {
        bail!("--duration: must be finite and >= 0, got {duration}");
    }
    let dt = sc.dt_s;
    let n_steps = (duration / dt).round() as usize;
    let state = initial_state(args, &params)?;
    let mut q = Quadrotor::new(params, sc.rate_controller, state);
    write_states(&args.out, |w| {
        sim::replay::replay(&mut q, &cmds, n_steps, dt, args.every, |t, s| {
            writeln!(w, "{}", sim::replay::state_row(t, s))
        })?;
        Ok(())
    })?;
    // The resolved config beside the states, with --vehicle and --dt as flown.
    let mut flown_cfg = cfg.clone();
    flown_cfg.sim = sc.clone();
    flown_cfg.write_resolved_beside(&args.out)?;
    let p = q.state.pos_world;
    eprintln!(
        "sim: {n_steps} steps of {dt} s on `{}`; final position [{:.4}, {:.4}, {:.4}] m; wrote {}",
        sc.vehicle,
        p[0],
        p[1],
        p[2],
        args.out.display()
    );
    Ok(n_steps)
}

fn write_states(path: &Path, body: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> Result<()>) -> Result<()> {
    if let Some(dir) = path.parent() {
        if !dir.as_os_str().is_empty() {
            std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        }
    }
    let f = std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    let mut w = std::io::BufWriter::new(f);
    writeln!(w, "{}", sim::replay::STATE_COLUMNS)?;
    body(&mut w)?;
    w.flush().with_context(|| format!("cannot write {}", path.display()))
}

pub fn run(args: SimArgs, global: &Global) -> Result<()> {
    replay(&args, global).map(|_| ())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vector_flags() {
        assert_eq!(parse_vec::<3>("--position", "-1, 2,3.5").unwrap(), [-1.0, 2.0, 3.5]);
        assert!(parse_vec::<3>("--position", "1,2").unwrap_err().to_string().contains("--position"));
    }
}
