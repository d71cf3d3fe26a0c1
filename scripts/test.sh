#!/usr/bin/env bash
# Runs every test: formatting, clippy (native and wasm32), native tests, the wasm tests in
# headless Chromium (CPU backend and WebGPU), and the browser end-to-end tests against the real
# server. Installs whatever is missing first. `.ci/run` calls exactly this.
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/install-tools.sh
export PATH="${CARGO_HOME:-$HOME/.cargo}/bin:$PATH"
export CHROMEDRIVER=/usr/bin/chromedriver

step() { printf '\n\033[1;32m==> %s\033[0m\n' "$*" >&2; }
start=$(date +%s)

step "rustfmt"
cargo fmt --all -- --check

step "clippy (native crates)"
cargo clippy --all-targets --locked -- -D warnings

step "clippy (app and importer, wasm32)"
cargo clippy -p app -p importer --all-targets --target wasm32-unknown-unknown --locked -- -D warnings

step "build the app (trunk, dev profile, no wasm-opt)"
trunk build

step "native tests (unit, integration, browser end-to-end)"
# Tests that need the real datasets (../shared/data, or $SCENE_TRANSFORMER_SHARED_DATA) pass
# without running where they are absent, and list themselves in this file (data/tests/common/skip.rs).
skipped="${CARGO_TARGET_DIR:-target}/skipped-tests.txt"
rm -f "$skipped"
tests_rc=0
cargo test --locked || tests_rc=$?
if [ -s "$skipped" ]; then
  printf '\033[1;33m%d tests skipped:\033[0m\n' "$(sort -u "$skipped" | wc -l)" >&2
  sort -u "$skipped" | sed 's/^/  /' >&2
else
  echo "0 tests skipped" >&2
fi
[ "$tests_rc" -eq 0 ] || exit "$tests_rc"

step "wasm tests in headless Chromium (wasm-pack test --headless --chrome)"
# The first WebGPU inference compiles every kernel on SwiftShader (about 40 s here): the runner's
# default of 20 s for the whole run is too short (app/webdriver.json raises ChromeDriver's).
WASM_BINDGEN_TEST_TIMEOUT=600 wasm-pack test --headless --chrome --chromedriver "$CHROMEDRIVER" app

step "all tests passed in $(( $(date +%s) - start )) s"
