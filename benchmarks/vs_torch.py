#!/usr/bin/env python3
"""Aerodash against PyTorch on the same machine, in one command: runs `ppo_torch.py` and
`aerodash bench ppo --json` back to back at the same thread count and prints Aerodash/PyTorch
ratios of the PPO update (minibatch 4 096 / 16 384 / 65 536, sample·epochs/s) and of the rollout
forward pass (500 observations: normalise + actor + critic, calls/s).

Usage (from the repository root, after `cargo build --release -p aerodash`):

    bash benchmarks/torch_cpu_venv.sh target/torch-venv     # once: CPU PyTorch, no CUDA packages
    python3 benchmarks/vs_torch.py --python target/torch-venv/bin/python [--threads 2] [--rounds 1]

With --rounds N the pair runs N times in alternation (PyTorch, then Aerodash) and the median
ratio over rounds is printed as well; --json prints every figure and ratio as one JSON object.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
SIZES = (4096, 16384, 65536)


def run_json(cmd):
    out = subprocess.run(cmd, check=True, stdout=subprocess.PIPE, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--python", default=sys.executable, help="interpreter with torch")
    ap.add_argument("--aerodash", default=os.path.join(HERE, "..", "target", "release", "aerodash"))
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--reps", type=int, default=7, help="repetitions inside each benchmark")
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    t = a.threads
    pairs = [(f"update_mb{m}", f"torch_update_mb{m}_t{t}_samples_per_s", f"ppo_update_mb{m}_t{t}_samples_per_s")
             for m in SIZES]
    pairs.append(("forward_batch500", f"torch_forward_batch500_t{t}_per_s", f"policy_forward_batch500_t{t}_per_s"))
    rounds = []
    for r in range(a.rounds):
        torch_fig = run_json([a.python, os.path.join(HERE, "ppo_torch.py"), "--threads", str(t),
                              "--reps", str(a.reps), "--json"])
        rust_fig = run_json([a.aerodash, "--threads", str(t), "bench", "ppo", "--json"])
        rounds.append({name: (torch_fig[tk], rust_fig[rk]) for name, tk, rk in pairs})
        rounds[-1]["torch"] = torch_fig["torch"]
        if not a.json:
            print(f"round {r + 1}: {'figure':<18} {'PyTorch':>12} {'Aerodash':>12} {'ratio':>7}")
            for name, _, _ in pairs:
                p, q = rounds[-1][name]
                print(f"         {name:<18} {p:>12.1f} {q:>12.1f} {q / p:>6.2f}x")
    med = {name: statistics.median(rd[name][1] / rd[name][0] for rd in rounds) for name, _, _ in pairs}
    if a.json:
        print(json.dumps({"threads": t, "torch": rounds[0]["torch"], "rounds": rounds, "median_ratio": med}))
    else:
        print(f"PyTorch {rounds[0]['torch']}, {t} threads; Aerodash/PyTorch, median over {len(rounds)} round(s):")
        for name, v in med.items():
            unit = "calls/s" if name.startswith("forward") else "sample·epochs/s"
            print(f"  {name:<18} {v:6.2f}x  ({unit})")


if __name__ == "__main__":
    main()
