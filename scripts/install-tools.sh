#!/usr/bin/env bash
# Installs every tool the project needs on a fresh Debian 12 machine with rustup.
# Idempotent: each step checks first and is skipped when the right version is present.
# `--release` also installs what only the release bundle needs (scripts/build-release.sh):
# wasm-opt from npm's binaryen (Debian's breaks the wasm) and brotli.
set -euo pipefail
RELEASE=0
for arg in "$@"; do
  case "$arg" in
    --release) RELEASE=1 ;;
    *) echo "install-tools.sh: unknown argument $arg (expected --release)" >&2; exit 2 ;;
  esac
done

log() { printf '\033[1;34m[install]\033[0m %s\n' "$*" >&2; }

# Versions that build on rustc 1.95 (see ../shared/toolchain.md). wasm-bindgen-cli must be the
# very version of the wasm-bindgen crate in Cargo.lock (Trunk and the test runner check).
cd "$(dirname "$0")/.."
WASM_BINDGEN_VERSION=$(awk '/^name = "wasm-bindgen"$/ { getline; gsub(/[^0-9.]/, ""); print; exit }' Cargo.lock)
[ -n "$WASM_BINDGEN_VERSION" ] || { echo "cannot read the wasm-bindgen version from Cargo.lock" >&2; exit 1; }
TRUNK_VERSION=0.21.14
WASM_PACK_VERSION=0.15.1
GECKODRIVER_VERSION=0.37.1

export PATH="${CARGO_HOME:-$HOME/.cargo}/bin:$PATH"

if ! rustup target list --installed | grep -qx wasm32-unknown-unknown; then
  log "adding rust target wasm32-unknown-unknown"
  rustup target add wasm32-unknown-unknown
fi
for comp in rustfmt clippy; do
  if ! rustup component list --installed | grep -q "^$comp"; then
    log "adding rustup component $comp"
    rustup component add "$comp"
  fi
done

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
if ! command -v chromium >/dev/null || ! command -v chromedriver >/dev/null; then
  log "installing chromium and chromium-driver (apt)"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq chromium chromium-driver >/dev/null
fi
# Firefox for the end-to-end test that the app works there (geckodriver comes from cargo below).
if ! command -v firefox-esr >/dev/null; then
  log "installing firefox-esr (apt)"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq firefox-esr >/dev/null
fi

installed_version() { # prints the version cargo-install recorded for a crate, or nothing
  cargo install --list 2>/dev/null | awk -v c="$1" '$1 == c { gsub(/[v:]/, "", $2); print $2 }'
}

if [ "$(installed_version wasm-bindgen-cli)" != "$WASM_BINDGEN_VERSION" ]; then
  log "installing wasm-bindgen-cli $WASM_BINDGEN_VERSION (about 5 min cold)"
  # Not --locked: its lock file names a webpki-roots version the registry does not serve.
  cargo install wasm-bindgen-cli --version "$WASM_BINDGEN_VERSION" --force
fi
if [ "$(installed_version trunk)" != "$TRUNK_VERSION" ]; then
  log "installing trunk $TRUNK_VERSION (about 12 min cold)"
  cargo install --locked trunk --version "$TRUNK_VERSION" --force
fi
if [ "$(installed_version wasm-pack)" != "$WASM_PACK_VERSION" ]; then
  log "installing wasm-pack $WASM_PACK_VERSION (about 4 min cold)"
  cargo install --locked wasm-pack --version "$WASM_PACK_VERSION" --force
fi
if [ "$(installed_version geckodriver)" != "$GECKODRIVER_VERSION" ]; then
  log "installing geckodriver $GECKODRIVER_VERSION (about 2 min cold)"
  cargo install --locked geckodriver --version "$GECKODRIVER_VERSION" --force
fi
if [ "$RELEASE" = 1 ]; then
  # Where build-release.sh looks for wasm-opt; outside the repository, shared by clones.
  BINARYEN_VERSION=132.0.0
  BINARYEN_DIR="${SCENE_TRANSFORMER_TOOLS:-$HOME/.local/share/scene-transformer}/binaryen-$BINARYEN_VERSION"
  if ! command -v npm >/dev/null; then
    log "installing npm (apt), for wasm-opt"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq npm >/dev/null
  fi
  if ! "$BINARYEN_DIR/node_modules/.bin/wasm-opt" --version 2>/dev/null | grep -q "version ${BINARYEN_VERSION%%.*}"; then
    log "installing wasm-opt: npm binaryen@$BINARYEN_VERSION into $BINARYEN_DIR"
    mkdir -p "$BINARYEN_DIR"
    npm install --silent --no-audit --no-fund --prefix "$BINARYEN_DIR" "binaryen@$BINARYEN_VERSION" >/dev/null
  fi
  if ! command -v brotli >/dev/null; then
    log "installing brotli (apt)"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq brotli >/dev/null
  fi
fi
log "tools ready"
