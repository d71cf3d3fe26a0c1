#!/bin/bash
# Finding 6 of the paper: factorized against flat attention at the same budget (data, seed,
# batch, steps). Trains both joint multitask small models side by side, then compares them with
# `eval --findings` (row 6). Usage: scripts/flat-ablation.sh [STEPS] (default 400); writes runs/ablation/.
set -euo pipefail
cd "$(dirname "$0")/.."
STEPS=${1:-400}
B=./target/release/scene-transformer
cargo build --release -p cli
OUT=runs/ablation
for v in factorized flat; do
  rm -rf "$OUT/$v"; mkdir -p "$OUT/$v"
  extra=(); [ "$v" = flat ] && extra=(--flat)
  ( start=$(date +%s)
    $B train --preset small "${extra[@]}" --loss joint --tasks multitask --train-synthetic 4000 --val-synthetic 100 \
      --steps "$STEPS" --batch-size 8 --lr 1e-3 --validate-every "$STEPS" --checkpoint-every 200 \
      --run "$OUT/$v/run" --export "$OUT/$v" --id "$v" > "$OUT/$v/train.log" 2>&1
    echo "$v: $(( $(date +%s) - start )) s" > "$OUT/$v/time.txt" ) &
done
wait
cat "$OUT"/*/time.txt
$B eval --weights "$OUT/factorized/factorized.stw" --marginal-weights static/models/marginal.stw \
  --flat-weights "$OUT/flat/flat.stw" --findings --synthetic 100 --split test
