#!/usr/bin/env python3
"""Puts a policy file's network into a PPO run's checkpoint, to fine-tune it with PPO.

    python3 scripts/put_actor.py SRC_RUN POLICY_FILE DST_RUN [--keep-log-std]

Reads SRC_RUN/checkpoint.safetensors (an `aerodash train` checkpoint) and POLICY_FILE (a
`policy.safetensors`, e.g. the output of `aerodash imitate` started from that run's policy), and
writes DST_RUN/checkpoint.safetensors and DST_RUN/config.resolved.toml, so that
`aerodash train --resume DST_RUN` continues the run with the policy file's actor. What changes:
- `actor` (the flat f32 parameter vector: per layer the `in × out` weights, row-major, then the
  biases; `nn::Mlp`'s layout) becomes the policy file's `actor.{l}.weight` and `actor.{l}.bias`;
- the observation normaliser's mean and variance become the policy file's (`aerodash imitate`
  keeps its initial policy's normaliser, which is a snapshot of this run's: they differ by well
  under 1 %, and the critic was trained on this run's);
- `log_std` becomes the policy file's unless --keep-log-std;
- with --count, the normaliser's sample count too (else the run's count is kept).
A line saying so is appended to DST_RUN/amendments.log (beside the trainer's `--set` lines).
The critic, the Adam moments (their second moments are the gradients' scale, which does not
change with the weights), the environments, the curriculum and the counters are kept.
Why a script: a one-off step (sixteenth session) on `ppo::trainer`'s checkpoint format. No numpy.
"""
import argparse
import array
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from safetensors_io import read, write_run  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("src")
    ap.add_argument("policy")
    ap.add_argument("dst")
    ap.add_argument("--keep-log-std", action="store_true", help="keep the run's log_std")
    ap.add_argument("--count", action="store_true",
                    help="also take the normaliser's sample count from the policy file (for a young run, "
                         "whose small count would let the first rollouts move the normaliser the network "
                         "was fitted with)")
    a = ap.parse_args()
    tensors, meta = read(os.path.join(a.src, "checkpoint.safetensors"))
    pol, pmeta = read(a.policy)
    head = json.loads(pmeta["aerodash_policy"])
    layers = len(head["sizes"]) - 1
    flat = b"".join(pol[f"actor.{l}.weight"][2] + pol[f"actor.{l}.bias"][2] for l in range(layers))
    dtype, shape, old = tensors["actor"]
    if len(flat) != len(old):
        sys.exit(f"{a.policy}: {len(flat) // 4} actor parameters, the checkpoint has {len(old) // 4}")
    tensors["actor"] = (dtype, shape, flat)
    for src, dst in (("obs_mean", "obs_norm.mean"), ("obs_var", "obs_norm.var")):
        if len(pol[src][2]) != len(tensors[dst][2]):
            sys.exit(f"{a.policy}: {src} has another width than the checkpoint's {dst}")
        tensors[dst] = (tensors[dst][0], tensors[dst][1], pol[src][2])
    if a.count:
        sc = array.array("d")
        sc.frombytes(tensors["scalars"][2])  # [obs_norm.count, wall_time_s] (ppo::trainer)
        pc = array.array("d")
        pc.frombytes(pol["obs_count"][2])
        sc[0] = pc[0]
        tensors["scalars"] = (tensors["scalars"][0], tensors["scalars"][1], sc.tobytes())
    if not a.keep_log_std:
        tensors["log_std"] = (tensors["log_std"][0], tensors["log_std"][1], pol["log_std"][2])
    write_run(a.src, a.dst, tensors, meta, meta["config_toml"])
    counters = array.array("Q")
    counters.frombytes(tensors["counters"][2])
    what = "actor" + ("" if a.keep_log_std else " and log_std")
    norm = "normaliser and its count too" if a.count else "normaliser too"
    with open(os.path.join(a.dst, "amendments.log"), "a") as f:
        f.write(f"iteration {counters[0]}, env_steps {counters[1]}: {what} from {a.policy} "
                f"(scripts/put_actor.py; {norm})\n")
    ls = array.array("f")
    ls.frombytes(tensors["log_std"][2])
    print(f"{a.dst}: actor from {a.policy} ({len(flat) // 4} parameters), log_std {[round(x, 3) for x in ls]}")


if __name__ == "__main__":
    main()
