#!/usr/bin/env python3
"""The Python vector environment against `aerodash bench env`, on one machine, in one command.

Python side: `gymnasium.make_vec("aerodash/StateToState-v0", num_envs=256)` (the native vector
environment, stepped in Rust with the GIL released), stepped with one fixed action batch (uniform in
[-0.3, 0.3], the range `bench env` draws from), timed around `env.step` as a Python user sees it:
the call, the copy into the preallocated numpy arrays and the info dict. Rust side: `aerodash bench
env --json` (500 environments, fresh random actions every step, 2 threads). Both use the same
config (`configs/default.toml` unless --config) and the same thread count (one per core). Each
figure is the median of --reps repetitions of --steps steps after a warm-up; the ratio is Python's
env steps/s over the Rust figure at the same thread count.

Usage: python3 benchmarks/python_env.py [--aerodash target/release/aerodash] [--rounds 3]
Needs `pip install ./crates/python` (release build, as the README's command gives) and
`cargo build --release -p aerodash`.
"""

import argparse
import json
import os
import pathlib
import statistics
import subprocess
import time

import gymnasium as gym
import numpy as np

import aerodash

ROOT = pathlib.Path(__file__).resolve().parent.parent


def python_rate(num_envs: int, config: str, reps: int, steps: int) -> float:
    env = gym.make_vec(aerodash.ENV_ID, num_envs=num_envs, config=config)
    env.reset(seed=1)
    actions = np.random.default_rng(0).uniform(-0.3, 0.3, (num_envs, aerodash.ACT_DIM)).astype(np.float32)
    for _ in range(steps // 4):
        env.step(actions)
    rates = []
    for _ in range(reps):
        t0 = time.perf_counter()
        for _ in range(steps):
            env.step(actions)
        rates.append(num_envs * steps / (time.perf_counter() - t0))
    return statistics.median(rates)


def rust_rate(aerodash_bin: str, config: str) -> float:
    out = subprocess.run([aerodash_bin, "--config", config, "bench", "env", "--json"],
                         check=True, capture_output=True, text=True).stdout
    return json.loads(out)["env_steps_per_s"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--aerodash", default=str(ROOT / "target/release/aerodash"), help="the aerodash binary")
    ap.add_argument("--config", default=str(ROOT / "configs/default.toml"), help="config of both sides")
    ap.add_argument("--num-envs", type=int, default=256)
    ap.add_argument("--reps", type=int, default=7)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--rounds", type=int, default=3, help="Python and Rust measured alternately, this often")
    args = ap.parse_args()
    py, rs = [], []
    for r in range(args.rounds):
        py.append(python_rate(args.num_envs, args.config, args.reps, args.steps))
        rs.append(rust_rate(args.aerodash, args.config))
        print(f"round {r + 1}: python {py[-1] / 1e3:.1f} k env steps/s ({args.num_envs} envs), "
              f"aerodash bench env {rs[-1] / 1e3:.1f} k/s (500 envs)", flush=True)
    p, q = statistics.median(py), statistics.median(rs)
    print(json.dumps({"python_env_steps_per_s": round(p), "bench_env_steps_per_s": round(q),
                      "ratio": round(p / q, 3), "num_envs": args.num_envs, "cores": os.cpu_count()}))


if __name__ == "__main__":
    main()
