#!/usr/bin/env bash
# The README's first command: set up the machine, build, and run the main job: one full
# pushing experiment (the paper's C at the paper's scale, ~11.7k grains, 15 pushes) whose
# output folder holds the report.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
source scripts/setup.sh
cargo build --release --locked --bin sandservo
bin="$CARGO_TARGET_DIR/release/sandservo"
out="${1:-runs/push_c}"
# The script's own report folder: a rerun replaces the earlier run whole (never mixes them).
"$bin" run push_c --out "$out" --overwrite
echo
echo "report: $out/report.html (open it: the image strip, e_k and the ground truth against k),"
echo "        $out/summary.json (e_k, actions, termination), $out/truth.json (ground truth),"
echo "        $out/iter_XXX.png (I_k), $out/desired.png (I*), $out/events.jsonl"
