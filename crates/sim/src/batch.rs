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

/// Vehicles per rayon task: keeps scheduling overhead small against ~0.3 µs per vehicle-step.
const MIN_CHUNK: usize = 8;

/// Vehicles stepped together by [`Batch::step_ctbr`] (the lane count of its SIMD kernel): 8
/// f64 lanes are one AVX-512 or two AVX2 registers.
pub const LANES: usize = 4;

fn check(field: &'static str, expected: usize, got: usize) -> Result<(), SimError> {
    if expected == got { Ok(()) } else { Err(SimError::BatchSize { field, expected, got }) }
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
    pub fn step_ctbr(&mut self, cmds: &[Ctbr], n_substeps: usize, dt_s: f64, status: &mut [Result<(), SimError>]) -> Result<(), SimError> {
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
    pub fn step_motor_cmd(&mut self, cmds: &[[f64; 4]], n_substeps: usize, dt_s: f64, status: &mut [Result<(), SimError>]) -> Result<(), SimError> {
        let n = self.vehicles.len();
        check("cmds", n, cmds.len())?;
        check("status", n, status.len())?;
        self.vehicles
            .par_iter_mut()
            .zip(cmds.par_iter())
            .zip(status.par_iter_mut())
            .with_min_len(MIN_CHUNK)
            .for_each(|((q, c), s)| {
                *s = (0..n_substeps).try_for_each(|_| q.step_motor_cmd(*c, dt_s));
            });
        Ok(())
    }
}
