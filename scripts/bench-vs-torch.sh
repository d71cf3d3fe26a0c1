#!/usr/bin/env bash
# Our paper-preset forward pass against the PyTorch peer of ../shared/bench (st_torch.py), side
# by side in one run as its README asks: ours, peer, ours, peer … (ROUNDS rounds, at least 3),
# each process with its own 1024² matmul reference; prints the ratio (ours / peer, lower is
# better) per round and the median. Builds our release binary and installs the peer in a scratch
# venv outside the repository when missing. Never part of the test command.
#
#   ./scripts/bench-vs-torch.sh                 # 32 agents × 91 steps, 256 polylines, 3 rounds
#   AGENTS=128 ROUNDS=5 ./scripts/bench-vs-torch.sh
#   MODE=train-step ./scripts/bench-vs-torch.sh # one optimiser step (fwd + bwd + Adam) instead
#   BACKEND=ndarray FEATURES=openblas ./scripts/bench-vs-torch.sh   # another backend of ours
#   PEER=/some/venv PEER_SCRIPT=path/to/st_torch.py ./scripts/bench-vs-torch.sh
#   OURS=/path/to/scene-transformer ./scripts/bench-vs-torch.sh     # a binary built elsewhere
set -euo pipefail
cd "$(dirname "$0")/.."
ROUNDS=${ROUNDS:-3}
AGENTS=${AGENTS:-32}
THREADS=${THREADS:-2}
BACKEND=${BACKEND:-flex}
FEATURES=${FEATURES:-}
MODE=${MODE:-forward}
case "$MODE" in
  forward) OURS_FLAGS=(); PEER_FLAGS=(); ;;
  train-step) OURS_FLAGS=(--train-step); PEER_FLAGS=(--train-step) ;;
  *) echo "MODE must be forward or train-step, not $MODE" >&2; exit 2 ;;
esac
PEER=${PEER:-${XDG_CACHE_HOME:-$HOME/.cache}/scene-transformer-torch-peer}
PEER_SCRIPT=${PEER_SCRIPT:-../shared/bench/st_torch.py}
[ "$ROUNDS" -ge 3 ] || { echo "ROUNDS must be at least 3" >&2; exit 2; }
[ -f "$PEER_SCRIPT" ] || { echo "the PyTorch peer $PEER_SCRIPT is missing (set PEER_SCRIPT)" >&2; exit 2; }
case "$(cd "$(dirname "$PEER")" 2>/dev/null && pwd)/" in
  "$(pwd)/"*) echo "PEER ($PEER) must be outside the repository" >&2; exit 2 ;;
esac

if [ -z "${OURS:-}" ]; then
  cargo build --release -p cli --locked ${FEATURES:+--features "$FEATURES"} >&2
  OURS=./target/release/scene-transformer
fi
if ! "$PEER/bin/python" -c 'import torch' 2>/dev/null; then
  echo "installing the PyTorch peer into $PEER (torch and numpy from PyPI)" >&2
  python3 -m venv "$PEER"
  "$PEER/bin/pip" install --quiet torch numpy
fi

export RAYON_NUM_THREADS=$THREADS OMP_NUM_THREADS=$THREADS
if [ "$BACKEND" = tch ] && [ -z "${LD_LIBRARY_PATH:-}" ]; then
  # The tch build links the libtorch of the PyTorch first on PATH (LIBTORCH_USE_PYTORCH=1).
  torch_lib=$(python3 -c 'import os, torch; print(os.path.join(os.path.dirname(torch.__file__), "lib"))') || {
    echo "BACKEND=tch: no torch importable by python3 on PATH to find libtorch (set LD_LIBRARY_PATH)" >&2; exit 2; }
  export LD_LIBRARY_PATH=$torch_lib
fi
ratios=()
for round in $(seq 1 "$ROUNDS"); do
  ours_json=$("$OURS" bench model --presets paper-womd --agents "$AGENTS" --backends "$BACKEND" --repeats 3 --json "${OURS_FLAGS[@]}" 2>/dev/null)
  peer_text=$("$PEER/bin/python" "$PEER_SCRIPT" --agents "$AGENTS" --repeats 3 --threads "$THREADS" --matmul --no-flops "${PEER_FLAGS[@]}")
  line=$(python3 - "$ours_json" "$peer_text" "$round" "$MODE" <<'PY'
import json, re, sys
ours, peer, rnd, mode = json.loads(sys.argv[1]), sys.argv[2], sys.argv[3], sys.argv[4]
row = next(r for r in ours["rows"] if r["steps"] == 91 and r["mode"] == mode.replace("-", "_"))
ours_ms, ours_mm = row["milliseconds"], ours["references"][0]["matmul_gflops"]
pattern = r"forward median\s+([\d.]+) ms" if mode == "forward" else r"train step \(fwd\+bwd\+Adam\) median\s+([\d.]+) ms"
peer_ms = float(re.search(pattern, peer).group(1))
peer_mm = float(re.search(r"-> ([\d.]+) GFLOP/s", peer).group(1))
print(f"{ours_ms / peer_ms:.3f} round {rnd}: ours {ours_ms:,.1f} ms (matmul {ours_mm:.1f} GFLOP/s), "
      f"peer {peer_ms:,.1f} ms (matmul {peer_mm:.1f} GFLOP/s), ratio {ours_ms / peer_ms:.2f}")
PY
)
  echo "${line#* }"
  ratios+=("${line%% *}")
done
printf '%s\n' "${ratios[@]}" | sort -n | awk -v a="$AGENTS" -v mode="$MODE" '{ r[NR] = $1 } END {
  m = (NR % 2) ? r[(NR + 1) / 2] : (r[NR / 2] + r[NR / 2 + 1]) / 2
  printf "median ratio (ours / peer, %d agents × 91 steps, %s, batch 1): %.2f\n", a, mode, m }'
