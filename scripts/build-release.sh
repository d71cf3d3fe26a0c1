#!/usr/bin/env bash
# Builds the release bundle of the app into dist-release/ (or $1): the `wasm-release` cargo
# profile (opt-level z, LTO, one codegen unit), wasm-opt -Oz from npm's binaryen, and a brotli
# (.br) and gzip (.gz) copy beside every file, which the server sends to browsers that accept
# them. Not part of the test command (about half an hour cold on 2 cores).
# Usage: scripts/build-release.sh [DIST_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
DIST="${1:-dist-release}"
./scripts/install-tools.sh --release
export PATH="${CARGO_HOME:-$HOME/.cargo}/bin:${SCENE_TRANSFORMER_TOOLS:-$HOME/.local/share/scene-transformer}/binaryen-132.0.0/node_modules/.bin:$PATH"
start=$(date +%s)
echo "[build-release] trunk build --release (wasm-release profile, wasm-opt -Oz) into $DIST" >&2
trunk build --release --cargo-profile wasm-release --dist "$DIST"
echo "[build-release] compressing (brotli -q 11, gzip -9)" >&2
find "$DIST" -type f ! -name '*.br' ! -name '*.gz' -print0 | while IFS= read -r -d '' f; do
  brotli -q 11 -f -k -o "$f.br" "$f"
  gzip -9 -n -f -k "$f"
done
echo "[build-release] done in $(( $(date +%s) - start )) s; the bundle:" >&2
find "$DIST" -type f ! -name '*.br' ! -name '*.gz' | sort | while read -r f; do
  printf '  %-48s %10d B  br %9d B  gz %9d B\n' "${f#"$DIST"/}" "$(stat -c %s "$f")" "$(stat -c %s "$f.br")" "$(stat -c %s "$f.gz")" >&2
done
