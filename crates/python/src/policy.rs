//! `aerodash.Policy`: a trained policy with the config it flies under (`setup::load_policy`, as
//! `aerodash act` and `fly` load it), run by the `nn` forward pass.

use crate::{error, from_error};
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;
use std::path::PathBuf;

/// A policy directory (`policy.safetensors` + `config.resolved.toml`) or policy file, loaded.
#[pyclass(module = "aerodash._native", frozen)]
pub struct Policy {
    loaded: setup::LoadedPolicy,
}

/// The rows of a `(rows, 27)` float32 array named `name`, checked finite.
fn observations(name: &str, obs: &PyReadonlyArray2<'_, f32>) -> PyResult<(Vec<f32>, usize)> {
    let shape = obs.shape();
    if shape.len() != 2 || shape[1] != task::OBS_DIM {
        return Err(error(format!("{name}: expected shape (rows, {}), got {shape:?}", task::OBS_DIM)));
    }
    let values: Vec<f32> = obs.as_array().iter().copied().collect();
    if let Some(i) = values.iter().position(|x| !x.is_finite()) {
        let d = task::OBS_DIM;
        return Err(error(format!("{name}[{}, {}]: must be finite, got {}", i / d, i % d, values[i])));
    }
    Ok((values, shape[0]))
}

fn rows_array<'py>(py: Python<'py>, values: Vec<f32>, rows: usize) -> PyResult<Bound<'py, PyArray2<f32>>> {
    PyArray1::from_vec(py, values).reshape([rows, task::ACT_DIM])
}

#[pymethods]
impl Policy {
    /// Loads `path` with the config it was trained with (or `config`, a TOML file), `overrides`
    /// (`key.path=value`) on top, checked against the policy file's own description, as
    /// `aerodash act --policy PATH [--config FILE] [--set ...]`.
    #[staticmethod]
    #[pyo3(signature = (path, config=None, overrides=Vec::new()))]
    fn load(path: PathBuf, config: Option<PathBuf>, overrides: Vec<String>) -> PyResult<Self> {
        let loaded = setup::load_policy(&path, config.as_deref(), &overrides)
            .map_err(|e| error(format!("policy {}: {}", path.display(), crate::message(&e))))?;
        Ok(Self { loaded })
    }

    /// The config the policy flies under, as TOML text (a file for the environments' `config`).
    #[getter]
    fn config_toml(&self) -> PyResult<String> {
        self.loaded.config.to_toml().map_err(|e| from_error(&e))
    }

    /// Commands for world-frame observations `obs_world` `(rows, 27)` float32 (the layout of
    /// `aerodash act`'s CSV) at goal headings `goal_yaw_rad` `(rows,)` [rad]: `(rows, 4)` float32,
    /// collective mass-normalised thrust [m/s²] and body rates x, y, z [rad/s]; the same values as
    /// `aerodash act`.
    fn act<'py>(
        &self,
        py: Python<'py>,
        obs_world: PyReadonlyArray2<'py, f32>,
        goal_yaw_rad: PyReadonlyArray1<'py, f32>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let (obs, rows) = observations("obs_world", &obs_world)?;
        let yaw: Vec<f32> = goal_yaw_rad.as_array().iter().copied().collect();
        if yaw.len() != rows {
            return Err(error(format!(
                "goal_yaw_rad: expected {rows} values (one per row of obs_world), got {}",
                yaw.len()
            )));
        }
        if let Some(i) = yaw.iter().position(|x| !x.is_finite()) {
            return Err(error(format!("goal_yaw_rad[{i}]: must be finite, got {}", yaw[i])));
        }
        let b = &self.loaded.bundle;
        let out = py.detach(|| deploy::reference_actions(&b.policy, &b.spec.action_map, &obs, &yaw, rows));
        rows_array(py, out, rows)
    }

    /// The network's deterministic actions for goal-frame observations `obs` `(rows, 27)` float32,
    /// as the environments return them: `(rows, 4)` float32 in the environments' action units
    /// (they clamp to [−1, 1]).
    fn action<'py>(&self, py: Python<'py>, obs: PyReadonlyArray2<'py, f32>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let (obs, rows) = observations("obs", &obs)?;
        let policy = &self.loaded.bundle.policy;
        let out = py.detach(|| {
            let mut out = vec![0.0f32; rows * task::ACT_DIM];
            policy.act_deterministic_batch(&obs, rows, &mut out);
            out
        });
        rows_array(py, out, rows)
    }

    /// The passing frame of one control step (`eval::PassingFrame`, under the config's
    /// `eval.passing_*` and `[pmm]`; without the filter and the hold of [`PassingTracker`], which
    /// `fly` and `eval` use): for a vehicle at `pos_world` with `vel_world`
    /// [m, m/s; world], coming from `prev_world` (the start or the previous waypoint) and flying to
    /// `remaining[0]` with `remaining[1..]` after it, the goal to put in the observation and the
    /// frame's velocity `v_p` to subtract from the observed velocity, `(goal_world, v_p_world)`;
    /// `None` where the waypoint is flown as a fixed goal.
    #[pyo3(signature = (pos_world, vel_world, prev_world, remaining))]
    fn passing_goal(
        &self,
        pos_world: [f64; 3],
        vel_world: [f64; 3],
        prev_world: [f64; 3],
        remaining: Vec<[f64; 3]>,
    ) -> PyResult<Option<([f64; 3], [f64; 3])>> {
        check_points(&pos_world, &vel_world, &prev_world, &remaining)?;
        let cfg = &self.loaded.config;
        Ok(eval::passing_frame(&cfg.eval, &cfg.pmm)
            .and_then(|f| f.moving_goal(pos_world, vel_world, prev_world, &remaining)))
    }

    /// The passing frame as `fly` and `eval` fly it from step to step (filtered and held,
    /// `task::PassingTracker`), under this policy's config; one per flight.
    fn passing_tracker(&self) -> PassingTracker {
        let cfg = &self.loaded.config;
        PassingTracker { frame: eval::passing_frame(&cfg.eval, &cfg.pmm), tracker: task::PassingTracker::default() }
    }

    fn __repr__(&self) -> String {
        format!("Policy({})", self.loaded.file.display())
    }
}

/// The passing frame of one flight ([`Policy::passing_tracker`]).
#[pyclass(module = "aerodash._native")]
pub struct PassingTracker {
    frame: Option<task::PassingFrame>,
    tracker: task::PassingTracker,
}

#[pymethods]
impl PassingTracker {
    /// Forgets the flight so far (a new flight).
    fn reset(&mut self) {
        self.tracker.reset();
    }

    /// At `t_s` [s] on the leg to waypoint number `index` (the current one, `remaining[0]`):
    /// `(goal_world, v_p_world)` or `None`, as [`Policy::passing_goal`] with the filter and the
    /// hold of `eval.passing_filter_s` and `eval.passing_hold_s`.
    #[pyo3(signature = (t_s, index, pos_world, vel_world, prev_world, remaining))]
    #[allow(clippy::too_many_arguments)]
    fn moving_goal(
        &mut self,
        t_s: f64,
        index: usize,
        pos_world: [f64; 3],
        vel_world: [f64; 3],
        prev_world: [f64; 3],
        remaining: Vec<[f64; 3]>,
    ) -> PyResult<Option<([f64; 3], [f64; 3])>> {
        if !t_s.is_finite() {
            return Err(error(format!("t_s: must be finite, got {t_s}")));
        }
        check_points(&pos_world, &vel_world, &prev_world, &remaining)?;
        Ok(match &self.frame {
            Some(f) => self.tracker.moving_goal(f, t_s, index, pos_world, vel_world, prev_world, &remaining),
            None => None,
        })
    }
}

/// Checks the passing frame's inputs finite, naming the first that is not.
fn check_points(
    pos_world: &[f64; 3],
    vel_world: &[f64; 3],
    prev_world: &[f64; 3],
    remaining: &[[f64; 3]],
) -> PyResult<()> {
    for (name, v) in [("pos_world", pos_world), ("vel_world", vel_world), ("prev_world", prev_world)] {
        if let Some(k) = v.iter().position(|x| !x.is_finite()) {
            return Err(error(format!("{name}[{k}]: must be finite, got {}", v[k])));
        }
    }
    for (i, p) in remaining.iter().enumerate() {
        if let Some(k) = p.iter().position(|x| !x.is_finite()) {
            return Err(error(format!("remaining[{i}][{k}]: must be finite, got {}", p[k])));
        }
    }
    Ok(())
}
