#!/usr/bin/env bash
# The training recipe of policies/s2s/stage1 (three PPO legs in RUN_DIR; its weights are leg 3's
# 112 M-step snapshot, RUN_DIR/snapshots/policy_000112000000.safetensors, chosen on 1000 eval tasks
# of seed 2 and confirmed on seeds 1 and 3, policies/s2s/stage1/README.md) and then of policies/s2s
# (the steps after leg 3 below: DAgger from the re-planning NMPC, then PPO again in RUN_DIR-imitated,
# then PPO with gae_lambda 0.99 in RUN_DIR-l99, then PPO with near-vertical starts in RUN_DIR-vertical;
# policies/s2s/README.md).
#   scripts/train_s2s.sh [RUN_DIR]        (default runs/s2s; AERODASH=path/to/aerodash to choose the binary)
# About 2 h 05 min on a 2-core AMD EPYC VM: an estimate, 120 M steps at the 16.0-16.3 k steps/s
# measured there on two threads (legs 2 and 3 took 1 284 s and 1 305 s); a 2-core Intel VM with
# AVX-512 ran leg 1 at 24.5 k steps/s.
#
# Leg 1 is configs/default.toml for 80 M steps (learning rate 5e-4 -> 2e-5, sigma floor 0.1,
# acceleration penalty K_a = -0.05 instead of the paper's -0.15).
# Legs 2-3 resume it with a lower exploration noise and a low learning rate: the deterministic
# policy's hover offset, and with it the success rate, fell as sigma fell (docs/PPO.md,
# "Fine-tuning legs"). Each `--set` is logged in RUN_DIR/amendments.log. A resume with `--set`
# starts a new leg of the learning-rate schedule: linear from ppo.lr_start at the step where it is
# resumed to ppo.lr_end (2e-5) at its ppo.total_env_steps, so each leg states the rate at its
# start: 5e-5 at 80 M, 4e-5 at 100 M, 3e-5 at 120 M.
# The shipped weights were trained with a schedule that was linear from lr_start at step 0 instead
# (lr_start 1.7e-4, 1.4e-4 and 1.5e-4, which gave those rates at the legs' starts), and stage 3 ran
# as two legs, 120 -> 130 M and 130 -> 150 M, each from 1.5e-4 at step 0. This script reproduces
# the recipe's schedule up to that change (one stage-3 leg, 3e-5 at 120 M -> 2e-5 at 150 M), not
# the shipped weights bit for bit.
# The shipped policies were trained on the vehicle preset a300-km-as-kappa (the a300 with
# kappa = 0.012 m, docs/SIM.md); VEHICLE chooses another, e.g. VEHICLE=a300 for the MRS a300.
# The imitation flies the full task distribution of [eval.random] (the shipped imitation flew the
# paper's: goal heading 0, starts at rest).
# The results do not depend on --threads (tested), so any thread count gives the same weights.
set -euo pipefail
run=${1:-runs/s2s}
bin=${AERODASH:-target/release/aerodash}
vehicle=${VEHICLE:-a300-km-as-kappa}
"$bin" train --config configs/default.toml --set ppo.total_env_steps=80000000 --set "sim.vehicle=\"$vehicle\"" --out "$run"
"$bin" --set ppo.total_env_steps=100000000 --set ppo.lr_start=5e-5 --set ppo.log_std_min=-3.0 \
  train --resume "$run"
"$bin" --set ppo.total_env_steps=120000000 --set ppo.lr_start=4e-5 --set ppo.log_std_min=-3.5 \
  --set ppo.log_std_max=-2.8 train --resume "$run"

# policies/s2s: the 112 M snapshot (policies/s2s/stage1) is taught the re-planning NMPC's commands with
# DAgger (`aerodash imitate`, docs/IMITATION.md; 287 s), and PPO continues a copy of the 120 M run
# in RUN_DIR-imitated with that network (`--init-actor`: actor, log_std and normaliser from the
# imitated policy file; critic, environments, curriculum and counters from the checkpoint) at leg
# 3's noise, to 150 M.
init="$run/ppo_112M"
mkdir -p "$init"
cp "$run/snapshots/policy_000112000000.safetensors" "$init/policy.safetensors"
cp "$run/config.resolved.toml" "$init/config.resolved.toml"
"$bin" imitate --init "$init" --out "$run-imitation"
"$bin" --set ppo.total_env_steps=150000000 --set ppo.lr_start=3e-5 --set ppo.log_std_min=-3.5 \
  --set ppo.log_std_max=-2.8 train --resume "$run" --out "$run-imitated" \
  --init-actor "$run-imitation/policy.safetensors"

# Stage 4: the 144 M snapshot continues a copy of the 150 M run with gae_lambda 0.99 (it holds the
# hover point, docs/PPO.md "What moves the hover point") and half the starts moving, to 160 M; the
# shipped weights are its 160 M snapshot (chosen on 1000 tasks of seed 3, policies/s2s/README.md).
init="$run-imitated-144M"
mkdir -p "$init"
cp "$run-imitated/snapshots/policy_000144000000.safetensors" "$init/policy.safetensors"
"$bin" --set ppo.total_env_steps=160000000 --set ppo.lr_start=3e-5 --set ppo.gae_lambda=0.99 \
  --set ppo.log_std_min=-3.5 --set ppo.log_std_max=-2.8 --set ppo.snapshot_every_iters=40 \
  --set task.start.moving_share=0.5 --set task.start.speed_max_mps=3.0 \
  train --resume "$run-imitated" --out "$run-l99" --init-actor "$init/policy.safetensors"

# Stage 5: a copy of stage 4's run continues with 30 % of the starts mostly vertical from the goal
# (task.start.vertical_share 0.3, docs/TASK.md "Near-vertical starts"), learning rate 3e-5 -> 2e-5
# over a schedule to 181 M, stopped at 175 M; the shipped weights are its 175 M network (chosen on
# 1000 tasks of seed 3, policies/s2s/README.md). The shipped stage 5 started from stage 4's 161 M
# checkpoint.
"$bin" --set task.start.vertical_share=0.3 --set ppo.total_env_steps=181000000 --set ppo.lr_start=3e-5 \
  --set ppo.lr_end=2e-5 --set ppo.snapshot_every_iters=40 \
  train --resume "$run-l99" --out "$run-vertical" --until-steps 175000000
