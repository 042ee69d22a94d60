#!/usr/bin/env bash
# Copies a training run's small artefacts into a policy directory and evaluates it there:
#   scripts/ship_policy.sh RUN_DIR POLICY_DIR [EVAL_TASKS] [SEED]
# Copies policy.safetensors, checkpoint.safetensors (for --resume), config.resolved.toml,
# metrics.csv and curves.png, and amendments.log and learning_curve.csv/.png where the run has them,
# then writes POLICY_DIR/eval.json with
#   aerodash eval --controller policy --random EVAL_TASKS --range 20 --seed SEED --randomize-dynamics
# (the measurement every shipped policy README quotes; default 1000 tasks, seed 1).
set -euo pipefail
run=${1:?run directory}; dest=${2:?policy directory}; n=${3:-1000}; seed=${4:-1}
bin=${AERODASH:-target/release/aerodash}
mkdir -p "$dest"
for f in policy.safetensors checkpoint.safetensors config.resolved.toml metrics.csv curves.png; do
  cp "$run/$f" "$dest/$f"
done
# The run's amendments (`train --resume --set`) and its learning curve (`aerodash curve`), if any.
for f in amendments.log learning_curve.csv learning_curve.png; do
  if [ -f "$run/$f" ]; then cp "$run/$f" "$dest/$f"; fi
done
"$bin" eval --controller policy --policy "$dest" --random "$n" --range 20 --seed "$seed" \
  --randomize-dynamics --out "$dest/eval.json"
