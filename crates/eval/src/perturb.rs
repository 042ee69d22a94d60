//! Robustness: flying a vehicle that differs from the one the controllers were built for.
//!
//! The paper's real flights lost altitude, which its authors put down to mismatches in the low-level
//! (PID) gains and to communication delays. These are the mismatches [`Perturbation`] applies, each
//! on its own, to an otherwise nominal flight:
//!
//! - **Motor time constant** (`k_mot` × scale): the true vehicle's motors are slower or faster. The
//!   rate controller's lead compensation still uses the nominal `k_mot` (its model), so the
//!   effective motor lag is no longer the `motor_lag_target_s` it was tuned for.
//! - **Command delay** (FIFO, [`CommandDelay`]): every CTBR command reaches the rate controller `k`
//!   control periods after the controller computed it. The simulator has no such delay; the wrapper
//!   adds it around any [`Controller`]. A delay must be a whole number of the controller's control
//!   periods because a command is held over a whole period by [`crate::fly`]; before the first
//!   command has come through, the vehicle receives the hover command it was flying before the
//!   start (thrust g, zero rates).
//! - **Rate-controller gains** (kp, ki, kd × scale): `[sim.rate_controller]` of the flight's
//!   simulator config; the learned policy and the NMPC were built for the nominal gains.
//! - **Mass** (× scale): the true mass; the rate controller keeps the nominal mass in its model
//!   (the mass-normalised thrust command is turned into force with it, like a fixed thrust curve on
//!   a real flight controller), and the NMPC's model keeps the nominal mass too. Inertia is not
//!   changed (mass alone).
//!
//! The controllers' own models (the NMPC's [`crate::mpc_model_for`], the policy's action map) are
//! built by the caller from the *nominal* vehicle: only the simulated plant changes.

use crate::controller::Controller;
use crate::flight::{fly, pmm_time, FlightResult, FlightSetup};
use crate::tasks::FlightTask;
use crate::{failed, task_seed, EvalError, EvalSetup};
use rand::SeedableRng;
use rayon::prelude::*;
use serde::Serialize;
use sim::{Ctbr, State, VehicleParams};
use std::collections::VecDeque;

/// Delays the commands of `inner` by exactly `periods` control periods (a FIFO).
///
/// At the `i`-th call of [`Controller::control`] (counted from 0 after a reset) the inner
/// controller is called as usual (it sees the true state, and its own memory — e.g. the policy's
/// previous action — holds what it *sent*), and the command it returned at call `i − periods` is
/// passed on; for `i < periods` the `initial` command is. `periods = 0` is the identity.
pub struct CommandDelay {
    inner: Box<dyn Controller>,
    periods: usize,
    initial: Ctbr,
    fifo: VecDeque<Ctbr>,
}

impl CommandDelay {
    /// A delay of `periods` control periods; `initial` is sent until the first delayed command
    /// arrives (the hover command for a flight that starts in hover).
    pub fn new(inner: Box<dyn Controller>, periods: usize, initial: Ctbr) -> Self {
        Self { inner, periods, initial, fifo: VecDeque::with_capacity(periods + 1) }
    }

    /// A delay of `delay_s` seconds for a controller called every `control_period_s` seconds.
    /// The delay must be ≥ 0 and a whole number of control periods (within 1e-9 s).
    pub fn from_time(
        inner: Box<dyn Controller>,
        delay_s: f64,
        control_period_s: f64,
        initial: Ctbr,
    ) -> Result<Self, EvalError> {
        Ok(Self::new(inner, delay_periods(delay_s, control_period_s)?, initial))
    }

    /// The delay in control periods.
    pub fn periods(&self) -> usize {
        self.periods
    }
}

/// `delay_s` as a whole number of control periods, or an error naming the delay.
pub fn delay_periods(delay_s: f64, control_period_s: f64) -> Result<usize, EvalError> {
    if !(control_period_s.is_finite() && control_period_s > 0.0) {
        return Err(EvalError::Invalid {
            field: "control period",
            reason: format!("must be finite and > 0 s, got {control_period_s}"),
        });
    }
    if !(delay_s.is_finite() && delay_s >= 0.0) {
        return Err(EvalError::Invalid {
            field: "command delay",
            reason: format!("must be finite and ≥ 0 s, got {delay_s}"),
        });
    }
    let k = (delay_s / control_period_s).round();
    if (k * control_period_s - delay_s).abs() > 1e-9 {
        return Err(EvalError::Invalid {
            field: "command delay",
            reason: format!("{delay_s} s is not a whole number of control periods of {control_period_s} s"),
        });
    }
    Ok(k as usize)
}

impl Controller for CommandDelay {
    fn name(&self) -> &str {
        self.inner.name()
    }

    fn reset(&mut self, task: &FlightTask, state: &State) -> Result<(), EvalError> {
        self.fifo.clear();
        self.inner.reset(task, state)
    }

    fn control(&mut self, t_s: f64, state: &State) -> Ctbr {
        let cmd = self.inner.control(t_s, state);
        if self.periods == 0 {
            return cmd;
        }
        self.fifo.push_back(cmd);
        if self.fifo.len() > self.periods {
            self.fifo.pop_front().unwrap_or(self.initial)
        } else {
            self.initial
        }
    }

    fn reference(&self, t_s: f64) -> Option<pmm::Sample> {
        self.inner.reference(t_s)
    }

    fn solve_stats(&self) -> Option<mpc::SolveStats> {
        self.inner.solve_stats()
    }
}

/// One way the simulated vehicle differs from the nominal one (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Perturbation {
    /// The nominal vehicle.
    Nominal,
    /// The true motor time constant is the nominal one × `scale` [-].
    MotorTimeConstant {
        /// Factor on the nominal motor time constant [-].
        scale: f64,
    },
    /// Every command arrives `delay_s` [s] late.
    CommandDelay {
        /// Delay of every command [s].
        delay_s: f64,
    },
    /// The rate controller's kp, ki and kd are the configured ones × `scale` [-].
    RateGains {
        /// Factor on the configured rate-controller gains [-].
        scale: f64,
    },
    /// The true mass is the nominal one × `scale` [-].
    Mass {
        /// Factor on the nominal mass [-].
        scale: f64,
    },
}

impl Perturbation {
    /// The standard set: motor time constant ±50 %, delays of 10, 20, 30 ms, rate-controller
    /// gains ±30 %, mass ±30 %.
    pub fn standard_set() -> Vec<Perturbation> {
        use Perturbation::*;
        vec![
            MotorTimeConstant { scale: 0.5 },
            MotorTimeConstant { scale: 1.5 },
            CommandDelay { delay_s: 0.010 },
            CommandDelay { delay_s: 0.020 },
            CommandDelay { delay_s: 0.030 },
            RateGains { scale: 0.7 },
            RateGains { scale: 1.3 },
            Mass { scale: 0.7 },
            Mass { scale: 1.3 },
        ]
    }

    /// A short label for tables, e.g. `motor τ ×1.5`, `delay 20 ms`.
    pub fn label(&self) -> String {
        match *self {
            Perturbation::Nominal => "nominal".into(),
            Perturbation::MotorTimeConstant { scale } => format!("motor time constant {}", pct(scale)),
            Perturbation::CommandDelay { delay_s } => format!("command delay {:.0} ms", delay_s * 1e3),
            Perturbation::RateGains { scale } => format!("rate-controller gains {}", pct(scale)),
            Perturbation::Mass { scale } => format!("mass {}", pct(scale)),
        }
    }

    /// Checks the numbers: scales finite and > 0, delay finite and ≥ 0.
    pub fn validate(&self) -> Result<(), EvalError> {
        let (field, v, ok) = match *self {
            Perturbation::Nominal => return Ok(()),
            Perturbation::MotorTimeConstant { scale } => ("motor time constant scale", scale, scale > 0.0),
            Perturbation::CommandDelay { delay_s } => ("command delay", delay_s, delay_s >= 0.0),
            Perturbation::RateGains { scale } => ("rate-controller gain scale", scale, scale > 0.0),
            Perturbation::Mass { scale } => ("mass scale", scale, scale > 0.0),
        };
        if v.is_finite() && ok {
            Ok(())
        } else {
            Err(EvalError::Invalid { field, reason: format!("out of range: {v}") })
        }
    }

    /// The true vehicle of a flight whose unperturbed vehicle is `v`.
    pub fn vehicle(&self, v: &VehicleParams) -> VehicleParams {
        let mut p = *v;
        match *self {
            Perturbation::MotorTimeConstant { scale } => p.motor_time_constant_s *= scale,
            Perturbation::Mass { scale } => p.mass_kg *= scale,
            _ => {}
        }
        p
    }

    /// The simulator config of the flight (the rate-controller gains scaled for [`Self::RateGains`]).
    pub fn sim_config(&self, cfg: &sim::SimConfig) -> sim::SimConfig {
        let mut c = cfg.clone();
        if let Perturbation::RateGains { scale } = *self {
            let rc = &mut c.rate_controller;
            for i in 0..3 {
                rc.kp_per_s[i] *= scale;
                rc.ki_per_s2[i] *= scale;
                rc.kd[i] *= scale;
            }
        }
        c
    }

    /// The delay in control periods of `control_period_s` (0 unless [`Self::CommandDelay`]).
    pub fn delay_periods(&self, control_period_s: f64) -> Result<usize, EvalError> {
        match *self {
            Perturbation::CommandDelay { delay_s } => delay_periods(delay_s, control_period_s),
            _ => Ok(0),
        }
    }
}

fn pct(scale: f64) -> String {
    let p = (scale - 1.0) * 100.0;
    if p >= 0.0 {
        format!("+{p:.0} %")
    } else {
        format!("−{:.0} %", -p)
    }
}

/// [`crate::evaluate`] with the flights' vehicle perturbed by `perturbation`: every task flown in
/// parallel with a fresh controller from `make` (wrapped in a [`CommandDelay`] for a delay, which
/// sends `hold` — the hover command — until its first command arrives), results in task order.
///
/// With `setup.randomize_dynamics` each task's vehicle is first drawn exactly as `evaluate` draws
/// it (same per-task seeds), then perturbed; `Perturbation::Nominal` gives `evaluate`'s results
/// bit for bit. `setup.substeps` sets the control period the delay is counted in.
pub fn evaluate_perturbed(
    tasks: &[FlightTask],
    make: &(dyn Fn() -> Result<Box<dyn Controller>, EvalError> + Sync),
    setup: &EvalSetup,
    perturbation: &Perturbation,
    hold: Ctbr,
) -> Result<Vec<FlightResult>, EvalError> {
    setup.eval_cfg.validate()?;
    perturbation.validate()?;
    let nominal = setup.sim_cfg.resolve_vehicle()?;
    let sim_cfg = perturbation.sim_config(setup.sim_cfg);
    sim_cfg.validate()?;
    let periods = perturbation.delay_periods(setup.sim_cfg.dt_s * setup.substeps as f64)?;
    tasks
        .par_iter()
        .enumerate()
        .map(|(i, task)| {
            let base = if setup.randomize_dynamics {
                let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(task_seed(setup.seed, i));
                setup.sim_cfg.randomization.sample(&nominal, &mut rng)
            } else {
                nominal
            };
            let pmm_time_s = match pmm_time(task, &setup.limits, setup.pmm_cfg) {
                Ok(t) => t,
                Err(e) => return Ok(failed(task, format!("PMM reference: {e}"))),
            };
            let mut c: Box<dyn Controller> = Box::new(CommandDelay::new(make()?, periods, hold));
            let fs = FlightSetup {
                vehicle: perturbation.vehicle(&base),
                sim_cfg: &sim_cfg,
                eval_cfg: setup.eval_cfg,
                substeps: setup.substeps,
                pmm_time_s,
            };
            Ok(fly(task, c.as_mut(), &fs, false).0)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{evaluate, random_tasks, EvalConfig};

    /// Returns a command that numbers its calls (thrust = call index, rates = t).
    struct Counter {
        calls: usize,
        resets: usize,
    }

    impl Controller for Counter {
        fn name(&self) -> &str {
            "counter"
        }
        fn reset(&mut self, _task: &FlightTask, _state: &State) -> Result<(), EvalError> {
            self.calls = 0;
            self.resets += 1;
            Ok(())
        }
        fn control(&mut self, t_s: f64, _state: &State) -> Ctbr {
            let c = Ctbr { thrust_mps2: self.calls as f64, rates_body_rad_s: [t_s, -t_s, 0.5 * t_s] };
            self.calls += 1;
            c
        }
        fn reference(&self, _t_s: f64) -> Option<pmm::Sample> {
            None
        }
    }

    fn task() -> FlightTask {
        crate::from_waypoints("t", &[[0.0; 3], [1.0, 0.0, 0.0]]).unwrap()
    }

    fn run(delay: &mut CommandDelay, n: usize) -> Vec<Ctbr> {
        let s = State::hover_at([0.0; 3], &VehicleParams::a300());
        delay.reset(&task(), &s).unwrap();
        (0..n).map(|i| delay.control(0.01 * i as f64, &s)).collect()
    }

    const HOLD: Ctbr = Ctbr { thrust_mps2: 9.8066, rates_body_rad_s: [0.0; 3] };

    #[test]
    fn delays_by_exactly_k_periods() {
        for k in [1usize, 2, 3, 7] {
            let mut d = CommandDelay::new(Box::new(Counter { calls: 0, resets: 0 }), k, HOLD);
            assert_eq!(d.periods(), k);
            let out = run(&mut d, 20);
            let mut plain = Counter { calls: 0, resets: 0 };
            let s = State::hover_at([0.0; 3], &VehicleParams::a300());
            let direct: Vec<Ctbr> = (0..20).map(|i| plain.control(0.01 * i as f64, &s)).collect();
            for i in 0..20 {
                let want = if i < k { HOLD } else { direct[i - k] };
                assert_eq!(out[i], want, "k = {k}, call {i}");
            }
            // A reset empties the FIFO: the hold command comes first again.
            let again = run(&mut d, k + 1);
            assert_eq!(again[0], HOLD);
            assert_eq!(again[k], direct[0]);
        }
    }

    #[test]
    fn zero_delay_is_the_identity() {
        let mut d = CommandDelay::new(Box::new(Counter { calls: 0, resets: 0 }), 0, HOLD);
        let out = run(&mut d, 10);
        let mut plain = Counter { calls: 0, resets: 0 };
        let s = State::hover_at([0.0; 3], &VehicleParams::a300());
        for (i, o) in out.iter().enumerate() {
            assert_eq!(*o, plain.control(0.01 * i as f64, &s));
        }
        assert_eq!(d.name(), "counter");
    }

    #[test]
    fn delay_from_time_needs_whole_periods() {
        let mk = || Box::new(Counter { calls: 0, resets: 0 }) as Box<dyn Controller>;
        assert_eq!(CommandDelay::from_time(mk(), 0.03, 0.01, HOLD).unwrap().periods(), 3);
        assert_eq!(CommandDelay::from_time(mk(), 0.0, 0.01, HOLD).unwrap().periods(), 0);
        for (d, p) in [(0.015, 0.01), (-0.01, 0.01), (f64::NAN, 0.01), (0.01, 0.0)] {
            let e = CommandDelay::from_time(mk(), d, p, HOLD).err().expect("refused").to_string();
            assert!(e.contains("command delay") || e.contains("control period"), "{e}");
        }
    }

    #[test]
    fn perturbations_change_only_their_parameter() {
        let v = VehicleParams::a300();
        let cfg = sim::SimConfig::default();
        let m = Perturbation::Mass { scale: 1.3 };
        assert!((m.vehicle(&v).mass_kg - 1.3 * v.mass_kg).abs() < 1e-12);
        assert_eq!(m.vehicle(&v).motor_time_constant_s, v.motor_time_constant_s);
        assert_eq!(m.sim_config(&cfg), cfg);
        let t = Perturbation::MotorTimeConstant { scale: 0.5 };
        assert!((t.vehicle(&v).motor_time_constant_s - 0.5 * v.motor_time_constant_s).abs() < 1e-15);
        assert_eq!(t.vehicle(&v).mass_kg, v.mass_kg);
        let g = Perturbation::RateGains { scale: 0.7 };
        assert_eq!(g.vehicle(&v), v);
        let gc = g.sim_config(&cfg);
        assert!((gc.rate_controller.kp_per_s[0] - 0.7 * cfg.rate_controller.kp_per_s[0]).abs() < 1e-12);
        assert_eq!(gc.dt_s, cfg.dt_s);
        assert_eq!(Perturbation::CommandDelay { delay_s: 0.02 }.delay_periods(0.01).unwrap(), 2);
        assert_eq!(Perturbation::Mass { scale: 0.7 }.label(), "mass −30 %");
        assert!(Perturbation::Mass { scale: -1.0 }.validate().unwrap_err().to_string().contains("mass scale"));
        assert_eq!(Perturbation::standard_set().len(), 9);
    }

    /// `Nominal` reproduces `evaluate`, and a perturbation changes the flights (a hold-only
    /// controller: thrust g from hover, so the heavier vehicle sinks and the flight fails).
    #[test]
    fn nominal_matches_evaluate_and_mass_changes_the_flight() {
        struct Hold;
        impl Controller for Hold {
            fn name(&self) -> &str {
                "hold"
            }
            fn reset(&mut self, _: &FlightTask, _: &State) -> Result<(), EvalError> {
                Ok(())
            }
            fn control(&mut self, _: f64, _: &State) -> Ctbr {
                HOLD
            }
            fn reference(&self, _: f64) -> Option<pmm::Sample> {
                None
            }
        }
        let sim_cfg = sim::SimConfig::default();
        let eval_cfg = EvalConfig::default();
        let pmm_cfg = pmm::PmmConfig::default();
        let setup = EvalSetup {
            sim_cfg: &sim_cfg,
            eval_cfg: &eval_cfg,
            limits: pmm::Limits::from_config(&pmm_cfg),
            pmm_cfg: &pmm_cfg,
            substeps: 10,
            randomize_dynamics: true,
            seed: 3,
        };
        // Start at the goal: hovering there is a success for the nominal vehicle.
        let mut tasks = random_tasks(2, 0.0, 1);
        tasks[1].start.position = [0.1, 0.0, 0.0];
        let make = || Ok(Box::new(Hold) as Box<dyn Controller>);
        let a = evaluate(&tasks, &make, &setup).unwrap();
        let b = evaluate_perturbed(&tasks, &make, &setup, &Perturbation::Nominal, HOLD).unwrap();
        assert_eq!(a, b);
        let setup = EvalSetup { randomize_dynamics: false, ..setup };
        let mut facing = tasks.clone();
        for t in &mut facing {
            t.start.heading = t.goal.heading;
        }
        let n = evaluate_perturbed(&facing, &make, &setup, &Perturbation::Nominal, HOLD).unwrap();
        assert!(n.iter().all(|r| r.success), "{n:?}");
        // Zero rates hold the start heading (random in ±π), so that is the final heading error, and
        // a flight that ends facing away from the goal heading is no success.
        let n = evaluate_perturbed(&tasks, &make, &setup, &Perturbation::Nominal, HOLD).unwrap();
        for (t, r) in tasks.iter().zip(&n) {
            let want = task::reward::wrap_pi(t.start.heading - t.goal.heading).abs();
            assert!(want > 0.1 && (r.final_heading_error_rad - want).abs() < 1e-3, "{t:?} {r:?}");
            assert!(!r.success);
        }
        let h = evaluate_perturbed(&facing, &make, &setup, &Perturbation::Mass { scale: 1.3 }, HOLD).unwrap();
        assert!(h.iter().all(|r| !r.success && r.final_position_error_m > 1.0), "{h:?}");
    }
}
