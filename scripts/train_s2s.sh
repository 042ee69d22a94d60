#!/usr/bin/env bash
# Reproduces policies/s2s-ppo (tenth and eleventh sessions: three PPO legs in RUN_DIR; its weights are
# leg 3's 112 M-step snapshot, RUN_DIR/snapshots/policy_000112000000.safetensors, chosen on 1000
# eval tasks of seed 2 and confirmed on seeds 1 and 3, policies/s2s-ppo/README.md) and then
# policies/s2s (sixteenth session, the steps after leg 3 below: DAgger from the re-planning NMPC,
# then PPO again in RUN_DIR-imitated; policies/s2s/README.md).
#   scripts/train_s2s.sh [RUN_DIR]        (default runs/s2s; AERODASH=path/to/aerodash to choose the binary)
# About 2 h 05 min on the project's 2-core AMD EPYC VM: an estimate, 120 M steps at the 16.0-16.3 k
# steps/s measured there on two threads (legs 2 and 3 took 1 284 s and 1 305 s; leg 1 5 734 s,
# partly on one thread beside other runs). The Intel VM of earlier sessions ran leg 1 at 24.5 k.
#
# Leg 1 is configs/default.toml for 80 M steps (learning rate 5e-4 -> 2e-5, sigma floor 0.1,
# acceleration penalty K_a = -0.05 instead of the paper's -0.15).
# Legs 2-3 resume it with a lower exploration noise and a low learning rate: the deterministic
# policy's hover offset, and with it the success rate, fell as sigma fell (docs/PPO.md,
# "Fine-tuning legs"). Each `--set` is logged in RUN_DIR/amendments.log. The learning rate of a leg
# is linear from lr_start at step 0 to 2e-5 at its total_env_steps, so lr_start is chosen for the
# rate wanted where the leg starts: 5e-5 at 80 M, 4e-5 at 100 M.
# The results do not depend on --threads (tested), so any thread count gives the same weights.
set -euo pipefail
run=${1:-runs/s2s}
bin=${AERODASH:-target/release/aerodash}
"$bin" train --config configs/default.toml --set ppo.total_env_steps=80000000 --out "$run"
"$bin" --set ppo.total_env_steps=100000000 --set ppo.lr_start=1.7e-4 --set ppo.log_std_min=-3.0 \
  train --resume "$run"
"$bin" --set ppo.total_env_steps=120000000 --set ppo.lr_start=1.4e-4 --set ppo.log_std_min=-3.5 \
  --set ppo.log_std_max=-2.8 train --resume "$run"

# policies/s2s: the 112 M snapshot (policies/s2s-ppo) is taught the re-planning NMPC's commands with
# DAgger (`aerodash imitate`, docs/IMITATION.md; 287 s), its network goes into the 120 M checkpoint
# (scripts/put_actor.py: actor, log_std and normaliser; critic, environments and counters kept), and
# PPO continues at leg 3's noise: to 130 M, then, resumed again with the same settings, to 150 M
# (the schedule of the sixteenth session, which stopped at 130 M to evaluate). Needs python3.
init="$run/ppo_112M"
mkdir -p "$init"
cp "$run/snapshots/policy_000112000000.safetensors" "$init/policy.safetensors"
cp "$run/config.resolved.toml" "$init/config.resolved.toml"
"$bin" imitate --init "$init" --out "$run-imitation"
python3 scripts/put_actor.py "$run" "$run-imitation/policy.safetensors" "$run-imitated"
for total in 130000000 150000000; do
  "$bin" --set ppo.total_env_steps=$total --set ppo.lr_start=1.5e-4 --set ppo.log_std_min=-3.5 \
    --set ppo.log_std_max=-2.8 train --resume "$run-imitated"
done
