#!/usr/bin/env bash
# What a first visit of the release bundle costs: bytes over the wire and load → first
# prediction on a throttled link, cold browser caches (tests/examples/bench_bundle.rs).
# Builds the bundle first (scripts/build-release.sh) unless SKIP_BUILD=1. Never part of the tests.
# Usage: scripts/bench-bundle.sh [bench_bundle flags, e.g. --rounds 5 --no-throttle]
set -euo pipefail
cd "$(dirname "$0")/.."
if [ "${SKIP_BUILD:-0}" != 1 ]; then
  ./scripts/build-release.sh dist-release
fi
exec cargo run --quiet -p e2e --example bench_bundle -- --app dist-release --models static/models-f16 "$@"
