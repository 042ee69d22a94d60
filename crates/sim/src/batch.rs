//! Many vehicles stepped in parallel.

use crate::controller::Ctbr;
use crate::quadrotor::step_ctbr_lanes;
use crate::{Quadrotor, SimError};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Vehicles stepped in parallel with rayon (on the current pool: `pool.install` picks it).
///
/// Each vehicle is stepped by itself and nothing is combined across vehicles, so the results are
/// bit-identical to stepping them one at a time and do not depend on the thread count.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Batch {
    /// The vehicles, each with its own parameters, state and controller.
    pub vehicles: Vec<Quadrotor>,
}

/// Vehicles per rayon task in [`Batch::step_motor_cmd`]: keeps scheduling overhead small against
/// ~0.3 µs per vehicle-step.
const MIN_CHUNK: usize = 8;

/// Vehicles stepped together by [`Batch::step_ctbr`] (the lane count of its SIMD kernel, one
/// rayon task per chunk): 4 f64 lanes are one AVX2 register. On AVX2 (callgrind), 4 lanes took
/// fewer instructions per vehicle-step than 8; docs/SIM.md has the figures.
pub const LANES: usize = 4;

/// Steps a chunk of at most [`LANES`] vehicles together (the same lane code [`Batch::step_ctbr`]
/// runs per chunk, so results are bit-identical to it and to one-at-a-time stepping). For callers
/// that keep their vehicles in their own parallel loop (the RL environment).
///
/// Panics if the slices differ in length or exceed `LANES` (a programming error, not bad input).
pub fn step_ctbr_chunk(
    quads: &mut [Quadrotor],
    cmds: &[Ctbr],
    n_substeps: usize,
    dt_s: f64,
    status: &mut [Result<(), SimError>],
) {
    assert!(
        quads.len() <= LANES && cmds.len() == quads.len() && status.len() == quads.len(),
        "step_ctbr_chunk: slice lengths"
    );
    step_ctbr_lanes::<LANES>(quads, cmds, n_substeps, dt_s, status);
}

fn check(field: &'static str, expected: usize, got: usize) -> Result<(), SimError> {
    if expected == got {
        Ok(())
    } else {
        Err(SimError::BatchSize { field, expected, got })
    }
}

impl Batch {
    /// A batch of the given vehicles.
    pub fn new(vehicles: Vec<Quadrotor>) -> Self {
        Self { vehicles }
    }

    /// `n` copies of `vehicle`.
    pub fn replicate(vehicle: Quadrotor, n: usize) -> Self {
        Self { vehicles: vec![vehicle; n] }
    }

    /// Number of vehicles.
    pub fn len(&self) -> usize {
        self.vehicles.len()
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.vehicles.is_empty()
    }

    /// Holds `cmds[i]` for `n_substeps` steps of `dt_s` [s] on vehicle i (controller + RK4 each
    /// step), in parallel. `status[i]` receives that vehicle's result; a vehicle stops at its
    /// first error and keeps its last finite state. No allocation. Errs only on slice lengths.
    pub fn step_ctbr(
        &mut self,
        cmds: &[Ctbr],
        n_substeps: usize,
        dt_s: f64,
        status: &mut [Result<(), SimError>],
    ) -> Result<(), SimError> {
        let n = self.vehicles.len();
        check("cmds", n, cmds.len())?;
        check("status", n, status.len())?;
        self.vehicles
            .par_chunks_mut(LANES)
            .zip(cmds.par_chunks(LANES))
            .zip(status.par_chunks_mut(LANES))
            .for_each(|((q, c), s)| step_ctbr_lanes::<LANES>(q, c, n_substeps, dt_s, s));
        Ok(())
    }

    /// As [`Batch::step_ctbr`] with motor speed commands [rad/s] instead.
    pub fn step_motor_cmd(
        &mut self,
        cmds: &[[f64; 4]],
        n_substeps: usize,
        dt_s: f64,
        status: &mut [Result<(), SimError>],
    ) -> Result<(), SimError> {
        let n = self.vehicles.len();
        check("cmds", n, cmds.len())?;
        check("status", n, status.len())?;
        self.vehicles.par_iter_mut().zip(cmds.par_iter()).zip(status.par_iter_mut()).with_min_len(MIN_CHUNK).for_each(
            |((q, c), s)| {
                *s = (0..n_substeps).try_for_each(|_| q.step_motor_cmd(*c, dt_s));
            },
        );
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{RateControllerConfig, State, VehicleParams};

    /// A vehicle that diverges inside a chunk (its rates overflow the gyroscopic terms) takes the
    /// checked fallback: it must stop with the same error and bits as when stepped alone, and its
    /// chunk neighbours must be unaffected (equal to their one-at-a-time results).
    #[test]
    fn diverging_vehicle_in_a_chunk_matches_one_at_a_time() {
        let p = VehicleParams::a300();
        let n = LANES + 3; // one full chunk and a partial one
        let mut vehicles = Vec::new();
        let mut cmds = Vec::new();
        for i in 0..n {
            let mut s = State::hover_at([i as f64, 0.0, 1.0], &p);
            if i == 2 || i == LANES + 1 {
                s.omega_body = [1e200, 0.0, 1e200];
            }
            vehicles.push(Quadrotor::new(p, RateControllerConfig::default(), s));
            cmds.push(Ctbr { thrust_mps2: 9.0 + 0.1 * i as f64, rates_body_rad_s: [0.3, -0.2, 0.1 * i as f64] });
        }
        let mut b = Batch::new(vehicles.clone());
        let mut status = vec![Ok(()); n];
        b.step_ctbr(&cmds, 7, 0.001, &mut status).unwrap();
        for i in 0..n {
            let mut q = vehicles[i];
            let mut r = Ok(());
            for _ in 0..7 {
                r = q.step_ctbr(&cmds[i], 0.001);
                if r.is_err() {
                    break;
                }
            }
            assert_eq!(status[i], r, "vehicle {i}");
            let bits = |q: &Quadrotor| format!("{:?}", q.state.pos_world.map(f64::to_bits)) + &format!("{q:?}");
            assert_eq!(bits(&b.vehicles[i]), bits(&q), "vehicle {i}");
        }
        assert!(status[2].is_err() && status[LANES + 1].is_err());
        assert_eq!(b.vehicles[2].state, vehicles[2].state, "failed vehicle keeps its state");
        assert!(status[0].is_ok() && b.vehicles[0].state != vehicles[0].state);
    }
}
