#!/usr/bin/env bash
# Installs what is missing, builds the app and serves it on the embedded default scenes.
# Usage: scripts/run-app.sh [server flags, e.g. --addr 0.0.0.0:8080 --scenes DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/install-tools.sh
export PATH="${CARGO_HOME:-$HOME/.cargo}/bin:$PATH"
echo "[run-app] building the app (trunk build, dev profile, no wasm-opt)" >&2
trunk build
echo "[run-app] starting the server" >&2
exec cargo run --quiet -p server -- --app dist "$@"
