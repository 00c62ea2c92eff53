#!/usr/bin/env bash
# Regenerates the editor screenshots shown in the README: the program writes
# its own window (`relight gui --screenshot PATH`, once the scene is analysed
# and shown) under a virtual X server.
#
# Needs xvfb-run (apt: xvfb xauth) and Mesa's software renderer (apt:
# mesa-vulkan-drivers libvulkan1); the real-photo shot reads ../shared/examples.
# PROFILE=release for the optimised build (same pictures, faster analysis).
set -euo pipefail
cd "$(dirname "$0")/.."
PROFILE=${PROFILE:-dev}
cargo build --profile "$PROFILE" --bin relight
dir=release
[ "$PROFILE" = dev ] && dir=debug
BIN="target/$dir/relight"
XDG_RUNTIME_DIR=$(mktemp -d)
chmod 700 "$XDG_RUNTIME_DIR"
export XDG_RUNTIME_DIR
shot() {
  local out=$1
  shift
  xvfb-run -a -s "-screen 0 1600x1000x24" "$BIN" gui --window 1440x900 "$@" --screenshot "$out"
}
shot screenshots/editor-demo.png
EX=../shared/examples
if [ -d "$EX" ]; then
  shot screenshots/editor-photo.png \
    --bg "$EX/backgrounds/lamp.jpeg" \
    --fg "$EX/foregrounds/soap/image.png" --mask "$EX/foregrounds/soap/mask.png"
else
  echo "make.sh: $EX is missing: the real-photo screenshot was not regenerated" >&2
fi
ls -l screenshots/*.png
