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
  # The chair's shadow set parallel to the cone's (its tip 1.07 object heights
  # to the left and 0.29 up, measured on the cone's own shadow in the photo),
  # with the shadow tool on: the light of `compose --shadow-tip -1.07,-0.29`.
  light=$(mktemp --suffix .json)
  proj=$(mktemp --suffix .relight.json)
  "$BIN" compose --bg "$EX/backgrounds/cone_org.jpeg" \
    --fg "$EX/foregrounds/white_chair/image.png" --mask "$EX/foregrounds/white_chair/mask.png" \
    --at 1000,1020 --scale 0.55 --shadow-tip=-1.07,-0.29 --out "$(mktemp --suffix .png)" --light-json "$light"
  python3 - "$light" "$proj" "$(realpath "$EX")" <<'PY'
import json, sys
light, proj, ex = sys.argv[1:]
l = json.load(open(light))
edit = {
    "placement": {"center": [1000.0, 1020.0], "scale": 0.55},
    "light": {"direction": l["direction"], "strength": l["strength"], "ambient": l["ambient"],
              "color": [1.0, 1.0, 1.0], "ambient_color": [1.0, 1.0, 1.0]},
    "albedo": {"auto": True, "auto_strength": 0.5, "exposure": 0.0, "saturation": 1.0,
               "temperature": 0.0, "tint": 0.0, "curve": 1.0},
    "reshading": True,
    "shadow": {"enabled": True, "opacity": 0.7, "softness": 1.0},
}
json.dump({"version": 1, "background": f"{ex}/backgrounds/cone_org.jpeg",
           "object": f"{ex}/foregrounds/white_chair/image.png",
           "mask": f"{ex}/foregrounds/white_chair/mask.png",
           "edit": edit, "light_origin": "set"}, open(proj, "w"))
PY
  shot screenshots/editor-shadow.png --project "$proj" --shadow-tool
else
  echo "make.sh: $EX is missing: the real-photo screenshots were not regenerated" >&2
fi
ls -l screenshots/*.png
