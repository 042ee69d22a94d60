"""The gymnasium environments: registration, spaces, seeding, auto-reset, truncation, config, errors."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode

import aerodash
from aerodash.envs import StateToStateEnv, StateToStateVectorEnv

# Nominal vehicles: with randomised mass a hover command is not a hover.
NOMINAL = {"sim.randomization.mass_rel": 0.0, "sim.randomization.inertia_rel": 0.0}


def test_single_env_passes_gymnasiums_checker():
    env = gym.make(aerodash.ENV_ID)
    assert isinstance(env.unwrapped, StateToStateEnv)
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=4)
    assert obs.shape == (27,) and obs.dtype == np.float32
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert obs.dtype == np.float32 and isinstance(reward, float)
    assert isinstance(terminated, bool) and isinstance(truncated, bool)


def test_vector_env_is_native_with_shapes_and_dtypes():
    env = gym.make_vec(aerodash.ENV_ID, num_envs=6)
    assert isinstance(env, StateToStateVectorEnv)
    assert env.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    assert env.single_observation_space.shape == (27,) and env.action_space.shape == (6, 4)
    obs, info = env.reset(seed=1)
    assert obs.shape == (6, 27) and obs.dtype == np.float32 and info == {}
    assert env.observation_space.contains(obs)
    obs, reward, terminated, truncated, info = env.step(np.zeros((6, 4), np.float32))
    assert obs.shape == (6, 27) and obs.dtype == np.float32
    assert reward.shape == (6,) and reward.dtype == np.float32
    assert terminated.dtype == bool and truncated.dtype == bool and terminated.shape == truncated.shape == (6,)
    assert info["final_obs"].shape == (6, 27) and info["_final_obs"].dtype == bool
    assert np.isfinite(obs).all() and np.isfinite(reward).all()


def run(env, steps, seed):
    """Bits of every observation and reward of `steps` seeded random-action steps."""
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=seed)
    out = [obs.tobytes()]
    for _ in range(steps):
        obs, reward, terminated, truncated, _ = env.step(rng.uniform(-0.3, 0.3, (env.num_envs, 4)).astype(np.float32))
        out += [obs.tobytes(), reward.tobytes(), terminated.tobytes(), truncated.tobytes()]
    return out


def test_same_seed_same_bits_and_another_seed_differs():
    a = gym.make_vec(aerodash.ENV_ID, num_envs=5)
    b = gym.make_vec(aerodash.ENV_ID, num_envs=5)
    first = run(a, 60, seed=11)
    assert first == run(b, 60, seed=11)
    assert first == run(a, 60, seed=11), "a reset with the same seed did not start over"
    assert first[0] != run(b, 0, seed=12)[0]
    # Without a seed the environments go on drawing new starts.
    obs, _ = a.reset()
    assert obs.tobytes() != first[0]


def test_truncation_after_the_episode_with_same_step_autoreset():
    # 0.3 s episodes (30 control steps) hovering near the goal: truncated, never terminated.
    env = gym.make_vec(aerodash.ENV_ID, num_envs=4, overrides={**NOMINAL, "task.episode_s": 0.3})
    obs, _ = env.reset(seed=2)
    starts = obs.copy()
    hover = np.zeros((4, 4), np.float32)
    for k in range(30):
        obs, reward, terminated, truncated, info = env.step(hover)
        assert not terminated.any()
        assert truncated.all() == (k == 29) and truncated.any() == (k == 29), k
        assert (info["_final_obs"] == truncated).all()
    # The final observation is the hovering vehicle near its start; the returned one the next
    # episode's first (a new start, previous action zero).
    final = info["final_obs"]
    assert np.abs(final[:, 12:15] - starts[:, 12:15]).max() < 0.05
    assert np.abs(obs[:, 12:15] - starts[:, 12:15]).max() > 0.05
    assert (obs[:, 19:23] == 0).all()


def test_leaving_the_box_terminates_without_truncation():
    env = gym.make_vec(aerodash.ENV_ID, num_envs=3, overrides=NOMINAL)
    env.reset(seed=3)
    full_thrust = np.tile(np.array([1.0, 0, 0, 0], np.float32), (3, 1))
    ended_at = np.full(3, -1)
    for k in range(400):
        obs, reward, terminated, truncated, info = env.step(full_thrust)
        assert not truncated.any() and (info["_final_obs"] == terminated).all()
        # Terminated above the box: the final observation is more than 30 m above the goal.
        assert (info["final_obs"][terminated, 14] > 30.0).all()
        ended_at[(ended_at < 0) & terminated] = k
        if (ended_at >= 0).all():
            break
    assert (ended_at > 0).all(), f"not all out of bounds after 400 steps: {ended_at}"


def test_single_env_returns_the_final_observation_and_truncates():
    env = gym.make(aerodash.ENV_ID, overrides={**NOMINAL, "task.episode_s": 0.1})
    obs, _ = env.reset(seed=5)
    for k in range(10):
        obs, reward, terminated, truncated, _ = env.step(np.zeros(4, np.float32))
    assert truncated and not terminated
    assert np.abs(obs[12:15]).max() <= 1.0 + 1e-3  # the ended episode's vehicle, not a new start's
    assert (obs[19:23] == 0).all()


def test_default_task_distribution_is_the_training_curriculum_and_can_be_switched(tmp_path):
    env = gym.make_vec(aerodash.ENV_ID, num_envs=64)
    obs, _ = env.reset(seed=1)
    assert env.take_metrics()["start_range_m"] == 1.0
    assert np.abs(obs[:, 12:15]).max() <= 1.0
    assert "enabled = true" in env.config_toml
    full = gym.make_vec(aerodash.ENV_ID, num_envs=64, overrides={"task.curriculum.enabled": False})
    obs, _ = full.reset(seed=1)
    assert full.take_metrics()["start_range_m"] == 20.0
    assert np.abs(obs[:, 12:15]).max() > 5.0
    # The same through a TOML file, with the shipped policy's task (goal headings, moving starts).
    f = tmp_path / "full.toml"
    f.write_text("[task.curriculum]\nenabled = false\n[task.start]\ngoal_heading_range_rad = 3.14159\n"
                 "moving_share = 1.0\nspeed_max_mps = 3.0\n")
    moving = gym.make_vec(aerodash.ENV_ID, num_envs=64, config=str(f))
    obs, _ = moving.reset(seed=1)
    speed = np.linalg.norm(obs[:, 0:3], axis=1)
    assert (speed > 0).all() and speed.max() <= 3.0 + 1e-5
    # Relative headings spread over the circle, not just the start-heading draw about goal heading 0.
    assert "goal_heading_range_rad = 3.14159" in moving.config_toml


def test_waypoint_sequences_observe_the_next_waypoint():
    env = gym.make_vec(aerodash.ENV_ID, num_envs=16, overrides={"task.waypoints.share": 1.0})
    obs, _ = env.reset(seed=9)
    assert (obs[:, 26] == 1.0).all()
    plain, _ = gym.make_vec(aerodash.ENV_ID, num_envs=16).reset(seed=9)
    assert (plain[:, 23:27] == 0).all()


@pytest.mark.parametrize(
    "overrides, field",
    [
        ({"task.no_such_key": 1}, "task.no_such_key"),
        ({"task.reward.k_goal": float("nan")}, "task.reward.k_goal"),
        (["sim.randomization.mass_rel=oops"], "sim.randomization.mass_rel"),
        (["task.seed"], "task.seed"),
        ({"sim.dt_s": -1.0}, "sim.dt_s"),
    ],
)
def test_bad_config_raises_naming_the_field(overrides, field):
    with pytest.raises(aerodash.AerodashError, match=field.replace(".", r"\.")):
        gym.make_vec(aerodash.ENV_ID, num_envs=2, overrides=overrides)


def test_missing_config_file_raises_naming_it(tmp_path):
    with pytest.raises(aerodash.AerodashError, match="nowhere.toml"):
        gym.make(aerodash.ENV_ID, config=str(tmp_path / "nowhere.toml"))


def test_bad_actions_raise_naming_the_value_and_the_env_goes_on():
    env = gym.make_vec(aerodash.ENV_ID, num_envs=3)
    env.reset(seed=0)
    a = np.zeros((3, 4), np.float32)
    a[2, 1] = np.nan
    with pytest.raises(aerodash.AerodashError, match=r"actions\[2, 1\].*finite"):
        env.step(a)
    with pytest.raises(aerodash.AerodashError, match=r"actions: expected shape \(3, 4\)"):
        env.step(np.zeros((2, 4), np.float32))
    with pytest.raises(aerodash.AerodashError, match=r"actions: expected shape"):
        env.step(np.zeros(12, np.float32))
    with pytest.raises(aerodash.AerodashError, match="actions"):
        env.step([["a", "b", "c", "d"]] * 3)
    single = gym.make(aerodash.ENV_ID)
    single.reset(seed=0)
    with pytest.raises(aerodash.AerodashError, match=r"action: expected shape \(4,\)"):
        single.unwrapped.step(np.zeros(5))
    with pytest.raises(aerodash.AerodashError, match="num_envs"):
        StateToStateVectorEnv(num_envs=0)
    # Still usable after the refused calls; float64 actions are converted.
    obs, *_ = env.step(np.zeros((3, 4)))
    assert np.isfinite(obs).all()
