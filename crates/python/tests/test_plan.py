"""`aerodash.plan` against `aerodash plan` (the same planner, the same samples bit for bit)."""

import re
import subprocess

import numpy as np
import pytest

import aerodash

WAYPOINTS = [[0, 0, 0], [10, 5, 0], [20, -5, 3], [12, 2, 1]]


def cli_plan(aerodash_bin, tmp_path, *args):
    csv = tmp_path / "traj.csv"
    spec = ";".join(",".join(str(x) for x in w) for w in WAYPOINTS)
    out = subprocess.run(
        [aerodash_bin, "plan", "--waypoints", spec, "--csv", str(csv), *args],
        check=True, capture_output=True, text=True,
    ).stdout
    total = float(re.search(r"total time: ([0-9.]+) s", out).group(1))
    segments = [float(x) for x in re.findall(r"segment \d+: ([0-9.]+) s", out)]
    rows = np.loadtxt(csv, delimiter=",", skiprows=1, dtype=np.float64)
    return total, segments, rows


@pytest.mark.parametrize("limits", [{}, {"max_acc_norm": 25.0, "max_vel": 12.0}])
def test_plan_equals_the_cli(aerodash_bin, tmp_path, limits):
    args = []
    if limits:
        args = ["--max-acc-norm", str(limits["max_acc_norm"]), "--max-vel", str(limits["max_vel"])]
    total, segments, rows = cli_plan(aerodash_bin, tmp_path, *args)
    traj = aerodash.plan(WAYPOINTS, **limits)
    assert f"{traj.total_time:.6f}" == f"{total:.6f}"
    assert [f"{t:.6f}" for t in traj.segment_times] == [f"{t:.6f}" for t in segments]
    # The CSV has the 1 ms samples at full precision (shortest round-trip decimals): equal bits.
    p, v, a = traj.sample(np.arange(len(rows)) * 1e-3)
    assert p.shape == v.shape == a.shape == (len(rows), 3)
    np.testing.assert_array_equal(np.round(rows[:, 0], 3), np.round(np.arange(len(rows)) * 1e-3, 3))
    np.testing.assert_array_equal(p, rows[:, 1:4])
    np.testing.assert_array_equal(v, rows[:, 4:7])
    np.testing.assert_array_equal(a, rows[:, 7:10])


def test_limits_shape_the_plan_and_the_ends_hold():
    fast = aerodash.plan(WAYPOINTS)
    slow = aerodash.plan(WAYPOINTS, max_vel=5.0)
    assert slow.total_time > fast.total_time
    p, v, _ = slow.sample(np.linspace(0, slow.total_time, 2001))
    assert np.abs(v).max() <= 5.0 + 1e-6
    np.testing.assert_allclose(p[0], WAYPOINTS[0], atol=1e-9)
    np.testing.assert_allclose(p[-1], WAYPOINTS[-1], atol=1e-6)
    np.testing.assert_allclose(v[-1], 0.0, atol=1e-6)
    # Less gravity, the same thrust: faster.
    assert aerodash.plan(WAYPOINTS, g=3.0).total_time < fast.total_time


def test_start_velocity_is_the_first_sample():
    traj = aerodash.plan([[0, 0, 0], [8, 0, 0]], start_velocity=[0.0, 4.0, 0.0])
    _, v, _ = traj.sample(np.array([0.0]))
    np.testing.assert_allclose(v[0], [0.0, 4.0, 0.0], atol=1e-9)
    assert traj.total_time != aerodash.plan([[0, 0, 0], [8, 0, 0]]).total_time


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"waypoints": [[0, 0, 0]]}, "waypoints"),
        ({"waypoints": [[0, 0], [1, 1]]}, "waypoints"),
        ({"waypoints": [[0, 0, 0], [1, float("nan"), 0]]}, r"waypoints\[1, 1\]"),
        ({"waypoints": WAYPOINTS, "max_acc_norm": 5.0}, "max_acc_norm"),
        ({"waypoints": WAYPOINTS, "max_vel": -1.0}, "max_vel"),
        ({"waypoints": WAYPOINTS, "g": float("nan")}, "g"),
        ({"waypoints": WAYPOINTS, "start_velocity": [1.0, 2.0]}, "start_velocity"),
        ({"waypoints": "abc"}, "waypoints"),
    ],
)
def test_bad_arguments_raise_naming_the_field(kwargs, field):
    with pytest.raises(aerodash.AerodashError, match=field):
        aerodash.plan(**kwargs)


def test_sample_refuses_non_finite_times():
    with pytest.raises(aerodash.AerodashError, match=r"t\[1\]"):
        aerodash.plan(WAYPOINTS).sample(np.array([0.0, np.nan]))
