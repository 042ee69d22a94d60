#!/usr/bin/env python3
"""Checks an exported ONNX policy in onnxruntime against `aerodash act` (our own forward pass).

    python3 scripts/check_onnx.py --aerodash target/release/aerodash --policy policies/s2s [--policy DIR]...
        [--policies-in DIR]

Exports each policy directory (`--policy`, and every subdirectory of `--policies-in`, e.g. the test
policies that `cargo test` writes to $AERODASH_ONNX_VARIANTS) to ONNX, draws random but
physically shaped world-frame observations of 27 values (velocity, a proper rotation matrix,
position relative to the goal, body rates, the heading of that matrix, previous action, and the
next waypoint relative to the goal with has_next = 1 on two rows in three, all four 0 on the
third) and goal headings (0, 0.7, -2.5, pi and uniform in [-4, 4]), runs them through onnxruntime
(inputs obs_world and goal_yaw_rad)
and through `aerodash act --policy DIR` (the nn forward pass: task::obs::to_goal_frame, then the
network) and, when the binary was built with the `tract` feature, `aerodash act --policy FILE.onnx`
(tract), and fails unless every pair agrees within 1e-5 (1e-4 for a policy with observation
compression: its Asinh node is computed by each runtime's own asinh, which differ by an ulp, about
2e-5 m/s² of thrust after the network's gain; measured 2.3e-5) and the model carries the documented
inputs, outputs and metadata. It also runs the goal-frame turn of docs/DEPLOYMENT.md written here in
numpy (float32) and checks that the model on (turned observation, heading 0) gives the same
commands as on (world-frame observation, heading). Needs numpy and onnxruntime.
"""
import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import onnxruntime as ort

TOLERANCE = 1e-5
TOLERANCE_COMPRESSED = 1e-4
HEADINGS = [0.0, 0.7, -2.5, np.pi]
GOAL_TURN_PAIRS = [(0, 1), (3, 6), (4, 7), (5, 8), (12, 13), (23, 24)]
ONNX_FORMAT = "aerodash-policy-onnx/3"
OBS_DIM = 27


def has_next(rows: int) -> np.ndarray:
    """Which of `rows` rows have a next waypoint: two in three."""
    return np.arange(rows) % 3 != 2


def random_observations(rows: int, seed: int, width: int = OBS_DIM) -> tuple:
    """`rows` plausible world-frame observations of `width` values (task::obs::observe_world, the
    layout of docs/DEPLOYMENT.md) and goal headings: HEADINGS on the first four of every eight rows,
    uniform in [-4, 4] rad on the others."""
    rng = np.random.default_rng(seed)
    obs = np.zeros((rows, width), dtype=np.float32)
    obs[:, 0:3] = rng.uniform(-20, 20, (rows, 3))  # vel_world, m/s
    q = rng.normal(size=(rows, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    r = np.stack([
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
    ], axis=1)
    obs[:, 3:12] = r  # rot_body_to_world, row-major
    obs[:, 12:15] = rng.uniform(-30, 30, (rows, 3))  # pos_rel_goal_world = p - p_goal, m
    obs[:, 15:18] = rng.uniform(-6, 6, (rows, 3))  # omega_body, rad/s
    obs[:, 18] = np.arctan2(r[:, 3] - r[:, 1], r[:, 0] + r[:, 4])  # heading_world, rad
    obs[:, 19:23] = rng.uniform(-1, 1, (rows, 4))  # prev_action
    nxt = has_next(rows)
    obs[:, 23:25] = rng.uniform(-20, 20, (rows, 2)) * nxt[:, None]  # next_rel_goal_world = p_next - p_goal, m
    obs[:, 25] = rng.uniform(-5, 5, rows) * nxt
    obs[:, 26] = nxt  # has_next
    yaw = rng.uniform(-4, 4, rows).astype(np.float32)
    for i in range(rows):
        if i % 8 < len(HEADINGS):
            yaw[i] = HEADINGS[i % 8]
    return obs, yaw


def to_goal_frame(obs_world: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """The goal-frame turn of docs/DEPLOYMENT.md in float32: c, s = cos, sin of the float32 heading
    computed in float64 and rounded; each pair (x, y) -> (c*x + s*y, c*y - s*x); index 18 ->
    d - 2pi*round_half_even(d / 2pi), d = obs_world[18] - yaw (unchanged where yaw is 0)."""
    out = obs_world.astype(np.float32).copy()
    y64 = yaw.astype(np.float32).astype(np.float64)
    c = np.cos(y64).astype(np.float32)
    s = np.sin(y64).astype(np.float32)
    for ix, iy in GOAL_TURN_PAIRS:
        x, y = obs_world[:, ix], obs_world[:, iy]
        out[:, ix] = c * x + s * y
        out[:, iy] = c * y - s * x
    tau = np.float32(2 * np.pi)
    d = (obs_world[:, 18] - yaw).astype(np.float32)
    # numpy rounds half to even; at heading 0 the observation is passed on unchanged.
    out[:, 18] = np.where(yaw == 0, obs_world[:, 18], d - tau * np.round(d / tau))
    return out


def run(cmd, may_fail_with=None):
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0 and may_fail_with is not None and may_fail_with in res.stderr:
        return None
    if res.returncode != 0:
        sys.exit(f"check_onnx: {' '.join(map(str, cmd))} failed:\n{res.stderr}")
    return res


def read_actions(path: Path) -> np.ndarray:
    lines = path.read_text().splitlines()
    assert lines[0].startswith("thrust_mps2"), lines[0]
    return np.array([[float(v) for v in l.split(",")] for l in lines[1:]], dtype=np.float64)


def check(aerodash: str, policy: str, rows: int, seed: int) -> int:
    """Checks one policy directory; returns the number of failures."""
    with tempfile.TemporaryDirectory(prefix="check_onnx_") as tmp:
        tmp = Path(tmp)
        model = tmp / "policy.onnx"
        run([aerodash, "export", "--policy", policy, "--format", "onnx", "--out", model])
        sess = ort.InferenceSession(str(model), providers=["CPUExecutionProvider"])
        width = OBS_DIM  # a wrong width is reported below
        obs, yaw = random_observations(rows, seed, width)
        csv = tmp / "obs.csv"
        np.savetxt(csv, np.column_stack([obs, yaw]), delimiter=",", fmt="%.9g",
                   header=",".join([f"o{i}" for i in range(width)] + ["goal_yaw_rad"]), comments="")
        run([aerodash, "act", "--policy", policy, "--obs", csv, "--out", tmp / "nn.csv"])
        # tract only in a binary built with the `tract` feature.
        has_tract = run([aerodash, "act", "--policy", model, "--obs", csv, "--out", tmp / "tract.csv"],
                        may_fail_with="--features tract") is not None
        # Compare with what aerodash read (the CSV's decimal values), not the unrounded array.
        read = np.loadtxt(csv, delimiter=",", skiprows=1, dtype=np.float32).reshape(-1, width + 1)
        obs, yaw = np.ascontiguousarray(read[:, :width]), np.ascontiguousarray(read[:, width])

        inputs = [(i.name, i.shape) for i in sess.get_inputs()]
        outputs = [o.name for o in sess.get_outputs()]
        failures = []
        if ([n for n, _ in inputs] != ["obs_world", "goal_yaw_rad"] or inputs[0][1][1] != OBS_DIM
                or inputs[1][1][1] != 1 or isinstance(inputs[0][1][0], int)):
            failures.append(f"inputs {inputs}: expected obs_world [batch, {OBS_DIM}] and goal_yaw_rad [batch, 1] "
                            "with a symbolic batch")
            return report(policy, failures)
        if outputs != ["action", "action_normalised"]:
            failures.append(f"outputs {outputs}: expected action, action_normalised")
        meta = sess.get_modelmeta().custom_metadata_map
        if meta.get("aerodash.format") != ONNX_FORMAT:
            failures.append(f"aerodash.format {meta.get('aerodash.format')!r}, expected {ONNX_FORMAT}")
        for key in ["aerodash.obs_layout", "aerodash.network_obs_layout", "aerodash.goal_frame_turn",
                    "aerodash.action_layout", "aerodash.vehicle", "aerodash.action_map", "aerodash_bundle"]:
            if key not in meta:
                failures.append(f"metadata {key} missing")
            else:
                json.loads(meta[key])
        if "aerodash.obs_layout" in meta and "aerodash.goal_frame_turn" in meta:
            layout = json.loads(meta["aerodash.obs_layout"])
            if layout[0]["name"] != "vel_world":
                failures.append("aerodash.obs_layout does not start with vel_world")
            blocks = {b["name"]: (b["start"], b["len"]) for b in layout}
            if blocks.get("next_rel_goal_world") != (23, 3) or blocks.get("has_next") != (26, 1):
                failures.append("aerodash.obs_layout lacks next_rel_goal_world at 23..26 or has_next at 26")
            if [tuple(p) for p in json.loads(meta["aerodash.goal_frame_turn"])["pairs"]] != GOAL_TURN_PAIRS:
                failures.append("aerodash.goal_frame_turn pairs differ from the documented ones")
        if not meta.get("aerodash.obs_frame", "").startswith("world"):
            failures.append("metadata aerodash.obs_frame missing or not the world frame")
        action, normalised = sess.run(None, {"obs_world": obs, "goal_yaw_rad": yaw[:, None]})
        if np.abs(normalised).max() > 1:
            failures.append("action_normalised leaves [-1, 1]")
        diffs = {}
        tol = TOLERANCE_COMPRESSED if b"obs_asinh_scale" in model.read_bytes() else TOLERANCE
        # The turn inside the graph is the documented one: the model on the goal-frame rows at
        # heading 0 gives the same commands.
        turned, _ = sess.run(None, {"obs_world": to_goal_frame(obs, yaw),
                                    "goal_yaw_rad": np.zeros((len(obs), 1), np.float32)})
        diffs["turn"] = float(np.abs(turned.astype(np.float64) - action.astype(np.float64)).max())
        if not diffs["turn"] <= tol:
            failures.append(f"(obs_world, heading) vs (documented turn, 0): max |diff| {diffs['turn']:.3e} > {tol}")
        # How much the next waypoint's turn matters to this network: the documented turn with
        # (23, 24) left in the world frame, on the rows with a next waypoint and a heading other
        # than 0 (a network with zero weights on those inputs is not moved).
        partial = to_goal_frame(obs, yaw)
        partial[:, 23:25] = obs[:, 23:25]
        unturned, _ = sess.run(None, {"obs_world": partial, "goal_yaw_rad": np.zeros((len(obs), 1), np.float32)})
        eligible = has_next(len(obs)) & (yaw != 0)
        moved = int((np.abs(unturned - action).max(axis=1)[eligible] > 1e-4).sum())
        by_heading = {}
        for name in ["nn", "tract"] if has_tract else ["nn"]:
            theirs = read_actions(tmp / f"{name}.csv")
            d = np.abs(theirs - action.astype(np.float64)).max(axis=1)
            diffs[name] = float(d.max())
            by_heading[name] = ", ".join(
                f"{h:.4g}: {d[np.isclose(yaw, np.float32(h))].max():.2e}" for h in HEADINGS
            ) + f", random: {d[~np.isin(np.arange(len(yaw)) % 8, range(len(HEADINGS)))].max():.2e}"
            if not diffs[name] <= tol:
                failures.append(f"onnxruntime vs aerodash act ({name}): max |diff| {diffs[name]:.3e} > {tol}")
        print(
            f"check_onnx: {policy}: onnxruntime {ort.__version__}, {len(obs)} observations of {width} and goal "
            f"headings: max |diff| vs nn forward pass {diffs['nn']:.2e} (by goal heading {by_heading['nn']}), vs tract "
            + (f"{diffs['tract']:.2e}" if has_tract else "(not built in)")
            + f", vs the documented turn {diffs['turn']:.2e} (tolerance {tol}); the next waypoint's turn moves "
            f"{moved} of {int(eligible.sum())} commands"
        )
        return report(policy, failures)


def report(policy: str, failures: list) -> int:
    for f in failures:
        print(f"check_onnx: FAIL {policy}: {f}")
    return len(failures)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--aerodash", required=True, help="the aerodash binary")
    ap.add_argument("--policy", action="append", default=[], help="policy directory (repeatable)")
    ap.add_argument("--policies-in", help="also check every subdirectory of this directory")
    ap.add_argument("--rows", type=int, default=500)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    policies = list(args.policy)
    if args.policies_in:
        found = sorted(str(d) for d in Path(args.policies_in).iterdir() if d.is_dir())
        if not found:
            sys.exit(f"check_onnx: no policy directories in {args.policies_in}")
        policies += found
    if not policies:
        sys.exit("check_onnx: give --policy DIR or --policies-in DIR")
    failures = sum(check(args.aerodash, p, args.rows, args.seed) for p in policies)
    if failures:
        print(f"check_onnx: {failures} failures")
        return 1
    print(f"check_onnx: OK ({len(policies)} policies)")
    return 0





if __name__ == "__main__":
    sys.exit(main())
