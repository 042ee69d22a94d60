#!/usr/bin/env python3
"""Turns a run trained on the 23 observations into one that observes the integral too (26).

    python3 scripts/add_obs_integral.py SRC_RUN DST_RUN [--radius 1.0] [--limit 0.5] [--heading-frame] [--var 0.333]

Reads SRC_RUN/checkpoint.safetensors (an `aerodash train` checkpoint of the quadrotor task with
`task.obs_integral` off) and writes DST_RUN/checkpoint.safetensors and DST_RUN/config.resolved.toml
with `[task.obs_integral]` on (docs/TASK.md, "Integral of the position error"), so that
`aerodash train --resume DST_RUN` continues the run with the three new inputs. What changes:
- the first layer of the actor and of the critic gets three input rows of zeros (weights are stored
  `in × out`, row-major, so the rows go right after the first 23 × width values), and so do the
  Adam moments of those layers: the networks compute exactly what they computed before, and the
  gradient can grow the new weights from zero;
- the observation normaliser gets mean 0 and variance `--var` for the new inputs (default 1/3, the
  variance of a value uniform in [−1, 1]; its shared count is tens of millions, so later samples
  barely move that value: it acts as a fixed scale);
- the stored current observations (one row per environment) get three zeros, which is what the
  environments' integrals are (0: the saved environment state has none, and loads as 0);
- `nn.obs_asinh_scale` (when set) gets three zeros, in the metadata and in the config.
Why a script and not a subcommand: it is a one-off step of one experiment (fifteenth session);
the checkpoint format it edits is `ppo::trainer`'s (flat f32 parameter vectors, safetensors).
No numpy needed.
"""
import argparse
import array
import json
import os
import re
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from safetensors_io import read, write_run  # noqa: E402

ADD = 3
OBS = 23


def widen_first_layer(data, width, obs=OBS):
    """Flat f32 MLP parameters: inserts ADD zero rows after the first `obs` rows of layer 0."""
    a = array.array("f")
    a.frombytes(data)
    cut = obs * width
    out = a[:cut] + array.array("f", [0.0] * (ADD * width)) + a[cut:]
    return out.tobytes()


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("src")
    ap.add_argument("dst")
    ap.add_argument("--radius", type=float, default=1.0, help="task.obs_integral.radius_m [m]")
    ap.add_argument("--limit", type=float, default=0.5, help="task.obs_integral.limit_m_s [m·s]")
    ap.add_argument("--heading-frame", action="store_true", help="task.obs_integral.heading_frame = true")
    ap.add_argument("--var", type=float, default=1.0 / 3.0, help="normaliser variance of the new inputs")
    a = ap.parse_args()
    if not (a.radius > 0 and a.limit > 0 and a.var > 0):
        sys.exit("--radius, --limit and --var must be > 0")
    tensors, meta = read(os.path.join(a.src, "checkpoint.safetensors"))
    nn_cfg = json.loads(meta["nn_config"])
    toml = meta["config_toml"]
    if "[task.obs_integral]" in toml and re.search(r"\[task\.obs_integral\]\s*radius_m = [1-9]", toml):
        sys.exit(f"{a.src}: task.obs_integral is already on")
    mean = tensors["obs_norm.mean"]
    if mean[1] != [OBS]:
        sys.exit(f"{a.src}: the normaliser has {mean[1]} inputs, expected [{OBS}]")
    n_envs = len(array.array("f", tensors["obs"][2])) // OBS
    for net, hidden in (("actor", nn_cfg["actor_hidden"]), ("critic", nn_cfg["critic_hidden"])):
        w = hidden[0]
        for key in (net, f"adam_{net}.m", f"adam_{net}.v"):
            dtype, shape, data = tensors[key]
            tensors[key] = (dtype, [shape[0] + ADD * w], widen_first_layer(data, w))
    m = array.array("d")
    m.frombytes(mean[2])
    tensors["obs_norm.mean"] = ("F64", [OBS + ADD], (m + array.array("d", [0.0] * ADD)).tobytes())
    v = array.array("d")
    v.frombytes(tensors["obs_norm.var"][2])
    tensors["obs_norm.var"] = ("F64", [OBS + ADD], (v + array.array("d", [a.var] * ADD)).tobytes())
    o = array.array("f")
    o.frombytes(tensors["obs"][2])
    rows = [o[i * OBS:(i + 1) * OBS] + array.array("f", [0.0] * ADD) for i in range(n_envs)]
    tensors["obs"] = ("F32", [n_envs * (OBS + ADD)], b"".join(r.tobytes() for r in rows))
    if nn_cfg.get("obs_asinh_scale"):
        nn_cfg["obs_asinh_scale"] = nn_cfg["obs_asinh_scale"] + [0.0] * ADD
        scale = ", ".join(repr(float(x)) for x in nn_cfg["obs_asinh_scale"])
        toml, k = re.subn(r"obs_asinh_scale = \[[^\]]*\]", f"obs_asinh_scale = [{scale}]", toml)
        if k != 1:
            sys.exit("config_toml: no single nn.obs_asinh_scale to extend")
    if nn_cfg.get("obs_std_min"):
        sys.exit("nn.obs_std_min is set: not handled by this script")
    meta["nn_config"] = json.dumps(nn_cfg, separators=(",", ":"))
    hf = "true" if a.heading_frame else "false"
    table = f"[task.obs_integral]\nradius_m = {a.radius!r}\nlimit_m_s = {a.limit!r}\nheading_frame = {hf}\n\n"
    if "[task.obs_integral]" in toml:
        toml = re.sub(r"\[task\.obs_integral\]\n(?:[a-z_]+ = [^\n]*\n)*\n?", table, toml)
    else:
        toml, k = re.subn(r"(?m)^\[task\.reward\]$", table + "[task.reward]", toml)
        if k != 1:
            sys.exit("config_toml: no [task.reward] table to insert before")
    meta["config_toml"] = toml
    write_run(a.src, a.dst, tensors, meta, toml)
    print(f"{a.dst}: {n_envs} environments, 23 → 26 inputs (radius {a.radius} m, limit {a.limit} m·s)")


if __name__ == "__main__":
    main()
