#!/usr/bin/env bash
# Self-learning on the letters (issue 13): the learned strategy with the shipped model shapes
# the C, the E and the Sigma (seeds 1-3), collecting the triplets of its own frames; the model
# is retrained from the shipped one on what it collected (3,000 more epochs,
# SANDSERVO_RETRAIN_EPOCHS); the same runs are made again with the
# retrained model. Prints e_k and ground-truth IoU, first and last, per run and per model.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --bin sandservo
bin=${CARGO_TARGET_DIR:-target}/release/sandservo
out=${SANDSERVO_SELF_LEARNING_OUT:-runs/self_learning}
jobs=${SANDSERVO_JOBS:-2}
mkdir -p "$out"
cells=()
for letter in c e sigma; do
  for seed in 1 2 3; do
    cells+=("$letter $seed")
  done
done
run_cell() {
  local phase=$1 letter=$2 seed=$3 model=$4
  local extra=()
  if [ "$phase" = before ]; then
    extra=(--collect "$out/collected/$letter-s$seed")
  fi
  "$bin" run "push_${letter}" --strategy learned --seed "$seed" \
    --model "$model" --out "$out/$phase/$letter-s$seed" --overwrite "${extra[@]}" \
    > "$out/$phase-$letter-s$seed.log" 2>&1 || true  # an aborted run is a result too
}
export -f run_cell
export bin out
rm -rf "$out/collected"
printf '%s\n' "${cells[@]}" | xargs -P "$jobs" -L 1 bash -c 'run_cell before $0 $1 models/push_default.safetensors'
data=()
for d in "$out"/collected/*; do data+=(--data "$d"); done
"$bin" train "${data[@]}" --from models/push_default.safetensors \
  --epochs "${SANDSERVO_RETRAIN_EPOCHS:-3000}" --out "$out/retrained.safetensors" --overwrite --quiet | tee "$out/retrain.log"
printf '%s\n' "${cells[@]}" | xargs -P "$jobs" -L 1 bash -c "run_cell after \$0 \$1 $out/retrained.safetensors"
python3 - "$out" <<'PY'
import json, sys, os
out = sys.argv[1]
print("letter seed  model      e_1    e_K    IoU_1  IoU_K")
agg = {}
for phase in ("before", "after"):
    for name in sorted(os.listdir(os.path.join(out, phase))):
        d = os.path.join(out, phase, name)
        s = json.load(open(os.path.join(d, "summary.json")))
        t = json.load(open(os.path.join(d, "truth.json")))
        e = s["errors"]; iou = t["iou_per_iteration"]
        row = (e[0], e[-1], iou[0], iou[-1])
        agg.setdefault(phase, []).append(row)
        term = s["termination"]
        print(f"{name:12s} {phase:8s} {row[0]:.3f}  {row[1]:.3f}  {row[2]:.3f}  {row[3]:.3f}  "
              f"{term['rule']} at k = {term['k']}")
for phase, rows in agg.items():
    m = [sum(r[i] for r in rows) / len(rows) for i in range(4)]
    print(f"mean {phase:8s} e {m[0]:.3f} -> {m[1]:.3f}, IoU {m[2]:.3f} -> {m[3]:.3f} over {len(rows)} runs")
PY
