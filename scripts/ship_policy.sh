#!/usr/bin/env bash
# Copies a training run's small artefacts into a policy directory and evaluates it there:
#   scripts/ship_policy.sh RUN_DIR POLICY_DIR [EVAL_TASKS] [SEED]
# Copies policy.safetensors, checkpoint.safetensors (for --resume), config.resolved.toml,
# metrics.csv, curves.png and amendments.log (if any), then writes POLICY_DIR/eval.json with
#   aerodash eval --controller policy --random EVAL_TASKS --range 20 --seed SEED --randomize-dynamics
# (the measurement every shipped policy README quotes; default 1000 tasks, seed 1).
set -euo pipefail
run=${1:?run directory}; dest=${2:?policy directory}; n=${3:-1000}; seed=${4:-1}
bin=${AERODASH:-target/release/aerodash}
mkdir -p "$dest"
for f in policy.safetensors checkpoint.safetensors config.resolved.toml metrics.csv curves.png; do
  cp "$run/$f" "$dest/$f"
done
# The run's amendments (`train --resume --set`), if any.
if [ -f "$run/amendments.log" ]; then cp "$run/amendments.log" "$dest/amendments.log"; fi
"$bin" eval --controller policy --policy "$dest" --random "$n" --range 20 --seed "$seed" \
  --randomize-dynamics --out "$dest/eval.json"
