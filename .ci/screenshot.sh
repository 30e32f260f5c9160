#!/usr/bin/env bash
# Screenshot of the real studio under Xvfb (not run by CI): bash .ci/screenshot.sh [OUT.png]
# Needs: apt-get install -y xvfb imagemagick mesa-vulkan-drivers
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-studio.png}"
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-/tmp/volstudio-xdg}"
mkdir -p "$XDG_RUNTIME_DIR" && chmod 700 "$XDG_RUNTIME_DIR"
# A fresh session every time (the studio otherwise reopens the last one).
export VOLSTUDIO_STATE="$(mktemp -d)/state.json"
cargo build --release
Xvfb :99 -screen 0 1280x800x24 & xvfb=$!
trap 'kill $app $xvfb 2>/dev/null || true' EXIT
sleep 2
DISPLAY=:99 ./target/release/volstudio & app=$!
# The first full-size frame on a software GPU takes a few seconds.
sleep 25
DISPLAY=:99 import -window root "$out"
echo "wrote $out"
