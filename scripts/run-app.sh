#!/usr/bin/env bash
# Installs what is missing, builds the app and serves it on the embedded default scenes.
# Usage: scripts/run-app.sh [--release] [server flags, e.g. --addr 0.0.0.0:8080 --scenes DIR]
#   (default)  the quick development build: trunk's dev profile, no wasm-opt, into dist/
#   --release  the release bundle (scripts/build-release.sh: wasm-release profile, wasm-opt,
#              pre-compressed files) into dist-release/, served by a release build of the server
#              with the shipped models in f16 (static/models-f16: 578 kB instead of 1,057 kB each;
#              their futures within 0.3 cm of the f32 models', README "The release bundle")
set -euo pipefail
cd "$(dirname "$0")/.."
if [ "${1:-}" = "--release" ]; then
  shift
  ./scripts/build-release.sh dist-release
  echo "[run-app] starting the server (release build) on the release bundle" >&2
  exec cargo run --quiet --release -p server -- --app dist-release --no-default-models --models static/models-f16 "$@"
fi
./scripts/install-tools.sh
export PATH="${CARGO_HOME:-$HOME/.cargo}/bin:$PATH"
echo "[run-app] building the app (trunk build, dev profile, no wasm-opt)" >&2
trunk build
echo "[run-app] starting the server" >&2
exec cargo run --quiet -p server -- --app dist "$@"
