"""Aerodash: minimum-time state-to-state quadrotor flight, from Python.

Importing the package registers the gymnasium environment ``"aerodash/StateToState-v0"``:
``gymnasium.make(ENV_ID)`` gives one environment, ``gymnasium.make_vec(ENV_ID, num_envs=N)`` the
native vector environment stepped in Rust. Beside it: :func:`plan` (the PMM minimum-time planner),
:class:`Sim` (one simulated vehicle) and :class:`Policy` (a trained policy). docs/PYTHON.md has
the details.
"""

from __future__ import annotations

from typing import Optional

import gymnasium
import numpy as np
from numpy.typing import ArrayLike

from . import _native
from ._config import ConfigPath, Overrides, overrides_list
from ._native import ACT_DIM, OBS_DIM, OBS_LAYOUT, AerodashError, Trajectory

__all__ = [
    "ACT_DIM",
    "ENV_ID",
    "OBS_DIM",
    "OBS_LAYOUT",
    "AerodashError",
    "PassingTracker",
    "Policy",
    "Sim",
    "Trajectory",
    "plan",
    "resolve_config",
]

ENV_ID = "aerodash/StateToState-v0"
"""The gymnasium id of the state-to-state task."""

if ENV_ID not in gymnasium.registry:
    gymnasium.register(
        id=ENV_ID,
        entry_point="aerodash.envs:StateToStateEnv",
        vector_entry_point="aerodash.envs:StateToStateVectorEnv",
    )


def _array(name: str, value: ArrayLike, dtype: type, ndim: int) -> np.ndarray:
    """``value`` as a C-contiguous array of ``dtype`` with ``ndim`` dimensions; the error names ``name``."""
    try:
        a = np.ascontiguousarray(value, dtype=dtype)
    except (TypeError, ValueError) as e:
        raise AerodashError(f"{name}: not an array of numbers ({e})") from None
    if a.ndim != ndim:
        raise AerodashError(f"{name}: expected {ndim} dimensions, got shape {a.shape}")
    return a


def plan(
    waypoints: ArrayLike,
    start_velocity: Optional[ArrayLike] = None,
    max_acc_norm: Optional[float] = None,
    max_vel: Optional[float] = None,
    g: Optional[float] = None,
) -> Trajectory:
    """Plans the minimum-time point-mass trajectory through ``waypoints`` ``(n, 3)`` [m, world, z up].

    It starts at the first waypoint with ``start_velocity`` [m/s, world] (default at rest) and ends
    at rest at the last. ``max_acc_norm`` is the limit on the mass-normalised thrust norm [m/s²],
    ``max_vel`` the per-axis speed limit [m/s], ``g`` gravity [m/s²]; each defaults to the ``[pmm]``
    section's default, as ``aerodash plan --waypoints ... [--max-acc-norm A] [--max-vel V]``, whose
    result it equals.
    """
    w = _array("waypoints", waypoints, np.float64, 2)
    v0 = None if start_velocity is None else _array("start_velocity", start_velocity, np.float64, 1)
    return _native.plan(w, v0, max_acc_norm, max_vel, g)


def resolve_config(config: Optional[ConfigPath] = None, overrides: Overrides = None) -> str:
    """The resolved configuration tree as TOML text.

    ``config`` is a TOML file (default: ``configs/default.toml``, built into the package),
    ``overrides`` a mapping of ``key.path`` to value or a list of ``"key.path=value"`` strings, as
    the CLI's ``--set``.
    """
    return _native.resolve_config(config, overrides_list(overrides))


class Sim(_native.Sim):
    """One simulated vehicle (nominal parameters of the ``[sim]`` section) hovering at the origin.

    Step it with collective thrust and body rates (:meth:`step_ctbr`, through the rate controller)
    or with motor speed commands (:meth:`step_motors`); every step is ``sim.dt_s`` (1 ms).
    """

    def __new__(cls, config: Optional[ConfigPath] = None, overrides: Overrides = None) -> "Sim":
        return super().__new__(cls, config, overrides_list(overrides))


class Policy:
    """A trained policy: a policy directory (``policy.safetensors`` + ``config.resolved.toml``) or file."""

    def __init__(self, native: _native.Policy) -> None:
        self._native = native

    @classmethod
    def load(cls, path: ConfigPath, config: Optional[ConfigPath] = None, overrides: Overrides = None) -> "Policy":
        """Loads ``path`` with its training config (or ``config``) and ``overrides``, as ``aerodash act`` does."""
        return cls(_native.Policy.load(path, config, overrides_list(overrides)))

    @property
    def config_toml(self) -> str:
        """The configuration the policy flies under, as TOML text."""
        return self._native.config_toml

    def act(self, obs_world: ArrayLike, goal_yaw_rad: ArrayLike) -> np.ndarray:
        """Commands for world-frame observations, the inputs and outputs of ``aerodash act``.

        ``obs_world`` is ``(rows, 27)`` (or one row of 27), the world-frame observation in the
        column order of ``aerodash act``'s CSV; ``goal_yaw_rad`` the goal heading of each row [rad].
        Returns ``(rows, 4)`` float32: collective mass-normalised thrust [m/s²] and body rates x,
        y, z [rad/s].
        """
        obs = np.asarray(obs_world, dtype=np.float32)
        one = obs.ndim == 1
        obs = _array("obs_world", obs.reshape(1, -1) if one else obs, np.float32, 2)
        yaw = _array("goal_yaw_rad", np.atleast_1d(np.asarray(goal_yaw_rad, dtype=np.float32)), np.float32, 1)
        out = self._native.act(obs, yaw)
        return out[0] if one else out

    def action(self, obs: ArrayLike) -> np.ndarray:
        """The deterministic action for goal-frame observations as the environments return them.

        ``obs`` is ``(rows, 27)`` or one row; the result ``(rows, 4)`` float32 (or one row) in the
        environments' action units, ready for ``env.step``.
        """
        a = np.asarray(obs, dtype=np.float32)
        one = a.ndim == 1
        out = self._native.action(_array("obs", a.reshape(1, -1) if one else a, np.float32, 2))
        return out[0] if one else out

    def passing_goal(
        self, pos_world: ArrayLike, vel_world: ArrayLike, prev_world: ArrayLike, remaining: ArrayLike
    ) -> Optional[tuple[np.ndarray, np.ndarray]]:
        """The passing frame of one control step (docs/TASK.md, "Flying through waypoints").

        Without the filter and the hold between steps that ``fly`` and ``eval`` apply: fly with
        :meth:`passing_tracker`. For a vehicle at ``pos_world`` with ``vel_world`` [m, m/s; world, z up], coming from
        ``prev_world`` (the start or the previous waypoint) to the waypoint ``remaining[0]``, with
        ``remaining[1:]`` after it (the goal last): ``(goal_world, v_p_world)``, the goal to
        observe in place of the waypoint and the velocity to subtract from the observed one, or
        ``None`` where the waypoint is flown as a fixed goal (the last one, a sharper turn than
        ``eval.passing_max_turn_rad``, or ``eval.passing_speed_scale = 0``). Call it at every
        control step, before building the world-frame observation.
        """
        out = self._native.passing_goal(*_frame_inputs(pos_world, vel_world, prev_world, remaining))
        return None if out is None else (np.array(out[0]), np.array(out[1]))

    def passing_tracker(self) -> "PassingTracker":
        """The passing frame as ``fly`` and ``eval`` fly it, step to step: one per flight."""
        return PassingTracker(self._native.passing_tracker())

    def __repr__(self) -> str:
        return repr(self._native)


def _frame_inputs(pos_world: ArrayLike, vel_world: ArrayLike, prev_world: ArrayLike, remaining: ArrayLike):
    """The passing frame's arguments as the native module takes them, shapes checked."""
    def points(name: str, value: ArrayLike, ndim: int) -> np.ndarray:
        a = _array(name, value, np.float64, ndim)
        if a.shape[-1] != 3:
            raise AerodashError(f"{name}: expected 3 coordinates, got shape {a.shape}")
        return a

    vec = lambda name, v: tuple(float(x) for x in points(name, v, 1))
    pts = points("remaining", remaining, 2)
    return (vec("pos_world", pos_world), vec("vel_world", vel_world), vec("prev_world", prev_world),
            [tuple(float(x) for x in p) for p in pts])


class PassingTracker:
    """The passing frame of one flight, filtered and held from step to step as ``fly`` flies it.

    Made by :meth:`Policy.passing_tracker`; :meth:`reset` before the next flight.
    """

    def __init__(self, native):
        self._native = native

    def reset(self) -> None:
        """Forgets the flight so far."""
        self._native.reset()

    def moving_goal(
        self, t_s: float, index: int, pos_world: ArrayLike, vel_world: ArrayLike, prev_world: ArrayLike,
        remaining: ArrayLike,
    ) -> Optional[tuple[np.ndarray, np.ndarray]]:
        """At ``t_s`` [s] on the leg to waypoint number ``index`` (``remaining[0]``, counted from
        0 over the flight's waypoints): ``(goal_world, v_p_world)`` as :meth:`Policy.passing_goal`
        gives it, filtered over ``eval.passing_filter_s`` and held once the waypoint is less than
        ``eval.passing_hold_s`` ahead; ``None`` where the waypoint is flown as a fixed goal. Call it
        at every control step, before building the world-frame observation.
        """
        if isinstance(index, bool) or not isinstance(index, (int, np.integer)) or index < 0:
            raise AerodashError(f"index: must be a whole number ≥ 0, got {index!r}")
        out = self._native.moving_goal(float(t_s), int(index), *_frame_inputs(pos_world, vel_world, prev_world, remaining))
        return None if out is None else (np.array(out[0]), np.array(out[1]))
