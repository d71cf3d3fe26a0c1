#!/bin/bash
# ETH/UCY leave-one-out against the published table: imports ../shared/data/eth_ucy, then for
# each held-out scene trains a marginal MP small model with F = 20 at every 0.4 s step on the
# other scenes' train/ (validating on 100 of val/) and evaluates best-of-20 ADE/FDE at 4.8 s on
# the held-out test/. Usage: scripts/eth-ucy-loo.sh [STEPS] [SCENE...] (default 250 steps, all
# five scenes); writes runs/eth-ucy/. Skips with a message without ../shared/data.
set -euo pipefail
cd "$(dirname "$0")/.."
DATA=../shared/data/eth_ucy
if [ ! -d "$DATA" ]; then echo "skipped: $DATA is absent"; exit 0; fi
STEPS=${1:-250}; shift || true
SCENES=("$@"); [ ${#SCENES[@]} -eq 0 ] && SCENES=(eth hotel univ zara1 zara2)
B=./target/release/scene-transformer
cargo build --release -p cli
OUT=runs/eth-ucy
$B import --format eth-ucy --out "$OUT/scenes" "$DATA" > /dev/null
for s in "${SCENES[@]}"; do
  for split in train val test; do
    mkdir -p "$OUT/$s/$split"
    find "$OUT/scenes" -name "$s-$split-*.scene" -exec ln -sf "$PWD/{}" "$OUT/$s/$split/" \;
  done
  mkdir -p "$OUT/$s/val100"
  ls "$OUT/$s/val" | awk 'NR%5==1' | head -100 | while read -r f; do ln -sf "$(readlink -f "$OUT/$s/val/$f")" "$OUT/$s/val100/$f"; done
  start=$(date +%s)
  $B train --preset small --time-stride 1 --futures 20 --loss marginal --tasks mp \
    --train "$OUT/$s/train" --val "$OUT/$s/val100" --steps "$STEPS" --batch-size 8 --lr 1e-3 \
    --validate-every "$STEPS" --checkpoint-every 100 --run "$OUT/$s/run" --export "$OUT/$s" --id "$s" > "$OUT/$s/train.log" 2>&1
  echo "$s: trained in $(( $(date +%s) - start )) s"
  $B eval --weights "$OUT/$s/$s.stw" --scenes "$OUT/$s/test" --horizons 4.8 --miss 2.0
done
