"""Types of ``aerodash._native``, the Rust extension (PyO3) behind the package ``aerodash``."""

import os
from typing import Optional, Union

import numpy as np
from numpy.typing import NDArray

_Path = Union[str, os.PathLike[str]]

OBS_DIM: int
"""Values per observation (27)."""
ACT_DIM: int
"""Values per action (4)."""
OBS_LAYOUT: list[tuple[str, int, int, str]]
"""The observation's blocks: (name, first index, length, frame and unit)."""

class AerodashError(ValueError):
    """An invalid argument, configuration or file; the message names the field."""

def resolve_config(config: Optional[_Path] = None, overrides: list[str] = ...) -> str: ...
def plan(
    waypoints: NDArray[np.float64],
    start_velocity: Optional[NDArray[np.float64]] = None,
    max_acc_norm: Optional[float] = None,
    max_vel: Optional[float] = None,
    g: Optional[float] = None,
) -> Trajectory: ...

class Trajectory:
    """A planned trajectory, world frame (z up)."""

    @property
    def total_time(self) -> float:
        """Duration from the first waypoint to the last [s]."""
    @property
    def segment_times(self) -> list[float]:
        """Duration of each segment [s]."""
    def sample(
        self, t: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """``(pos_world [m], vel_world [m/s], acc_world [m/s²])`` at times ``t`` [s], each ``(len(t), 3)``."""

class VecEnvCore:
    """``num_envs`` quadrotor environments in Rust; the arrays it returns are reused by the next call."""

    def __init__(self, num_envs: int, config: Optional[_Path] = None, overrides: list[str] = ...) -> None: ...
    @property
    def num_envs(self) -> int: ...
    @property
    def config_toml(self) -> str: ...
    def reset(self, seed: Optional[int] = None) -> NDArray[np.float32]: ...
    def step(
        self, actions: NDArray[np.float32]
    ) -> tuple[
        NDArray[np.float32],
        NDArray[np.float32],
        NDArray[np.bool_],
        NDArray[np.bool_],
        NDArray[np.float32],
        NDArray[np.bool_],
    ]:
        """``(obs, reward, terminated, truncated, final_obs, ended)``."""
    def take_metrics(self) -> list[tuple[str, float]]: ...

class Policy:
    """A trained policy with the config it flies under."""

    @staticmethod
    def load(path: _Path, config: Optional[_Path] = None, overrides: list[str] = ...) -> Policy: ...
    @property
    def config_toml(self) -> str: ...
    def act(self, obs_world: NDArray[np.float32], goal_yaw_rad: NDArray[np.float32]) -> NDArray[np.float32]:
        """``(rows, 4)``: thrust [m/s²] and body rates [rad/s], as ``aerodash act``."""
    def action(self, obs: NDArray[np.float32]) -> NDArray[np.float32]:
        """``(rows, 4)``: the deterministic action for goal-frame observations, in env units."""
    def passing_goal(
        self,
        pos_world: tuple[float, float, float],
        vel_world: tuple[float, float, float],
        prev_world: tuple[float, float, float],
        remaining: list[tuple[float, float, float]],
    ) -> Optional[tuple[tuple[float, float, float], tuple[float, float, float]]]:
        """``(goal_world, v_p_world)`` of the passing frame, or ``None`` for a fixed goal."""

class Sim:
    """One simulated vehicle."""

    def __new__(cls, config: Optional[_Path] = None, overrides: list[str] = ...) -> Sim: ...
    def reset(
        self,
        pos_world: tuple[float, float, float] | list[float] = ...,
        yaw_rad: float = 0.0,
        vel_world: tuple[float, float, float] | list[float] = ...,
    ) -> None: ...
    def step_ctbr(self, thrust_mps2: float, rates_body_rad_s: list[float] | tuple[float, float, float], steps: int = 1) -> None: ...
    def step_motors(self, motor_speed_cmd_rad_s: list[float] | tuple[float, float, float, float], steps: int = 1) -> None: ...
    @property
    def time_s(self) -> float: ...
    @property
    def dt_s(self) -> float: ...
    @property
    def mass_kg(self) -> float: ...
    @property
    def hover_motor_speed_rad_s(self) -> float: ...
    @property
    def pos_world(self) -> list[float]: ...
    @property
    def vel_world(self) -> list[float]: ...
    @property
    def quat_body_to_world(self) -> list[float]: ...
    @property
    def omega_body(self) -> list[float]: ...
    @property
    def motor_speed_rad_s(self) -> list[float]: ...
    @property
    def heading_rad(self) -> float: ...
