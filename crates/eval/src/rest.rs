//! The rest point of a controller: where it holds the vehicle when it starts hovering at the goal.
//!
//! A learned policy has no integrator of its own, and its hover is an equilibrium of the network
//! with its previous-action input; PPO moves that equilibrium (docs/PPO.md, "What moves the hover
//! point"). [`rest_point`] measures it: the flight starts at rest at the goal (the origin) with the
//! goal heading, the controller flies for `duration_s`, and the rest point is the mean position,
//! heading and velocity over the last `window_s`, in the goal frame.

use crate::tasks::{GoalSpec, StartSpec};
use crate::{fly, Controller, EvalError, FlightSetup, FlightTask};
use serde::Serialize;

/// Where a controller holds the vehicle (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RestPoint {
    /// The goal heading flown [rad].
    pub goal_heading_rad: f64,
    /// Mean position relative to the goal over the window, in the goal frame (x forward along the
    /// goal heading, z up) [m].
    pub offset_goal_m: [f64; 3],
    /// Its length [m].
    pub offset_m: f64,
    /// Mean heading relative to the goal heading over the window, wrapped to ±π [rad].
    pub heading_offset_rad: f64,
    /// Mean speed over the window [m/s].
    pub speed_mps: f64,
}

/// Flies `controller` from a hover at the goal (the origin, at `goal_heading_rad`) for
/// `duration_s` and averages the last `window_s` (both in seconds, `0 < window_s ≤ duration_s`).
/// `setup.pmm_time_s` is ignored: the flight lasts `duration_s`.
pub fn rest_point(
    controller: &mut dyn Controller,
    setup: &FlightSetup,
    goal_heading_rad: f64,
    duration_s: f64,
    window_s: f64,
) -> Result<RestPoint, EvalError> {
    if !(duration_s.is_finite() && window_s.is_finite() && window_s > 0.0 && window_s <= duration_s) {
        return Err(EvalError::Invalid {
            field: "--duration / --window",
            reason: format!("need 0 < window ≤ duration, finite, got {window_s} s and {duration_s} s"),
        });
    }
    if !goal_heading_rad.is_finite() {
        return Err(EvalError::Invalid {
            field: "--goal-heading",
            reason: format!("must be finite, got {goal_heading_rad}"),
        });
    }
    let task = FlightTask {
        id: "rest".into(),
        start: StartSpec { position: [0.0; 3], velocity: [0.0; 3], heading: goal_heading_rad },
        waypoints: vec![],
        goal: GoalSpec { position: [0.0; 3], heading: goal_heading_rad },
    };
    let eval_cfg = crate::EvalConfig { time_factor: 0.0, time_margin_s: duration_s, ..setup.eval_cfg.clone() };
    let s = FlightSetup { eval_cfg: &eval_cfg, pmm_time_s: 0.0, ..*setup };
    let (res, log) = fly(&task, controller, &s, true);
    if let Some(e) = res.error {
        return Err(EvalError::Flight { id: task.id, reason: e });
    }
    let control_dt = setup.sim_cfg.dt_s * setup.substeps as f64;
    let n = ((window_s / control_dt).round() as usize).clamp(1, log.len().max(1));
    let tail = &log[log.len().saturating_sub(n)..];
    let k = tail.len().max(1) as f64;
    let mut p = [0.0; 3];
    let (mut dpsi, mut speed) = (0.0, 0.0);
    for row in tail {
        for (j, pj) in p.iter_mut().enumerate() {
            *pj += row.state.pos_world[j] / k;
        }
        dpsi += task::reward::wrap_pi(row.state.heading_rad() - goal_heading_rad) / k;
        speed += row.state.vel_world.iter().map(|v| v * v).sum::<f64>().sqrt() / k;
    }
    let offset_goal_m = task::obs::turn_to_goal(p, goal_heading_rad);
    let offset_m = offset_goal_m.iter().map(|v| v * v).sum::<f64>().sqrt();
    Ok(RestPoint { goal_heading_rad, offset_goal_m, offset_m, heading_offset_rad: dpsi, speed_mps: speed })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn nmpc() -> crate::NmpcController {
        let sim_cfg = sim::SimConfig::default();
        let mcfg = mpc::MpcConfig::default();
        let model = crate::mpc_model_for(&sim_cfg.resolve_vehicle().unwrap(), &mcfg.model, sim_cfg.gravity_mps2);
        let pcfg = pmm::PmmConfig::default();
        crate::NmpcController::new(&mcfg, model, pmm::Limits::from_config(&pcfg), pcfg).unwrap()
    }

    #[test]
    fn the_nmpc_rests_at_the_goal_at_every_heading_and_bad_windows_are_refused() {
        let sim_cfg = sim::SimConfig::default();
        let eval_cfg = crate::EvalConfig::default();
        let setup = FlightSetup {
            vehicle: sim_cfg.resolve_vehicle().unwrap(),
            sim_cfg: &sim_cfg,
            eval_cfg: &eval_cfg,
            substeps: 10,
            pmm_time_s: 5.0,
        };
        for psi in [0.0, 2.0, -3.0] {
            let r = rest_point(&mut nmpc(), &setup, psi, 3.0, 1.0).unwrap();
            assert_eq!(r.goal_heading_rad, psi);
            assert!(r.offset_m < 0.02 && r.heading_offset_rad.abs() < 0.01 && r.speed_mps < 0.02, "{r:?}");
            let len = r.offset_goal_m.iter().map(|v| v * v).sum::<f64>().sqrt();
            assert!((len - r.offset_m).abs() < 1e-12);
        }
        for (d, w) in [(3.0, 0.0), (1.0, 2.0), (f64::NAN, 1.0)] {
            let e = rest_point(&mut nmpc(), &setup, 0.0, d, w).unwrap_err().to_string();
            assert!(e.contains("--window"), "{e}");
        }
        assert!(rest_point(&mut nmpc(), &setup, f64::INFINITY, 3.0, 1.0)
            .unwrap_err()
            .to_string()
            .contains("--goal-heading"));
    }
}
