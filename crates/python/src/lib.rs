//! `aerodash._native`: the Rust half of Aerodash's Python package (PyO3). The Python package
//! `aerodash` (in `python/aerodash/`) wraps it: the gymnasium environments around [`env::VecEnvCore`],
//! the planner ([`plan`]), the simulator ([`sim::Sim`]) and trained policies ([`policy::Policy`]).
//!
//! Configuration goes through `setup`'s one tree, as on the command line: defaults (here
//! `configs/default.toml`, the default training run), then a TOML file, then `key.path=value`
//! overrides (the CLI's `--set`). Every error reaches Python as `aerodash.AerodashError` (a
//! `ValueError`) with the whole chain of causes in its message, the offending field named;
//! arguments are checked before they reach code that could panic.

#![forbid(unsafe_code)]

mod env;
mod plan;
mod policy;
mod sim;

use pyo3::prelude::*;
use std::path::PathBuf;

pyo3::create_exception!(
    _native,
    AerodashError,
    pyo3::exceptions::PyValueError,
    "An invalid argument, configuration or file; the message names the field."
);

/// The training run's configuration (`configs/default.toml`), the defaults of the Python package.
const DEFAULT_CONFIG_TOML: &str = include_str!("../../../configs/default.toml");

/// Where the defaults of the Python package come from, for messages.
const DEFAULT_CONFIG_NAME: &str = "configs/default.toml";

/// An error and its chain of causes as one message (`outer: inner: innermost`).
pub(crate) fn message(err: &dyn std::error::Error) -> String {
    let mut text = err.to_string();
    let mut source = err.source();
    while let Some(cause) = source {
        let s = cause.to_string();
        if !text.contains(&s) {
            text.push_str(": ");
            text.push_str(&s);
        }
        source = cause.source();
    }
    text
}

/// An [`AerodashError`] with `text`.
pub(crate) fn error(text: impl Into<String>) -> PyErr {
    AerodashError::new_err(text.into())
}

/// An [`AerodashError`] from a Rust error, with its causes.
pub(crate) fn from_error(err: &dyn std::error::Error) -> PyErr {
    error(message(err))
}

/// The configuration tree: `file` (or, without one, `configs/default.toml`) with `overrides`
/// (`key.path=value`, as the CLI's `--set`) applied in order.
pub(crate) fn load_config(file: Option<&PathBuf>, overrides: &[String]) -> PyResult<setup::Config> {
    match file {
        Some(path) => setup::Config::load(Some(path), overrides).map_err(|e| from_error(&e)),
        None => {
            let mut table: toml::Table = DEFAULT_CONFIG_TOML.parse().map_err(|e| from_error(&e))?;
            for item in overrides {
                setup::apply_override(&mut table, item).map_err(|e| from_error(&e))?;
            }
            setup::Config::from_table(table, &format!("{DEFAULT_CONFIG_NAME} with overrides"))
                .map_err(|e| from_error(&e))
        }
    }
}

/// The resolved configuration the environments, the simulator and `plan` would use, as TOML text.
#[pyfunction]
#[pyo3(signature = (config=None, overrides=Vec::new()))]
fn resolve_config(config: Option<PathBuf>, overrides: Vec<String>) -> PyResult<String> {
    load_config(config.as_ref(), &overrides)?.to_toml().map_err(|e| from_error(&e))
}

/// The module `aerodash._native`.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("AerodashError", m.py().get_type::<AerodashError>())?;
    m.add("OBS_DIM", task::OBS_DIM)?;
    m.add("ACT_DIM", task::ACT_DIM)?;
    m.add("OBS_LAYOUT", task::OBS_LAYOUT.to_vec())?;
    m.add_function(wrap_pyfunction!(resolve_config, m)?)?;
    m.add_function(wrap_pyfunction!(plan::plan, m)?)?;
    m.add_class::<plan::Trajectory>()?;
    m.add_class::<env::VecEnvCore>()?;
    m.add_class::<policy::Policy>()?;
    m.add_class::<policy::PassingTracker>()?;
    m.add_class::<sim::Sim>()?;
    Ok(())
}
