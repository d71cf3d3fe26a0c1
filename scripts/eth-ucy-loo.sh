#!/bin/bash
# ETH/UCY leave-one-out against the published table: imports ../shared/data/eth_ucy, then for
# each held-out scene trains a marginal MP small model with F = 20 at every 0.4 s step on the
# other scenes' train/ (validating on 100 of val/) and evaluates best-of-20 ADE/FDE at 4.8 s on
# the held-out test/, beside the anchors alone and scored jointly too. Usage:
# scripts/eth-ucy-loo.sh [STEPS] [SCENE...] (default 250 steps, all five scenes); writes
# runs/eth-ucy/. Skips with a message without ../shared/data. Each batch is split into SHARDS
# data-parallel shards, one per core (default 2; SHARDS=1 for one whole-batch step). TRAIN_ARGS
# adds to every `train` command (e.g. TRAIN_ARGS="--anchor-turns 5 --anchor-turn-rate 0.15", the
# fan of anchors of the README's table); OUT moves the output folder; VALIDATE_EVERY validates
# more often than once at the end (e.g. with TRAIN_ARGS="--keep-best minADE", which then exports
# the best validated weights).
set -euo pipefail
cd "$(dirname "$0")/.."
DATA=../shared/data/eth_ucy
if [ ! -d "$DATA" ]; then echo "skipped: $DATA is absent"; exit 0; fi
STEPS=${1:-250}; shift || true
SCENES=("$@"); [ ${#SCENES[@]} -eq 0 ] && SCENES=(eth hotel univ zara1 zara2)
B=./target/release/scene-transformer
cargo build --release -p cli
OUT=${OUT:-runs/eth-ucy}
$B import --format eth-ucy --out "$OUT/scenes" "$DATA" > /dev/null
SCENES_DIR=$(cd "$OUT/scenes" && pwd)
for s in "${SCENES[@]}"; do
  for split in train val test; do
    mkdir -p "$OUT/$s/$split"
    find "$SCENES_DIR" -name "$s-$split-*.scene" -exec ln -sf {} "$OUT/$s/$split/" \;
  done
  mkdir -p "$OUT/$s/val100"
  # (awk stops at 100 itself: `head` closing the pipe early kills `awk` with SIGPIPE, which
  # pipefail turns into the script's silent exit.)
  ls "$OUT/$s/val" | awk 'NR%5==1 && n<100 {print; n++}' | while read -r f; do ln -sf "$(readlink -f "$OUT/$s/val/$f")" "$OUT/$s/val100/$f"; done
  start=$(date +%s)
  $B train --preset small --time-stride 1 --futures 20 --loss marginal --tasks mp \
    --train "$OUT/$s/train" --val "$OUT/$s/val100" --steps "$STEPS" --batch-size 8 --lr 1e-3 \
    --validate-every "${VALIDATE_EVERY:-$STEPS}" --checkpoint-every 100 --run "$OUT/$s/run" --export "$OUT/$s" --id "$s" \
    --shards "${SHARDS:-2}" ${TRAIN_ARGS:-} > "$OUT/$s/train.log" 2>&1
  echo "$s: trained in $(( $(date +%s) - start )) s"
  # Best-of-20 per pedestrian (the published protocol) and scored jointly, one future index for
  # every pedestrian of a window (the joint view's minSADE / minSFDE): a minimum over futures
  # reads no scores, so one evaluation of the futures as joint ones gives both; then the same for
  # the anchors alone (the learned offsets removed).
  ev() { $B eval --weights "$OUT/$s/$s.stw" --scenes "$OUT/$s/test" --horizons 4.8 --miss 2.0 --loss joint --json "$@"; }
  ev > "$OUT/$s/eval.json"
  ev --anchors-alone > "$OUT/$s/eval-anchors-alone.json"
  python3 - "$OUT/$s" "$s" <<'PY'
import json, sys
d, s = sys.argv[1], sys.argv[2]
def load(name): return json.load(open(f"{d}/{name}.json"))
def marginal(v, src="model"):
    r = next(r for r in v[src]["marginal"] if r["kind"] == "all")
    return r["agents"], r["minADE"], r["minFDE"]
def joint(v):
    r = v["model"]["joint"][-1]
    return r["minSADE"], r["minSFDE"]
m, a = load("eval"), load("eval-anchors-alone")
(n, ade, fde), (_, aade, afde), (_, cade, cfde) = marginal(m), marginal(a), marginal(m, "constantVelocity")
(jade, jfde), (ajade, ajfde) = joint(m), joint(a)
print(f"{s}: {n} pedestrians, best-of-20 ADE/FDE {ade:.3f}/{fde:.3f} (anchors alone {aade:.3f}/{afde:.3f}, "
      f"constant velocity {cade:.3f}/{cfde:.3f}); jointly {jade:.3f}/{jfde:.3f} (anchors alone {ajade:.3f}/{ajfde:.3f})")
PY
done
