//! `aerodash.plan`: minimum-time point-mass trajectories through waypoints (`pmm::plan`, the
//! planner of `aerodash plan`).

use crate::{error, from_error};
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;

/// A planned trajectory: positions [m], velocities [m/s] and accelerations [m/s²] in the world
/// frame (z up) over time [s].
#[pyclass(module = "aerodash._native", frozen)]
pub struct Trajectory {
    inner: pmm::Trajectory,
}

#[pymethods]
impl Trajectory {
    /// Duration from the first waypoint to the last [s].
    #[getter]
    fn total_time(&self) -> f64 {
        self.inner.total_time_s()
    }

    /// Duration of each segment between consecutive waypoints [s].
    #[getter]
    fn segment_times(&self) -> Vec<f64> {
        self.inner.segment_times_s().to_vec()
    }

    /// Samples at times `t` [s] (1-D array): `(pos_world [m], vel_world [m/s], acc_world
    /// [m/s²])`, each `(len(t), 3)`. Before 0 the start state; from `total_time` on the end state.
    #[allow(clippy::type_complexity)]
    fn sample<'py>(
        &self,
        py: Python<'py>,
        t: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<(Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>)> {
        let t = t.as_array();
        if let Some(i) = t.iter().position(|x| !x.is_finite()) {
            return Err(error(format!("t[{i}]: must be finite, got {}", t[i])));
        }
        let n = t.len();
        let (mut p, mut v, mut a) = (vec![0.0; 3 * n], vec![0.0; 3 * n], vec![0.0; 3 * n]);
        for (i, &ti) in t.iter().enumerate() {
            let s = self.inner.sample(ti);
            p[3 * i..3 * i + 3].copy_from_slice(&s.p);
            v[3 * i..3 * i + 3].copy_from_slice(&s.v);
            a[3 * i..3 * i + 3].copy_from_slice(&s.a);
        }
        let shaped = |x: Vec<f64>| PyArray1::from_vec(py, x).reshape([n, 3]);
        Ok((shaped(p)?, shaped(v)?, shaped(a)?))
    }

    fn __repr__(&self) -> String {
        format!(
            "Trajectory(total_time={:.6} s, segments={})",
            self.inner.total_time_s(),
            self.inner.segment_times_s().len()
        )
    }
}

/// Plans the minimum-time point-mass trajectory through `waypoints` `(n, 3)` [m, world], from
/// `start_velocity` [m/s, world] (default at rest) to rest at the last one. Limits default to the
/// `[pmm]` section's defaults, as `aerodash plan` without `--config`.
#[pyfunction]
#[pyo3(signature = (waypoints, start_velocity=None, max_acc_norm=None, max_vel=None, g=None))]
pub fn plan(
    waypoints: PyReadonlyArray2<'_, f64>,
    start_velocity: Option<PyReadonlyArray1<'_, f64>>,
    max_acc_norm: Option<f64>,
    max_vel: Option<f64>,
    g: Option<f64>,
) -> PyResult<Trajectory> {
    let shape = waypoints.shape();
    if shape.len() != 2 || shape[1] != 3 || shape[0] < 2 {
        return Err(error(format!("waypoints: expected shape (n, 3) with n ≥ 2, got {shape:?}")));
    }
    let w = waypoints.as_array();
    let mut pts = Vec::with_capacity(shape[0]);
    for (i, row) in w.outer_iter().enumerate() {
        if let Some(k) = row.iter().position(|x| !x.is_finite()) {
            return Err(error(format!("waypoints[{i}, {k}]: must be finite, got {}", row[k])));
        }
        pts.push([row[0], row[1], row[2]]);
    }
    let v0 = match start_velocity {
        None => [0.0; 3],
        Some(v) => {
            let v = v.as_array();
            if v.len() != 3 {
                return Err(error(format!("start_velocity: expected 3 values [m/s], got {}", v.len())));
            }
            if let Some(k) = v.iter().position(|x| !x.is_finite()) {
                return Err(error(format!("start_velocity[{k}]: must be finite, got {}", v[k])));
            }
            [v[0], v[1], v[2]]
        }
    };
    let cfg = pmm::PmmConfig::default();
    let lim = pmm::Limits {
        max_acc_norm_mps2: max_acc_norm.unwrap_or(cfg.max_acc_norm_mps2),
        max_vel_mps: max_vel.unwrap_or(cfg.max_vel_mps),
        g_mps2: g.unwrap_or(cfg.g_mps2),
    };
    lim.validate().map_err(|e| from_error(&e))?;
    let inner = pmm::plan(&pts, v0, [0.0; 3], &lim, &cfg)
        .map_err(|e| error(format!("planning failed: {}", crate::message(&e))))?;
    Ok(Trajectory { inner })
}
