#!/usr/bin/env python3
"""Checks an exported ONNX policy in onnxruntime against `aerodash act` (our own forward pass).

    python3 scripts/check_onnx.py --aerodash target/release/aerodash --policy policies/s2s [--policy DIR]...
        [--policies-in DIR]

Exports each policy directory (`--policy`, and every subdirectory of `--policies-in`, e.g. the test
policies that `cargo test` writes to $AERODASH_ONNX_VARIANTS) to ONNX, draws random but
physically shaped observations (velocity, a proper rotation matrix, position relative to the
goal, body rates, heading, previous action), runs them through onnxruntime and through `aerodash
act --policy DIR` (the nn forward pass) and, when the binary was built with the `tract` feature,
`aerodash act --policy FILE.onnx` (tract), and fails unless every pair agrees within 1e-5 (1e-4 for a
policy with observation compression: its Asinh node is computed by each runtime's own asinh, which
differ by an ulp, about 2e-5 m/s² of thrust after the network's gain; measured 2.3e-5) and the model
carries the documented inputs, outputs and metadata. Needs numpy and onnxruntime.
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


def random_observations(rows: int, seed: int, width: int = 23) -> np.ndarray:
    """`rows` plausible raw observations of `width` values (the 23 of docs/TASK.md)."""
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
    obs[:, 12:15] = rng.uniform(-30, 30, (rows, 3))  # pos_rel_goal_world, m
    obs[:, 15:18] = rng.uniform(-6, 6, (rows, 3))  # omega_body, rad/s
    obs[:, 18] = rng.uniform(-np.pi, np.pi, rows)  # heading_rel_goal, rad
    obs[:, 19:23] = rng.uniform(-1, 1, (rows, 4))  # prev_action
    return obs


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
        width = sess.get_inputs()[0].shape[1]
        width = 23  # a wrong width is reported below
        obs = random_observations(rows, seed, width)
        csv = tmp / "obs.csv"
        np.savetxt(csv, obs, delimiter=",", fmt="%.9g", header=",".join(f"o{i}" for i in range(width)), comments="")
        run([aerodash, "act", "--policy", policy, "--obs", csv, "--out", tmp / "nn.csv"])
        # tract only in a binary built with the `tract` feature.
        has_tract = run([aerodash, "act", "--policy", model, "--obs", csv, "--out", tmp / "tract.csv"],
                        may_fail_with="--features tract") is not None
        # Compare with what aerodash read (the CSV's decimal values), not the unrounded array.
        obs = np.loadtxt(csv, delimiter=",", skiprows=1, dtype=np.float32).reshape(-1, width)

        inputs = [(i.name, i.shape) for i in sess.get_inputs()]
        outputs = [o.name for o in sess.get_outputs()]
        failures = []
        if [n for n, _ in inputs] != ["obs"] or inputs[0][1][1] != 23 or isinstance(inputs[0][1][0], int):
            failures.append(f"inputs {inputs}: expected obs [batch, 23] with a symbolic batch")
        if outputs != ["action", "action_normalised"]:
            failures.append(f"outputs {outputs}: expected action, action_normalised")
        meta = sess.get_modelmeta().custom_metadata_map
        for key in ["aerodash.obs_layout", "aerodash.action_layout", "aerodash.vehicle", "aerodash.action_map",
                    "aerodash_bundle"]:
            if key not in meta:
                failures.append(f"metadata {key} missing")
            else:
                json.loads(meta[key])
        if "aerodash.obs_frame" not in meta:
            failures.append("metadata aerodash.obs_frame missing")
        action, normalised = sess.run(None, {"obs": obs})
        if np.abs(normalised).max() > 1:
            failures.append("action_normalised leaves [-1, 1]")
        diffs = {}
        tol = TOLERANCE_COMPRESSED if b"obs_asinh_scale" in model.read_bytes() else TOLERANCE
        for name in ["nn", "tract"] if has_tract else ["nn"]:
            theirs = read_actions(tmp / f"{name}.csv")
            diffs[name] = float(np.abs(theirs - action.astype(np.float64)).max())
            if not diffs[name] <= tol:
                failures.append(f"onnxruntime vs aerodash act ({name}): max |diff| {diffs[name]:.3e} > {tol}")
        print(
            f"check_onnx: {policy}: onnxruntime {ort.__version__}, {len(obs)} observations of {width}: max |diff| vs nn "
            f"forward pass {diffs['nn']:.2e}, vs tract "
            + (f"{diffs['tract']:.2e}" if has_tract else "(not built in)") + f" (tolerance {tol})"
        )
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
