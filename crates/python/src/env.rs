//! The batched quadrotor environment for Python: `task::QuadEnv` (through `setup::build_env`, as
//! `aerodash train` builds it) stepped in Rust with the GIL released, its outputs copied into
//! numpy arrays allocated once. The Python classes `aerodash.envs.StateToStateVectorEnv` and
//! `StateToStateEnv` wrap it.

use crate::{error, from_error, load_config};
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use ppo::{StepBuffers, VecEnv};
use pyo3::prelude::*;
use std::path::PathBuf;
use std::sync::Mutex;

/// `num_envs` quadrotor environments stepped together, auto-resetting in the same step.
///
/// The arrays it returns are its own and are overwritten by the next `reset` or `step`.
#[pyclass(module = "aerodash._native")]
pub struct VecEnvCore {
    cfg: setup::Config,
    num_envs: usize,
    /// The environment and its step buffers (a mutex: the pyclass must be `Sync`, the env is `Send`).
    inner: Mutex<Inner>,
    obs: Py<PyArray2<f32>>,
    reward: Py<PyArray1<f32>>,
    terminated: Py<PyArray1<bool>>,
    truncated: Py<PyArray1<bool>>,
    final_obs: Py<PyArray2<f32>>,
    ended: Py<PyArray1<bool>>,
}

struct Inner {
    env: Box<dyn VecEnv>,
    bufs: StepBuffers,
    actions: Vec<f32>,
}

/// The quadrotor training environment of `cfg` with `num_envs` copies.
fn build(cfg: &setup::Config, num_envs: usize) -> PyResult<Box<dyn VecEnv>> {
    let mut cfg = cfg.clone();
    cfg.train.env = "quadrotor".into();
    cfg.ppo.num_envs = num_envs;
    setup::build_env(&cfg).map_err(|e| from_error(&e))
}

/// Copies `src` into the numpy array `dst` (same length).
fn fill<T: numpy::Element + Copy, D: numpy::ndarray::Dimension>(
    py: Python<'_>,
    dst: &Py<numpy::PyArray<T, D>>,
    src: &[T],
) -> PyResult<()> {
    let mut rw = dst.bind(py).try_readwrite().map_err(|e| error(format!("output array in use: {e}")))?;
    rw.as_slice_mut().map_err(|e| error(format!("output array: {e}")))?.copy_from_slice(src);
    Ok(())
}

impl VecEnvCore {
    /// The environment, for one call. Never waits: a call from a second Python thread while one is
    /// stepping (with the GIL released) is refused rather than left to deadlock on the GIL.
    fn lock(&self) -> PyResult<std::sync::MutexGuard<'_, Inner>> {
        self.inner.try_lock().map_err(|e| match e {
            std::sync::TryLockError::WouldBlock => error("the environment is in use by another thread"),
            std::sync::TryLockError::Poisoned(_) => error("the environment failed in an earlier call"),
        })
    }
}

#[pymethods]
impl VecEnvCore {
    /// Builds `num_envs` environments from `config` (a TOML file; default `configs/default.toml`)
    /// with `overrides` (`key.path=value`, as `--set`).
    #[new]
    #[pyo3(signature = (num_envs, config=None, overrides=Vec::new()))]
    fn new(py: Python<'_>, num_envs: usize, config: Option<PathBuf>, overrides: Vec<String>) -> PyResult<Self> {
        if num_envs == 0 {
            return Err(error("num_envs: must be ≥ 1"));
        }
        let cfg = load_config(config.as_ref(), &overrides)?;
        let env = build(&cfg, num_envs)?;
        let (od, ad) = (env.obs_dim(), env.act_dim());
        Ok(Self {
            cfg,
            num_envs,
            inner: Mutex::new(Inner { env, bufs: StepBuffers::new(num_envs, od), actions: vec![0.0; num_envs * ad] }),
            obs: PyArray2::zeros(py, [num_envs, od], false).unbind(),
            reward: PyArray1::zeros(py, num_envs, false).unbind(),
            terminated: PyArray1::from_vec(py, vec![false; num_envs]).unbind(),
            truncated: PyArray1::from_vec(py, vec![false; num_envs]).unbind(),
            final_obs: PyArray2::zeros(py, [num_envs, od], false).unbind(),
            ended: PyArray1::from_vec(py, vec![false; num_envs]).unbind(),
        })
    }

    /// Number of environments.
    #[getter]
    fn num_envs(&self) -> usize {
        self.num_envs
    }

    /// The resolved configuration as TOML text.
    #[getter]
    fn config_toml(&self) -> PyResult<String> {
        self.cfg.to_toml().map_err(|e| from_error(&e))
    }

    /// Resets every environment and returns the observations `(num_envs, 27)`. With `seed`, the
    /// environments are built anew with `task.seed = seed` (fresh random streams and curriculum),
    /// so the same seed gives the same observations bit for bit; without it the streams go on.
    #[pyo3(signature = (seed=None))]
    fn reset(&self, py: Python<'_>, seed: Option<u64>) -> PyResult<Py<PyArray2<f32>>> {
        let mut guard = self.lock()?;
        let inner = &mut *guard;
        if let Some(seed) = seed {
            let mut cfg = self.cfg.clone();
            cfg.task.seed = seed;
            inner.env = build(&cfg, self.num_envs)?;
        }
        let (env, bufs) = (&mut inner.env, &mut inner.bufs);
        py.detach(|| env.reset_all(&mut bufs.obs));
        fill(py, &self.obs, &inner.bufs.obs)?;
        Ok(self.obs.clone_ref(py))
    }

    /// Steps every environment with `actions` `(num_envs, 4)` float32 in [−1, 1] (values outside
    /// are clamped; non-finite values are refused). Environments whose episode ended are reset in
    /// the same step. Returns `(obs, reward, terminated, truncated, final_obs, ended)`: `final_obs`
    /// holds the last observation of the episodes that ended (rows where `ended`).
    #[allow(clippy::type_complexity)]
    fn step(
        &self,
        py: Python<'_>,
        actions: PyReadonlyArray2<'_, f32>,
    ) -> PyResult<(
        Py<PyArray2<f32>>,
        Py<PyArray1<f32>>,
        Py<PyArray1<bool>>,
        Py<PyArray1<bool>>,
        Py<PyArray2<f32>>,
        Py<PyArray1<bool>>,
    )> {
        let mut guard = self.lock()?;
        let inner = &mut *guard;
        let ad = inner.env.act_dim();
        let shape = actions.shape();
        if shape != [self.num_envs, ad] {
            return Err(error(format!("actions: expected shape ({}, {ad}), got {shape:?}", self.num_envs)));
        }
        for (dst, src) in inner.actions.iter_mut().zip(actions.as_array().iter()) {
            *dst = *src;
        }
        if let Some(i) = inner.actions.iter().position(|a| !a.is_finite()) {
            return Err(error(format!("actions[{}, {}]: must be finite, got {}", i / ad, i % ad, inner.actions[i])));
        }
        let (env, bufs, acts) = (&mut inner.env, &mut inner.bufs, &inner.actions);
        py.detach(|| env.step(acts, bufs));
        let b = &inner.bufs;
        fill(py, &self.obs, &b.obs)?;
        fill(py, &self.reward, &b.reward)?;
        fill(py, &self.terminated, &b.terminated)?;
        fill(py, &self.truncated, &b.truncated)?;
        fill(py, &self.final_obs, &b.final_obs)?;
        {
            let mut rw = self.ended.bind(py).try_readwrite().map_err(|e| error(format!("output array in use: {e}")))?;
            let ended = rw.as_slice_mut().map_err(|e| error(format!("output array: {e}")))?;
            for ((e, t), u) in ended.iter_mut().zip(&b.terminated).zip(&b.truncated) {
                *e = *t || *u;
            }
        }
        Ok((
            self.obs.clone_ref(py),
            self.reward.clone_ref(py),
            self.terminated.clone_ref(py),
            self.truncated.clone_ref(py),
            self.final_obs.clone_ref(py),
            self.ended.clone_ref(py),
        ))
    }

    /// The environment's metrics since the last call (mean reward terms, curriculum stage and
    /// start range, episodes ended, ...), as `aerodash train` writes them to `metrics.csv`.
    fn take_metrics(&self) -> PyResult<Vec<(String, f64)>> {
        let mut guard = self.lock()?;
        Ok(guard.env.take_metrics())
    }
}
