#!/usr/bin/env bash
# Reproduces the shipped default push model, models/push_default.safetensors (+ .json):
# synthetic demonstrations on the built-in pushing scenes (seeded), the paper's triplet
# extraction on their frames, then training with the defaults (the original code's
# optimiser, 25,000 epochs at most, early stopping). Frames are deleted once extracted.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --bin sandservo
bin=${CARGO_TARGET_DIR:-target}/release/sandservo
work=${SANDSERVO_DEMO_WORK:-runs/default_model_demos}
pushes=${SANDSERVO_DEMO_PUSHES:-8}
rm -rf "$work"
mkdir -p "$work"
for scene in push_c push_small; do
  for seed in 1 2 3; do
    rec="$work/$scene-s$seed"
    "$bin" demos record "$scene" --pushes "$pushes" --seed "$seed" --out "$rec"
    "$bin" demos extract "$rec" --out "$work/dataset" --report "$rec/extraction.json"
    rm -rf "$rec/frames"
  done
done
"$bin" train --data "$work/dataset" --out models/push_default.safetensors --overwrite --quiet
