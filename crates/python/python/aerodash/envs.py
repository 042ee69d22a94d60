"""The gymnasium environments of ``"aerodash/StateToState-v0"``, stepped in Rust (``task::QuadEnv``).

Both take ``config`` (a TOML file; default ``configs/default.toml``, the default training run) and
``overrides`` (``{"key.path": value}`` or ``["key.path=value"]``, the CLI's ``--set``).

Observations are the task's 27 float32 values in the goal frame (docs/TASK.md; ``aerodash.OBS_LAYOUT``),
actions 4 float32 values in [−1, 1] (collective thrust centred on hover, body rates). Episodes are
*terminated* out of bounds or when the simulator diverges, *truncated* after ``task.episode_s``.
"""

from __future__ import annotations

from typing import Any, Optional

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ._config import ConfigPath, Overrides, overrides_list
from ._native import ACT_DIM, OBS_DIM, AerodashError, VecEnvCore

OBSERVATION_SPACE = spaces.Box(-np.inf, np.inf, (OBS_DIM,), np.float32)
"""One environment's observation space: 27 float32 values, goal frame."""

ACTION_SPACE = spaces.Box(-1.0, 1.0, (ACT_DIM,), np.float32)
"""One environment's action space: thrust and three body rates, each in [−1, 1]."""


class StateToStateVectorEnv(VectorEnv):
    """``num_envs`` quadrotor environments stepped together in Rust, threads with the GIL released.

    Auto-reset is gymnasium's same-step mode (``metadata["autoreset_mode"]``): an environment whose
    episode ended is reset within the same ``step``, whose observation is then the new episode's
    first; the last observation of the ended episode is in ``infos["final_obs"]``, valid where
    the mask ``infos["_final_obs"]`` is true (for bootstrapping truncated episodes).

    The returned arrays (observations, rewards, flags, ``final_obs``) are allocated once and
    overwritten by the next ``step`` or ``reset``: copy what you keep.

    ``reset(seed=s)`` builds the environments anew from the config with ``task.seed = s`` (every
    environment draws from its own stream derived from it, and the curriculum starts over): the same
    seed gives the same observations, bit for bit. ``reset()`` without a seed goes on drawing.
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 1, config: Optional[ConfigPath] = None, overrides: Overrides = None) -> None:
        if not isinstance(num_envs, (int, np.integer)) or isinstance(num_envs, bool) or num_envs < 1:
            raise AerodashError(f"num_envs: must be an integer ≥ 1, got {num_envs!r}")
        self._core = VecEnvCore(int(num_envs), config, overrides_list(overrides))
        self.num_envs = int(num_envs)
        self.single_observation_space = OBSERVATION_SPACE
        self.single_action_space = ACTION_SPACE
        self.observation_space = batch_space(OBSERVATION_SPACE, self.num_envs)
        self.action_space = batch_space(ACTION_SPACE, self.num_envs)

    @property
    def config_toml(self) -> str:
        """The resolved configuration, as TOML text."""
        return self._core.config_toml

    def reset(
        self, *, seed: Optional[int] = None, options: Optional[dict[str, Any]] = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        return self._core.reset(seed), {}

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        try:
            a = np.ascontiguousarray(actions, dtype=np.float32)
        except (TypeError, ValueError) as e:
            raise AerodashError(f"actions: not an array of numbers ({e})") from None
        if a.ndim != 2:
            raise AerodashError(f"actions: expected shape ({self.num_envs}, {ACT_DIM}), got {a.shape}")
        obs, reward, terminated, truncated, final_obs, ended = self._core.step(a)
        return obs, reward, terminated, truncated, {"final_obs": final_obs, "_final_obs": ended}

    def take_metrics(self) -> dict[str, float]:
        """Mean reward terms, curriculum stage and start range [m], episodes ended, ... since the last call."""
        return dict(self._core.take_metrics())


class StateToStateEnv(gymnasium.Env):
    """One quadrotor environment (the vector environment with one copy).

    ``step`` returns the last observation of an episode when it ends; call ``reset`` then, as
    gymnasium requires. Seeding as :class:`StateToStateVectorEnv`.
    """

    metadata = {"render_modes": []}

    def __init__(self, config: Optional[ConfigPath] = None, overrides: Overrides = None) -> None:
        self._core = VecEnvCore(1, config, overrides_list(overrides))
        self.observation_space = OBSERVATION_SPACE
        self.action_space = ACTION_SPACE

    @property
    def config_toml(self) -> str:
        """The resolved configuration, as TOML text."""
        return self._core.config_toml

    def reset(
        self, *, seed: Optional[int] = None, options: Optional[dict[str, Any]] = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        return self._core.reset(seed)[0].copy(), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        try:
            a = np.asarray(action, dtype=np.float32)
        except (TypeError, ValueError) as e:
            raise AerodashError(f"action: not an array of numbers ({e})") from None
        if a.shape != (ACT_DIM,):
            raise AerodashError(f"action: expected shape ({ACT_DIM},), got {a.shape}")
        obs, reward, terminated, truncated, final_obs, ended = self._core.step(a.reshape(1, ACT_DIM))
        o = final_obs[0] if ended[0] else obs[0]
        return o.copy(), float(reward[0]), bool(terminated[0]), bool(truncated[0]), {}
