"""Stable-Baselines3 adapter: the native vector environment as an SB3 ``VecEnv``.

SB3 steps its own ``VecEnv`` interface, not gymnasium's ``VectorEnv``. :class:`Sb3VecEnv` wraps
:class:`aerodash.envs.StateToStateVectorEnv` (still stepped in Rust, all environments in one call)
and translates: ``dones = terminated | truncated``, and for every ended episode
``infos[i]["terminal_observation"]`` (the final observation, which SB3 bootstraps from) and
``infos[i]["TimeLimit.truncated"]``. ``seed(s)`` takes effect at the next ``reset`` as in SB3 (all
environments from one seed, see ``StateToStateVectorEnv.reset``).

Needs ``stable-baselines3`` (and so torch) installed; the package itself does not depend on them::

    from stable_baselines3 import PPO
    from aerodash.sb3 import Sb3VecEnv
    env = Sb3VecEnv(gymnasium.make_vec(aerodash.ENV_ID, num_envs=64))
    PPO("MlpPolicy", env).learn(100_000)
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Optional

import gymnasium
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvStepReturn

from .envs import StateToStateVectorEnv


class Sb3VecEnv(VecEnv):
    """:class:`StateToStateVectorEnv` behind SB3's ``VecEnv`` interface."""

    def __init__(self, env: StateToStateVectorEnv) -> None:
        env = env.unwrapped if hasattr(env, "unwrapped") else env
        if not isinstance(env, StateToStateVectorEnv):
            raise TypeError(f"expected an aerodash StateToStateVectorEnv, got {type(env).__name__}")
        self.env = env
        super().__init__(env.num_envs, env.single_observation_space, env.single_action_space)
        self._actions: Optional[np.ndarray] = None

    def reset(self) -> np.ndarray:
        seed = self._seeds[0]
        obs, _ = self.env.reset(seed=seed)
        self._reset_seeds()
        self._reset_options()
        return obs.copy()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        obs, reward, terminated, truncated, info = self.env.step(self._actions)
        dones = terminated | truncated
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for i in np.flatnonzero(dones):
            infos[i]["terminal_observation"] = info["final_obs"][i].copy()
            infos[i]["TimeLimit.truncated"] = bool(truncated[i])
        return obs.copy(), reward.copy(), dones, infos

    def close(self) -> None:
        self.env.close()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(self.env, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self.env, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any) -> list[Any]:
        return [getattr(self.env, method_name)(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type[gymnasium.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[Optional[np.ndarray]]:
        return [None for _ in range(self.num_envs)]
