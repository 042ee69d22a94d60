#!/usr/bin/env python3
"""RLlib PPO on the registered environment `aerodash/StateToState-v0`.

RLlib's env runners vectorise the single environment themselves (gymnasium's sync vector env:
RLlib 2.x expects next-step auto-reset, not the native vector env's same-step mode), so the
environment is registered with Ray through a creator that makes `gymnasium.make(aerodash.ENV_ID,
...)` from the `env_config` (`config`: a TOML file on every node, `overrides`: `--set` items). With
`--env-runners 0` sampling runs in the driver; with N > 0 in N Ray actors, on a cluster as on a
laptop (`--address` or `RAY_ADDRESS`; every node needs `pip install ./crates/python` and
ray[rllib], docs/PYTHON.md).

Usage: python3 examples/python/ray_rllib_ppo.py [--iterations 2] [--env-runners 0]
       [--envs-per-runner 8] [--set key=value ...] [--address auto]
Needs `pip install "ray[rllib]" torch`.
"""

import argparse
import math
import os

import gymnasium as gym
import ray
from ray.rllib.algorithms.ppo import PPOConfig
from ray.tune.registry import register_env

import aerodash


def make_env(env_config: dict) -> gym.Env:
    """The registered environment with the `config` file and `overrides` of `env_config`."""
    return gym.make(aerodash.ENV_ID, config=env_config.get("config"), overrides=list(env_config.get("overrides", [])))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--iterations", type=int, default=2)
    ap.add_argument("--env-runners", type=int, default=0, help="Ray actors sampling (0: in the driver)")
    ap.add_argument("--envs-per-runner", type=int, default=8)
    ap.add_argument("--batch", type=int, default=1024, help="train batch size per learner [env steps]")
    ap.add_argument("--config", default=None, help="a TOML config on every node (default: configs/default.toml)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="an override, as aerodash's --set")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--address", default=None, help="Ray cluster address (default: RAY_ADDRESS, else local)")
    args = ap.parse_args()
    ray.init(address=args.address or os.environ.get("RAY_ADDRESS"), include_dashboard=False)
    register_env("aerodash-state-to-state", make_env)
    config = (
        PPOConfig()
        .environment("aerodash-state-to-state", env_config={"config": args.config, "overrides": args.set})
        .env_runners(num_env_runners=args.env_runners, num_envs_per_env_runner=args.envs_per_runner)
        .training(train_batch_size_per_learner=args.batch, minibatch_size=min(256, args.batch), num_epochs=2)
        .debugging(seed=args.seed)
    )
    algo = config.build_algo()
    for i in range(args.iterations):
        result = algo.train()
        runners = result.get("env_runners", {})
        ret = runners.get("episode_return_mean", math.nan)
        steps = result.get("num_env_steps_sampled_lifetime", runners.get("num_env_steps_sampled_lifetime", 0))
        print(f"rllib ppo iteration {i + 1}: {int(steps)} env steps sampled, mean episode return {ret:.3f}")
    algo.stop()
    ray.shutdown()


if __name__ == "__main__":
    main()
