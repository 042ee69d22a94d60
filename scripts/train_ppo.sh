#!/usr/bin/env bash
# The PPO-only recipe: the paper's method (PPO with the PMM proxy reward and the start-distance
# curriculum), no imitation and no NMPC anywhere, for a vehicle of your own.
#   scripts/train_ppo.sh [RUN_DIR]     (default runs/ppo; VEHICLE=name picks the sim.vehicle preset,
#                                       AERODASH=path/to/aerodash the binary)
# Four legs in RUN_DIR, 140 M environment steps in all, then the learning curve of every snapshot
# (RUN_DIR/learning_curve.csv and .png: success and time ratio of the deterministic policy on 1000
# full-distribution tasks of seed 3). Evaluate the snapshot you pick on seeds 1 and 2.
#
# Leg 1 is configs/default.toml with two changes that came out ahead at matched steps in
# docs/PPO.md ("PPO alone: levers measured at matched steps"): gae_lambda 0.99, and the PMM proxy
# in its Markov form, minus 5 per second of PMM time to go from the state to the goal at rest
# (task.reward.k_pmm_time_to_go), in place of the paper's tracking of the PMM reference in time
# (k_pmm_pos, k_pmm_vel). It starts every episode at rest: moving starts from step 0 made every
# run forget how to reach the goal (same table). Legs 2 and 3 lower the exploration noise as the
# policies/s2s-ppo recipe does (docs/PPO.md, "Fine-tuning legs"); leg 4 adds the moving starts
# of the full task. Each `--set` of a resume is logged in RUN_DIR/amendments.log and starts a new
# leg of the learning-rate schedule (ppo.lr_start at the resume, ppo.lr_end at its
# ppo.total_env_steps).
# Interrupted (Ctrl-C, a lost machine)? Run the same command again: legs already done are skipped,
# the interrupted leg continues from RUN_DIR's last checkpoint (environments, curriculum and
# learning-rate schedule included) and the learning curve only evaluates new snapshots.
# The results do not depend on --threads (tested), so any thread count gives the same weights.
set -euo pipefail
run=${1:-runs/ppo}
bin=${AERODASH:-target/release/aerodash}
vehicle=${VEHICLE:-a300-km-as-kappa}

# leg TOTAL_ENV_STEPS KEY=VALUE...: trains RUN_DIR to TOTAL_ENV_STEPS with these settings. The leg
# a run is in is the ppo.total_env_steps of its config.resolved.toml (each leg's --set rewrites it).
leg() {
  local total=$1 sets=() cur
  shift
  for s in "$@"; do sets+=(--set "$s"); done
  if [ ! -e "$run" ]; then
    "$bin" train --config configs/default.toml --set "ppo.total_env_steps=$total" "${sets[@]}" --out "$run"
    return
  fi
  if [ ! -f "$run/checkpoint.safetensors" ]; then
    echo "$run holds no checkpoint to continue from: remove it or choose another RUN_DIR" >&2
    exit 1
  fi
  cur=$(awk -F' *= *' '$1 == "total_env_steps" { print $2; exit }' "$run/config.resolved.toml")
  if [ "$cur" -lt "$total" ]; then
    "$bin" --set "ppo.total_env_steps=$total" "${sets[@]}" train --resume "$run"
  elif [ "$cur" -eq "$total" ]; then
    "$bin" train --resume "$run"
  fi # a later leg has begun: this one is done
}

leg 80000000 "sim.vehicle=\"$vehicle\"" ppo.gae_lambda=0.99 task.reward.k_pmm_pos=0 task.reward.k_pmm_vel=0 \
  task.reward.k_pmm_time_to_go=-5
leg 100000000 ppo.lr_start=5e-5 ppo.log_std_min=-3.0
leg 120000000 ppo.lr_start=4e-5 ppo.log_std_min=-3.5 ppo.log_std_max=-2.8
leg 140000000 ppo.lr_start=3e-5 task.start.moving_share=0.5 task.start.speed_max_mps=3.0
"$bin" curve --run "$run"
