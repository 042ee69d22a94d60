//! Open-loop replay of a command sequence (`aerodash sim`).
//!
//! The command CSV has a header naming its kind:
//! - motor speeds: `t,omega_cmd_1,omega_cmd_2,omega_cmd_3,omega_cmd_4` [s, rad/s], clamped to the
//!   vehicle's limits;
//! - CTBR: `t,thrust,wx,wy,wz` [s, m/s² mass-normalised collective thrust, body rates rad/s],
//!   through the body-rate controller (`[sim.rate_controller]`).
//!
//! Row k's command holds for `t ∈ [t_k, t_{k+1})` (the first row also before its t, the last row
//! until the end). Times must not decrease; values must be finite numbers. Empty lines and lines
//! starting with `#` are skipped. The flown states are written as [`STATE_COLUMNS`].

use crate::{Ctbr, Quadrotor, State};

/// Errors of reading or replaying a command sequence.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The command file is malformed; the message names the line and the column.
    #[error("{0}")]
    Commands(String),
    /// The simulation stopped (a non-finite state or command).
    #[error("simulation stopped at t = {t_s} s (step {step})")]
    Stopped {
        /// Simulated time of the failing step [s].
        t_s: f64,
        /// Index of the failing step.
        step: usize,
        /// The simulator's error.
        #[source]
        source: crate::SimError,
    },
    /// Writing a state row failed.
    #[error("writing the states")]
    Write(#[source] std::io::Error),
}

/// The commands of a CSV file.
#[derive(Debug, Clone, PartialEq)]
pub enum Commands {
    /// Motor speed commands (t [s], Ω_c [rad/s]).
    Motor(Vec<(f64, [f64; 4])>),
    /// CTBR commands (t [s], command).
    Ctbr(Vec<(f64, Ctbr)>),
}

impl Commands {
    /// The rows' times [s].
    pub fn times(&self) -> Vec<f64> {
        match self {
            Commands::Motor(v) => v.iter().map(|r| r.0).collect(),
            Commands::Ctbr(v) => v.iter().map(|r| r.0).collect(),
        }
    }
}

/// Header of a motor-speed command file.
pub const MOTOR_HEADER: [&str; 5] = ["t", "omega_cmd_1", "omega_cmd_2", "omega_cmd_3", "omega_cmd_4"];
/// Header of a CTBR command file.
pub const CTBR_HEADER: [&str; 5] = ["t", "thrust", "wx", "wy", "wz"];
/// Columns of the state rows: t [s], position [m, world], quaternion body→world (w, x, y, z),
/// velocity [m/s, world], body rates [rad/s, body], motor speeds [rad/s].
pub const STATE_COLUMNS: &str = "t,px,py,pz,qw,qx,qy,qz,vx,vy,vz,wx,wy,wz,o1,o2,o3,o4";

/// Parses a command CSV (`origin` names it in errors); errors name the line and the column.
pub fn parse_commands(text: &str, origin: &str) -> Result<Commands, ReplayError> {
    let bad = |m: String| ReplayError::Commands(m);
    let mut lines = text.lines().enumerate().filter(|(_, l)| {
        let t = l.trim();
        !t.is_empty() && !t.starts_with('#')
    });
    let Some((hl, header)) = lines.next() else {
        return Err(bad(format!(
            "{origin}: empty command file (expected a header `{}` or `{}`)",
            MOTOR_HEADER.join(","),
            CTBR_HEADER.join(",")
        )));
    };
    let cols: Vec<&str> = header.split(',').map(|c| c.trim()).collect();
    let names = if cols == MOTOR_HEADER {
        MOTOR_HEADER
    } else if cols == CTBR_HEADER {
        CTBR_HEADER
    } else {
        return Err(bad(format!(
            "{origin} line {}: unrecognised header `{}`: expected `{}` (motor speeds) or `{}` (CTBR)",
            hl + 1,
            header.trim(),
            MOTOR_HEADER.join(","),
            CTBR_HEADER.join(",")
        )));
    };
    let mut rows: Vec<(f64, [f64; 4])> = Vec::new();
    for (i, line) in lines {
        let n = i + 1;
        let fields: Vec<&str> = line.split(',').map(|c| c.trim()).collect();
        if fields.len() != 5 {
            return Err(bad(format!(
                "{origin} line {n}: expected 5 columns ({}), found {}",
                names.join(","),
                fields.len()
            )));
        }
        let mut v = [0.0; 5];
        for (k, f) in fields.iter().enumerate() {
            let x: f64 = f
                .parse()
                .map_err(|_| bad(format!("{origin} line {n}, column `{}`: `{f}` is not a number", names[k])))?;
            if !x.is_finite() {
                return Err(bad(format!("{origin} line {n}, column `{}`: value `{f}` is not finite", names[k])));
            }
            v[k] = x;
        }
        if let Some(prev) = rows.last() {
            if v[0] < prev.0 {
                return Err(bad(format!(
                    "{origin} line {n}, column `t`: time {} is before the previous row's {}",
                    v[0], prev.0
                )));
            }
        }
        if names == MOTOR_HEADER && v[1..].iter().any(|x| *x < 0.0) {
            return Err(bad(format!("{origin} line {n}: motor speed commands must be >= 0 rad/s")));
        }
        rows.push((v[0], [v[1], v[2], v[3], v[4]]));
    }
    if rows.is_empty() {
        return Err(bad(format!("{origin}: no command rows after the header")));
    }
    Ok(if names == MOTOR_HEADER {
        Commands::Motor(rows)
    } else {
        Commands::Ctbr(
            rows.into_iter()
                .map(|(t, r)| (t, Ctbr { thrust_mps2: r[0], rates_body_rad_s: [r[1], r[2], r[3]] }))
                .collect(),
        )
    })
}

/// One state row in the order of [`STATE_COLUMNS`], without the line break.
pub fn state_row(t_s: f64, s: &State) -> String {
    let mut out = format!("{t_s}");
    for x in s
        .pos_world
        .iter()
        .chain(&s.quat_body_to_world)
        .chain(&s.vel_world)
        .chain(&s.omega_body)
        .chain(&s.motor_speed_rad_s)
    {
        out.push_str(&format!(",{x}"));
    }
    out
}

/// Replays `cmds` on `quad` for `n_steps` steps of `dt_s` [s], calling `on_state(t, state)` for
/// the initial state, after every `every`-th step and after the last one; returns the number of
/// steps simulated.
pub fn replay(
    quad: &mut Quadrotor,
    cmds: &Commands,
    n_steps: usize,
    dt_s: f64,
    every: usize,
    mut on_state: impl FnMut(f64, &State) -> std::io::Result<()>,
) -> Result<usize, ReplayError> {
    let times = cmds.times();
    on_state(0.0, &quad.state).map_err(ReplayError::Write)?;
    let mut row = 0;
    for k in 0..n_steps {
        let t = k as f64 * dt_s;
        while row + 1 < times.len() && times[row + 1] <= t + 1e-9 * dt_s {
            row += 1;
        }
        let r = match cmds {
            Commands::Motor(v) => quad.step_motor_cmd(v[row].1, dt_s),
            Commands::Ctbr(v) => quad.step_ctbr(&v[row].1, dt_s),
        };
        r.map_err(|source| ReplayError::Stopped { t_s: t, step: k, source })?;
        if (k + 1) % every.max(1) == 0 || k + 1 == n_steps {
            on_state((k + 1) as f64 * dt_s, &quad.state).map_err(ReplayError::Write)?;
        }
    }
    Ok(n_steps)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_both_kinds_and_rejects_bad_rows() {
        let m =
            parse_commands("t,omega_cmd_1,omega_cmd_2,omega_cmd_3,omega_cmd_4\n0,1,2,3,4\n0.5,5,6,7,8\n", "m").unwrap();
        assert!(matches!(m, Commands::Motor(ref v) if v.len() == 2 && v[1].1 == [5.0, 6.0, 7.0, 8.0]));
        let c = parse_commands("# comment\nt, thrust, wx, wy, wz\n0, 9.8, 0, 0.5, 0\n", "c").unwrap();
        assert!(matches!(c, Commands::Ctbr(ref v) if v[0].1.rates_body_rad_s[1] == 0.5));
        let e = parse_commands("t,a,b,c,d\n0,1,2,3,4\n", "f").unwrap_err().to_string();
        assert!(e.contains("line 1") && e.contains("header"), "{e}");
        let e = parse_commands("t,thrust,wx,wy,wz\n0,9.8,x,0,0\n", "f").unwrap_err().to_string();
        assert!(e.contains("line 2") && e.contains("`wx`"), "{e}");
        let e = parse_commands("t,thrust,wx,wy,wz\n0,NaN,0,0,0\n", "f").unwrap_err().to_string();
        assert!(e.contains("`thrust`") && e.contains("not finite"), "{e}");
        let e = parse_commands("t,thrust,wx,wy,wz\n1,9,0,0,0\n0.5,9,0,0,0\n", "f").unwrap_err().to_string();
        assert!(e.contains("line 3") && e.contains("`t`"), "{e}");
        let e = parse_commands("t,thrust,wx,wy,wz\n1,9,0,0\n", "f").unwrap_err().to_string();
        assert!(e.contains("5 columns"), "{e}");
    }

    #[test]
    fn a_hover_command_replays_to_a_hover_and_reports_every_nth_state() {
        let p = crate::VehicleParams::a300();
        let mut q = Quadrotor::new(p, crate::RateControllerConfig::default(), State::hover_at([0.0; 3], &p));
        let cmds = Commands::Ctbr(vec![(0.0, Ctbr::hover(&p))]);
        let mut rows = Vec::new();
        let n = replay(&mut q, &cmds, 100, 0.001, 30, |t, s| {
            rows.push((t, s.pos_world));
            Ok(())
        })
        .unwrap();
        assert_eq!(n, 100);
        // The initial state, steps 30, 60, 90 and the last.
        let times: Vec<f64> = rows.iter().map(|r| (r.0 * 1000.0).round()).collect();
        assert_eq!(times, [0.0, 30.0, 60.0, 90.0, 100.0]);
        assert!(rows.iter().all(|r| r.1.iter().all(|x| x.abs() < 1e-6)), "{rows:?}");
        assert_eq!(state_row(0.5, &q.state).split(',').count(), STATE_COLUMNS.split(',').count());
    }
}
