#!/usr/bin/env bash
# The PPO-only recipe: the paper's method (PPO with a PMM proxy reward and the start-distance
# curriculum), no imitation and no NMPC anywhere, for a vehicle of your own.
#   scripts/train_ppo.sh [RUN_DIR]     (default runs/ppo; VEHICLE=name picks the sim.vehicle preset,
#                                       AERODASH=path/to/aerodash the binary)
# One run of 80 M environment steps from configs/default.toml (its PPO settings, curriculum and
# K_a = −0.05), then the learning curve of every snapshot (RUN_DIR/learning_curve.csv and .png:
# success and time ratio of the deterministic policy on 1000 full-distribution tasks of seed 3).
# The weights are RUN_DIR/policy.safetensors at 80 M; policies/s2s-ppo is this recipe on the
# preset a300-km-as-kappa (1 h 11 min on a 2-core AMD EPYC VM).
#
# Two settings differ from configs/default.toml, the two that came out ahead at matched steps in
# docs/PPO.md ("PPO alone: levers measured at matched steps"): gae_lambda 0.99, and the PMM proxy
# in its Markov form, minus 5 per second of PMM time to go from the state to the goal at rest
# (task.reward.k_pmm_time_to_go), in place of the paper's tracking of the PMM reference in time
# (k_pmm_pos, k_pmm_vel). Every episode starts at rest, and the policy flies moving starts all the
# same (policies/s2s-ppo/README.md); with the time to go, moving starts from step 0 trained as
# well at 10 M steps (same table), where the tracking terms forgot how to reach the goal.
# Ctrl-C stops the training with a checkpoint, and the curve of the snapshots so far follows.
# Interrupted (Ctrl-C, a lost machine)? Run the same command again: the run continues from
# RUN_DIR's last checkpoint (environments, curriculum and learning-rate schedule included, bit for
# bit) and the learning curve only evaluates new snapshots.
# The results do not depend on --threads (tested), so any thread count gives the same weights.
set -euo pipefail
run=${1:-runs/ppo}
bin=${AERODASH:-target/release/aerodash}
vehicle=${VEHICLE:-a300-km-as-kappa}

if [ -f "$run/checkpoint.safetensors" ]; then
  "$bin" train --resume "$run"
elif [ -e "$run" ]; then
  echo "$run holds no checkpoint to continue from: remove it or choose another RUN_DIR" >&2
  exit 1
else
  "$bin" train --config configs/default.toml --set ppo.total_env_steps=80000000 --set "sim.vehicle=\"$vehicle\"" \
    --set ppo.gae_lambda=0.99 --set task.reward.k_pmm_pos=0 --set task.reward.k_pmm_vel=0 \
    --set task.reward.k_pmm_time_to_go=-5 --out "$run"
fi
"$bin" curve --run "$run"
