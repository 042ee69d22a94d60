#!/usr/bin/env python3
"""Stable-Baselines3 PPO on the native vector environment (stepped in Rust), through `aerodash.sb3`.

A short run by default (CI runs it at this size); raise --steps and --num-envs for real training
(the Rust trainer, `aerodash train`, is the fast path: its PPO update is hand-written for the CPU).

Usage: python3 examples/python/sb3_ppo.py [--steps 4096] [--num-envs 16] [--seed 1]
Needs `pip install ./crates/python stable-baselines3`.
"""

import argparse

import gymnasium as gym
import numpy as np
from stable_baselines3 import PPO

import aerodash
from aerodash.sb3 import Sb3VecEnv


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=4096, help="environment steps to train for")
    ap.add_argument("--num-envs", type=int, default=16)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    # The default task: the training run's (configs/default.toml), the curriculum starting at ±1 m.
    env = Sb3VecEnv(gym.make_vec(aerodash.ENV_ID, num_envs=args.num_envs))
    rollout = max(16, args.steps // (2 * args.num_envs))
    model = PPO("MlpPolicy", env, n_steps=rollout, batch_size=min(256, rollout * args.num_envs),
                n_epochs=2, seed=args.seed, device="cpu", verbose=0)
    model.learn(total_timesteps=args.steps)
    # One deterministic rollout of 100 control steps (1 s) with the trained network.
    env.seed(args.seed)
    obs = env.reset()
    rewards = []
    for _ in range(100):
        action, _ = model.predict(obs, deterministic=True)
        obs, reward, done, info = env.step(action)
        rewards.append(reward)
    print(f"sb3 ppo: trained {model.num_timesteps} steps on {args.num_envs} environments; "
          f"mean reward per step of the deterministic policy over 1 s: {np.mean(rewards):.4f}")


if __name__ == "__main__":
    main()
