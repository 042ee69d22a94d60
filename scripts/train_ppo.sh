#!/usr/bin/env bash
# The PPO-only recipe: the paper's method (PPO with the PMM proxy reward and the start-distance
# curriculum), no imitation and no NMPC anywhere, for a vehicle of your own.
#   scripts/train_ppo.sh [RUN_DIR]     (default runs/ppo; VEHICLE=name picks the sim.vehicle preset,
#                                       AERODASH=path/to/aerodash the binary)
# Four legs in RUN_DIR, 140 M environment steps in all, then the learning curve of every snapshot
# (RUN_DIR/learning_curve.csv and .png: success and time ratio of the deterministic policy on 1000
# full-distribution tasks of seed 3). Evaluate the snapshot you pick on seeds 1 and 2.
#
# Leg 1 is configs/default.toml with gae_lambda 0.99, the lever that came out ahead at matched
# steps in docs/PPO.md ("PPO alone: levers measured at matched steps"). It starts every episode
# at rest: moving starts from step 0 made every run
# forget how to reach the goal (same table). Legs 2 and 3 lower the exploration noise as the
# policies/s2s-ppo recipe does (docs/PPO.md, "Fine-tuning legs"); leg 4 adds the moving starts
# of the full task. Each `--set` of a resume is logged in RUN_DIR/amendments.log and starts a new
# leg of the learning-rate schedule (ppo.lr_start at the resume, ppo.lr_end at its
# ppo.total_env_steps).
# The results do not depend on --threads (tested), so any thread count gives the same weights.
set -euo pipefail
run=${1:-runs/ppo}
bin=${AERODASH:-target/release/aerodash}
vehicle=${VEHICLE:-a300-km-as-kappa}
"$bin" train --config configs/default.toml --set ppo.total_env_steps=80000000 --set "sim.vehicle=\"$vehicle\"" \
  --set ppo.gae_lambda=0.99 --out "$run"
"$bin" --set ppo.total_env_steps=100000000 --set ppo.lr_start=5e-5 --set ppo.log_std_min=-3.0 \
  train --resume "$run"
"$bin" --set ppo.total_env_steps=120000000 --set ppo.lr_start=4e-5 --set ppo.log_std_min=-3.5 \
  --set ppo.log_std_max=-2.8 train --resume "$run"
"$bin" --set ppo.total_env_steps=140000000 --set ppo.lr_start=3e-5 \
  --set task.start.moving_share=0.5 --set task.start.speed_max_mps=3.0 train --resume "$run"
"$bin" curve --run "$run"
