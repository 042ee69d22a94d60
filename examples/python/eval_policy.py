#!/usr/bin/env python3
"""The shipped policy `policies/s2s` flown from Python in the vector environment.

The environment is configured as the policy was trained (its `config.resolved.toml`: vehicle
a300-km-as-kappa, half the starts moving at up to 3 m/s, start headings in ±π, mass and inertia
randomised by ±30 %) with the curriculum off, so every start is drawn within ±20 m of the goal per
axis, and goal headings drawn in ±π: the full task distribution of `aerodash eval --random`. Each environment flies one 5 s episode; the figures are the environment's
own metrics (as `aerodash train` writes them): the share of episodes that ended within 1 m of the
goal, the share that left the box, the RMS final error. `aerodash eval` is the full evaluation
(arrival, hold and heading tests, time ratio to the PMM); this is its quick Python cousin.

Usage: python3 examples/python/eval_policy.py [--policy policies/s2s] [--num-envs 100] [--seed 1]
"""

import argparse
import math
import pathlib

import gymnasium as gym

import aerodash

ROOT = pathlib.Path(__file__).resolve().parents[2]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--policy", default=str(ROOT / "policies/s2s"))
    ap.add_argument("--num-envs", type=int, default=100)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    policy = aerodash.Policy.load(args.policy)
    config = pathlib.Path(args.policy) / "config.resolved.toml"
    env = gym.make_vec(aerodash.ENV_ID, num_envs=args.num_envs, config=str(config),
                       overrides={"task.curriculum.enabled": False, "task.start.goal_heading_range_rad": math.pi})
    obs, _ = env.reset(seed=args.seed)
    ended = 0
    while ended < args.num_envs:
        obs, reward, terminated, truncated, info = env.step(policy.action(obs))
        ended += int(info["_final_obs"].sum())
    m = env.take_metrics()
    print(f"{args.policy}: {int(m['episodes_ended'])} episodes from ±{m['start_range_m']:g} m starts: "
          f"{100 * m['final_within_1m_frac']:.1f} % ended within 1 m of the goal, "
          f"{100 * m['terminated_frac']:.1f} % left the box, final error RMS {m['final_err_rmse_m']:.3f} m")


if __name__ == "__main__":
    main()
