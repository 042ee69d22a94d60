"""`aerodash.Policy` against `aerodash act`, and the shipped policy flying the environment."""

import subprocess

import gymnasium as gym
import numpy as np
import pytest

import aerodash

COLUMNS = (
    "vel_x,vel_y,vel_z,r00,r01,r02,r10,r11,r12,r20,r21,r22,pos_rel_goal_x,pos_rel_goal_y,pos_rel_goal_z,"
    "omega_x,omega_y,omega_z,heading_world,prev_thrust,prev_wx,prev_wy,prev_wz,next_rel_goal_x,"
    "next_rel_goal_y,next_rel_goal_z,has_next,goal_yaw_rad"
)


def world_observations(rows, seed):
    """Observations from the environment (goal heading 0: the goal frame is the world frame),
    flown a few random steps, with random goal headings to turn them by."""
    env = gym.make_vec(aerodash.ENV_ID, num_envs=rows, overrides={"task.curriculum.enabled": False,
                                                                   "task.waypoints.share": 0.5})
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(20):
        obs, *_ = env.step(rng.uniform(-0.5, 0.5, (rows, 4)).astype(np.float32))
    yaw = rng.uniform(-np.pi, np.pi, rows).astype(np.float32)
    yaw[::4] = 0.0
    return obs.copy(), yaw


def test_act_equals_the_cli(aerodash_bin, root, tmp_path):
    obs, yaw = world_observations(64, seed=3)
    path = tmp_path / "obs.csv"
    lines = [COLUMNS] + [",".join(repr(float(x)) for x in row) + f",{float(y)!r}" for row, y in zip(obs, yaw)]
    path.write_text("\n".join(lines) + "\n")
    out = tmp_path / "act.csv"
    policy_dir = root / "policies/s2s"
    subprocess.run([aerodash_bin, "act", "--policy", str(policy_dir), "--obs", str(path), "--out", str(out)],
                   check=True, capture_output=True)
    want = np.loadtxt(out, delimiter=",", skiprows=1, dtype=np.float32)
    got = aerodash.Policy.load(policy_dir).act(obs, yaw)
    assert got.shape == (64, 4) and got.dtype == np.float32
    np.testing.assert_array_equal(got, want)
    # One row in, one row out.
    np.testing.assert_array_equal(aerodash.Policy.load(policy_dir).act(obs[5], yaw[5]), want[5])


def test_the_shipped_policy_flies_the_environment_to_the_goal(root):
    policy = aerodash.Policy.load(root / "policies/s2s")
    config = root / "policies/s2s/config.resolved.toml"
    env = gym.make_vec(aerodash.ENV_ID, num_envs=32, config=str(config),
                       overrides={"task.curriculum.ranges_m": [5.0]})
    obs, _ = env.reset(seed=1)
    for _ in range(500):
        obs, reward, terminated, truncated, info = env.step(policy.action(obs))
    m = env.take_metrics()
    assert m["episodes_ended"] == 32 and m["terminated_frac"] == 0.0
    assert m["final_within_1m_frac"] >= 0.9, m


@pytest.mark.parametrize(
    "obs, yaw, field",
    [
        (np.zeros((3, 26), np.float32), np.zeros(3, np.float32), "obs_world"),
        (np.full((3, 27), np.nan, np.float32), np.zeros(3, np.float32), r"obs_world\[0, 0\]"),
        (np.zeros((3, 27), np.float32), np.zeros(2, np.float32), "goal_yaw_rad"),
        (np.zeros((3, 27), np.float32), np.array([0, np.inf, 0], np.float32), r"goal_yaw_rad\[1\]"),
    ],
)
def test_bad_inputs_raise_naming_the_field(root, obs, yaw, field):
    with pytest.raises(aerodash.AerodashError, match=field):
        aerodash.Policy.load(root / "policies/s2s").act(obs, yaw)


def test_bad_paths_and_configs_raise(root, tmp_path):
    with pytest.raises(aerodash.AerodashError, match="nowhere"):
        aerodash.Policy.load(tmp_path / "nowhere")
    with pytest.raises(aerodash.AerodashError, match=r"task\.no_such_key"):
        aerodash.Policy.load(root / "policies/s2s", overrides={"task.no_such_key": 1})
    # A vehicle with another thrust range than the policy was trained for is refused, as on the CLI.
    with pytest.raises(aerodash.AerodashError, match="action map"):
        aerodash.Policy.load(root / "policies/s2s", overrides={"sim.vehicle": "lol"})


def test_passing_goal_is_the_frame_fly_uses_and_none_for_fixed_goals(root):
    policy = aerodash.Policy.load(root / "policies/s2s")
    line = [[10.0, 0.0, 0.0], [20.0, 0.0, 0.0]]
    goal, vp = policy.passing_goal([0, 0, 0], [0, 0, 0], [0, 0, 0], line)
    # The frame moves forward along the line; its goal lies behind the waypoint by v_p·τ.
    assert vp[0] > 5.0 and abs(vp[1]) < 1e-6 and abs(vp[2]) < 1e-6
    assert goal[0] < 10.0 and abs(goal[1]) < 1e-6
    # The last waypoint, a right-angle turn, or the frame turned off: fixed goals.
    assert policy.passing_goal([0, 0, 0], [0, 0, 0], [0, 0, 0], line[1:]) is None
    assert policy.passing_goal([0, 0, 0], [0, 0, 0], [0, 0, 0], [[10, 0, 0], [10, 10, 0]]) is None
    off = aerodash.Policy.load(root / "policies/s2s", overrides={"eval.passing_speed_scale": 0})
    assert off.passing_goal([0, 0, 0], [0, 0, 0], [0, 0, 0], line) is None


@pytest.mark.parametrize("args,field", [
    (([0, 0], [0, 0, 0], [0, 0, 0], [[1, 0, 0], [2, 0, 0]]), "pos_world"),
    (([0, 0, 0], [0, float("nan"), 0], [0, 0, 0], [[1, 0, 0], [2, 0, 0]]), "vel_world[1]"),
    (([0, 0, 0], [0, 0, 0], [0, 0, 0], [1, 0, 0]), "remaining"),
])
def test_passing_goal_bad_inputs_raise_naming_the_field(root, args, field):
    policy = aerodash.Policy.load(root / "policies/s2s")
    with pytest.raises(aerodash.AerodashError, match=field.replace("[", r"\[").replace("]", r"\]")):
        policy.passing_goal(*args)


def test_passing_tracker_filters_and_holds_the_frame_as_fly_does(root):
    policy = aerodash.Policy.load(root / "policies/s2s")
    line = [[10.0, 0.0, 0.0], [20.0, 0.0, 0.0]]
    tracker = policy.passing_tracker()
    # The first step of a leg: the frame itself.
    goal, vp = tracker.moving_goal(0.0, 0, [0, 0, 0], [0, 0, 0], [0, 0, 0], line)
    want_goal, want_vp = policy.passing_goal([0, 0, 0], [0, 0, 0], [0, 0, 0], line)
    assert np.array_equal(goal, want_goal) and np.array_equal(vp, want_vp)
    # A jump of the vehicle's velocity one step later: filtered (eval.passing_filter_s 0.2 s).
    _, fresh = policy.passing_goal([0.1, 0, 0], [12, 0, 0], [0, 0, 0], line)
    _, vp2 = tracker.moving_goal(0.01, 0, [0.1, 0, 0], [12, 0, 0], [0, 0, 0], line)
    assert abs(vp2[0] - (vp[0] + 0.05 * (fresh[0] - vp[0]))) < 1e-9
    # Without filter and hold it is the frame of each step.
    plain = aerodash.Policy.load(
        root / "policies/s2s", overrides={"eval.passing_filter_s": 0, "eval.passing_hold_s": 0}
    ).passing_tracker()
    got = plain.moving_goal(0.01, 0, [0.1, 0, 0], [12, 0, 0], [0, 0, 0], line)
    assert np.array_equal(got[1], fresh)
    # The last waypoint: a fixed goal.
    assert tracker.moving_goal(0.02, 1, [9, 0, 0], [12, 0, 0], line[0], line[1:]) is None
    with pytest.raises(aerodash.AerodashError, match="index"):
        tracker.moving_goal(0.0, -1, [0, 0, 0], [0, 0, 0], [0, 0, 0], line)
    with pytest.raises(aerodash.AerodashError, match="t_s"):
        tracker.moving_goal(float("nan"), 0, [0, 0, 0], [0, 0, 0], [0, 0, 0], line)
