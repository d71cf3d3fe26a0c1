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

step "clippy (app, wasm32)"
cargo clippy -p app --all-targets --target wasm32-unknown-unknown --locked -- -D warnings

step "build the app (trunk, dev profile, no wasm-opt)"
trunk build

step "native tests (unit, integration, browser end-to-end)"
cargo test --locked

step "wasm tests in headless Chromium (wasm-pack test --headless --chrome)"
# The first WebGPU inference compiles every kernel on SwiftShader (about 40 s here): the runner's
# default of 20 s for the whole run is too short (app/webdriver.json raises ChromeDriver's).
WASM_BINDGEN_TEST_TIMEOUT=600 wasm-pack test --headless --chrome --chromedriver "$CHROMEDRIVER" app

step "all tests passed in $(( $(date +%s) - start )) s"
