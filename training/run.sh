#!/usr/bin/env bash
# Reproduces the shipped re-shading model: setup -> render -> prepare -> train -> export -> eval.
#
#   training/run.sh            all steps in order (each one resumable: rerun to continue)
#   training/run.sh STEP ...   only these steps (setup render prepare train export eval)
#   training/run.sh setup render-held-out shadow-eval
#                              the shadow check (training/shadow_eval.py) on the held-out scenes
#   training/run.sh setup render-layers render-layers-held-out train-layers export-layers \
#       render-held-out eval-layers photos-layers
#                              the learned normals (assets/models/normals.onnx, NORMALS_MODEL_CARD.md)
#   training/run.sh setup render-layers train-layers train-intrinsic export-intrinsic \
#       render-held-out render-layers-held-out eval-layers photos-layers
#                              the learned intrinsic net (assets/models/intrinsic.onnx,
#                              INTRINSIC_MODEL_CARD.md; its body starts from the normals net)
#   training/run.sh setup render-layers-more train-normals-more export-normals-more \
#       train-intrinsic-more export-intrinsic-more
#                              the second runs of the normals and intrinsic nets: fine-tuned
#                              from their previous models on 700 new scenes
#   training/run.sh setup render-layers-more render-layers-more2 train-normals-more2 \
#       export-normals-more2
#                              the normals' third run: from the second on 1,400 new scenes
#   training/run.sh setup render-layers-more render-layers-more2 train-intrinsic-level \
#       export-intrinsic-level
#                              the intrinsic level-term run (tried, not shipped: a candidate
#                              in training/checkpoints_intrinsic_level, the card has its figures)
#   training/run.sh setup render-layers train-depth export-depth \
#       render-held-out render-layers-held-out eval-layers photos-layers
#                              the learned depth (assets/models/depth.onnx, DEPTH_MODEL_CARD.md;
#                              its body starts from the shipped normals net)
#   training/run.sh setup render-layers render-held-out prepare-reshade-layers \
#       train-reshade-layers export-reshade-layers eval-reshade-layers
#                              the re-shader fine-tuned on inputs built with the learned layers
#                              (assets/models/reshade.onnx from the previous one; RESHADE_INIT
#                              names another start; MODEL_CARD.md)
#   training/run.sh setup render-lights render-lights-held-out train-light export-light \
#       render-held-out eval-light
#                              the learned light direction (assets/models/light.onnx,
#                              LIGHT_MODEL_CARD.md; its body starts from the shipped normals net)
#   training/run.sh setup render-rooms-held-out eval-rooms
#                              end to end in furnished held-out rooms (render/rooms.py: props,
#                              half lit by a lamp): shipped vs classical light vs all classical;
#                              eval-rooms-parts: which part of the light costs what
#   training/run.sh setup render-held-out render-rooms-held-out eval-fine-shading level-floor
#                              fine shading on/off end to end; the PSNR a better level could
#                              win at all (README "Albedo harmonization")
#   training/run.sh setup render-held-out eval-albedo
#                              the albedo harmonization's default parts (composite_eval.py,
#                              photo_compare.py; README "Albedo harmonization")
#
# Environment: SCENES (default 400: scene ids 0..SCENES-1), SPP (64), MINUTES (a training
# run's active minutes in all, default 50: a rerun resumes an interrupted run to that
# total and a finished one trains nothing, training/clock.py), RELIGHT_BIN (default
# target/release/relight, then target/debug/relight), PYTHON (python3 for the venv). Heavy steps run under nice -n 19.
# Data and checkpoints go to training/data/ and training/checkpoints/ (git-ignored).
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=training/.venv
PY=$VENV/bin/python
SCENES=${SCENES:-400}
SPP=${SPP:-64}
MINUTES=${MINUTES:-50}

setup() {
  [ -x "$PY" ] || "${PYTHON:-python3}" -m venv "$VENV"
  if ! "$PY" -c "import torch, mitsuba, onnx, onnxruntime, numpy, PIL" 2>/dev/null; then
    "$PY" -m pip install -q --upgrade pip
    # CPU wheels when that index is reachable; else PyPI's (CUDA-enabled, runs on CPU).
    "$PY" -m pip install torch --index-url https://download.pytorch.org/whl/cpu 2>/dev/null \
      || "$PY" -m pip install torch
    "$PY" -m pip install mitsuba onnx onnxruntime numpy pillow
  fi
  # Mitsuba's llvm_ad_rgb variant (~4x faster than scalar_rgb) needs LLVM 19;
  # render.py probes it and falls back to scalar_rgb.
  if command -v apt-get >/dev/null && ! ldconfig -p | grep -q libLLVM.so.19 && [ "$(id -u)" = 0 ]; then
    apt-get install -y -q libllvm19 || true
  fi
}

render()  { nice -n 19 "$PY" training/render/render.py --start 0 --count "$SCENES" --spp "$SPP"; }
prepare() { nice -n 19 "$PY" training/prepare.py; }
train()   { nice -n 19 "$PY" training/train.py --minutes "$MINUTES"; }
export_() { nice -n 19 "$PY" training/export.py --json training/export_results.json; }
eval_()   { nice -n 19 "$PY" training/eval.py --json training/eval_results.json; }
# Held-out scenes only (ids 9, 19, ... 299), for the shadow check.
render_held_out() { nice -n 19 "$PY" training/render/render.py --start 9 --count 30 --stride 10 --spp "$SPP"; }
# The learned normals (layers_*.py): LAYER_SCENES scenes from id 10000 (528, ids 10000-10527, as the
# shipped nets were trained: the second runs' folder starts at 10528), 60 held-out from 90000.
LAYER_SCENES=${LAYER_SCENES:-528}
render_layers() { nice -n 19 "$PY" training/render/layers.py --start 10000 --count "$LAYER_SCENES" --size 320x240; }
render_layers_held_out() {
  nice -n 19 "$PY" training/render/layers.py --out training/data/layers_held --start 90000 --count 60 --size 320x240
}
train_layers()  { nice -n 19 "$PY" training/layers_train.py --minutes "$MINUTES"; }
# The second runs (stops 31, 32): 700 scenes the first runs never saw (ids 10528-11227, their
# own folder), fine-tuned from the nets of commit e69d0e7 (read from git into the checkpoint
# folder once, so a resumed run keeps its start; NORMALS_INIT names another start for the
# normals) with the first runs' recipes: normals 60 active minutes (shipped at stops 31-32; the
# third run below starts from it), intrinsic 40 (tried, not shipped: INTRINSIC_MODEL_CARD.md).
# render_layers_into DIR START: 700 layers scenes from id START into training/data/DIR.
render_layers_into() {
  nice -n 19 "$PY" training/render/layers.py --out "training/data/$1" --start "$2" --count 700 --size 320x240
}
render_layers_more() { render_layers_into layers_more 10528; }
# The two folders of new scenes (second and third runs), read together by the later runs.
NEW_LAYERS=(training/data/layers_more training/data/layers_more2)
# export_normals_from CKPT_DIR: its last.pt to assets/models/normals.onnx.
export_normals_from() {
  nice -n 19 "$PY" training/layers_export.py --ckpt "$1/last.pt" --json training/layers_export_results.json
}
# init_at REV MODEL CKPT_DIR: CKPT_DIR/init.onnx from assets/models/MODEL at commit REV, once.
init_at() {
  mkdir -p "$3"
  [ -f "$3/init.onnx" ] || git show "$1:assets/models/$2" > "$3/init.onnx"
}
train_normals_more() {
  local ck=training/checkpoints_normals_more init=${NORMALS_INIT:-training/checkpoints_normals_more/init.onnx}
  [ -n "${NORMALS_INIT:-}" ] || init_at e69d0e7 normals.onnx "$ck"
  nice -n 19 "$PY" training/layers_train.py --data training/data/layers_more --ckpt "$ck" \
    --init-onnx "$init" --minutes 60 --lr 1e-3
}
export_normals_more() { export_normals_from training/checkpoints_normals_more; }
# The normals' third run (stop 33): 700 more new scenes (ids 11228-11927, their own folder),
# fine-tuned from the second run's net (commit 984f44e) on both new folders together (1,400
# scenes) with the same recipe, 60 active minutes.
render_layers_more2() { render_layers_into layers_more2 11228; }
train_normals_more2() {
  local ck=training/checkpoints_normals_more2
  init_at 984f44e normals.onnx "$ck"
  nice -n 19 "$PY" training/layers_train.py --data "${NEW_LAYERS[@]}" \
    --ckpt "$ck" --init-onnx "$ck/init.onnx" --minutes 60 --lr 1e-3
}
export_normals_more2() { export_normals_from training/checkpoints_normals_more2; }
# fine_tune_intrinsic CKPT_DIR ARGS...: intrinsic_train.py from CKPT_DIR/init.onnx into CKPT_DIR.
fine_tune_intrinsic() {
  nice -n 19 "$PY" training/intrinsic_train.py --ckpt "$1" --init-onnx "$1/init.onnx" "${@:2}"
}
# export_intrinsic_candidate CKPT_DIR: its last.pt to CKPT_DIR/candidate.onnx (not the shipped file).
export_intrinsic_candidate() {
  nice -n 19 "$PY" training/layers_export.py --net intrinsic --ckpt "$1/last.pt" --out "$1/candidate.onnx"
}
train_intrinsic_more() {
  local ck=training/checkpoints_intrinsic_more
  init_at e69d0e7 intrinsic.onnx "$ck"
  fine_tune_intrinsic "$ck" --data training/data/layers_more --minutes 40 --lr 1e-3
}
export_intrinsic_more() {
  nice -n 19 "$PY" training/layers_export.py --net intrinsic --ckpt training/checkpoints_intrinsic_more/last.pt \
    --json training/intrinsic_export_results.json
}
# The intrinsic level-term run (stop 34, tried, not shipped: INTRINSIC_MODEL_CARD.md): from the
# shipped net (commit cbe7eb4) on both new folders (1,400 scenes), with the object-vs-surroundings
# level term (--level-weight 2), lr 5e-4, 30 active minutes; exported to its checkpoint folder
# (candidate.onnx), not over the shipped net; the eval reads it with --model intrinsic=FILE.
train_intrinsic_level() {
  local ck=training/checkpoints_intrinsic_level
  init_at cbe7eb4 intrinsic.onnx "$ck"
  fine_tune_intrinsic "$ck" --data "${NEW_LAYERS[@]}" --level-weight 2 --minutes 30 --lr 5e-4
}
export_intrinsic_level() { export_intrinsic_candidate training/checkpoints_intrinsic_level; }
# Its second step, also not shipped: 30 more minutes from that candidate, level weight 4, lr 3e-4.
train_intrinsic_level2() {
  local ck=training/checkpoints_intrinsic_level2
  mkdir -p "$ck"
  [ -f "$ck/init.onnx" ] || cp training/checkpoints_intrinsic_level/candidate.onnx "$ck/init.onnx"
  fine_tune_intrinsic "$ck" --data "${NEW_LAYERS[@]}" --level-weight 4 --minutes 30 --lr 3e-4
}
export_intrinsic_level2() { export_intrinsic_candidate training/checkpoints_intrinsic_level2; }
export_layers() { nice -n 19 "$PY" training/layers_export.py --json training/layers_export_results.json; }
train_intrinsic()  { nice -n 19 "$PY" training/intrinsic_train.py --minutes "$MINUTES"; }
# The shipped depth (2026-12-17) and light (2026-12-22) nets' bodies started from the first normals
# net (commit f34764a); init_at pins that start, since assets/models/normals.onnx has moved on.
train_depth() {
  init_at f34764a normals.onnx training/checkpoints_depth
  nice -n 19 "$PY" training/layers_train.py --net depth --init-onnx training/checkpoints_depth/init.onnx \
    --minutes "$MINUTES"
}
export_depth() {
  nice -n 19 "$PY" training/layers_export.py --net depth --json training/depth_export_results.json
}
export_intrinsic() {
  nice -n 19 "$PY" training/layers_export.py --net intrinsic --json training/intrinsic_export_results.json
}
eval_layers() {
  for split in select test; do
    nice -n 19 "$PY" training/layers_eval.py --split $split --json training/layers_eval_$split.json
  done
}
photos_layers() { nice -n 19 "$PY" training/layers_photos.py --json training/layers_photos.json; }
light_fit_check() { for split in select test; do nice -n 19 "$PY" training/light_fit_check.py --split $split; done; }
# The re-shader on the learned layers' inputs: samples from the layers scenes (all
# training) and from the re-shader's held-out renders (validation), then a fine-tune
# of the shipped re-shader on them (training/data/samples_layers, checkpoints_reshade2).
prepare_reshade_layers() {
  nice -n 19 "$PY" training/prepare.py --renders training/data/layers --out training/data/samples_layers --split train
  nice -n 19 "$PY" training/prepare.py --renders training/data/render --out training/data/samples_layers --split val
}
train_reshade_layers() {
  local init=()
  [ -e training/checkpoints_reshade2/last.pt ] || init=(--init-onnx "${RESHADE_INIT:-assets/models/reshade.onnx}")
  nice -n 19 "$PY" training/train.py --data training/data/samples_layers --ckpt training/checkpoints_reshade2 \
    "${init[@]}" --lr 3e-4 --bg-patch 0.5 --variant-weights b=2 --minutes "$MINUTES"
}
export_reshade_layers() {
  nice -n 19 "$PY" training/export.py --ckpt training/checkpoints_reshade2/best.pt --json training/export_results.json
}
eval_reshade_layers() {
  # The raw network, then with the app's level guard (src/reshade.rs LEVEL_BAND): what the app shows.
  nice -n 19 "$PY" training/eval.py --data training/data/samples_layers/val --json training/eval_results.json
  nice -n 19 "$PY" training/eval.py --data training/data/samples_layers/val --level-band 0.15 \
    --json training/eval_results_guarded.json
  nice -n 19 "$PY" training/real_check.py assets/models/reshade.onnx --json training/real_check_results.json
  nice -n 19 "$PY" training/real_check.py assets/models/reshade.onnx --level-band 0.15 \
    --json training/real_check_results_guarded.json
}
# The albedo harmonization's parts on held-out composites, with and without a camera change
# on the object (README "Albedo harmonization"), and the shared photos side by side.
eval_albedo() {
  for split in select test; do
    nice -n 19 "$PY" training/composite_eval.py --split $split --json training/composite_eval_$split.json \
      --variant "default=" --variant "previous=--albedo-parts exposure,curve" \
      --variant "all=--albedo-parts all" --variant "exposure=--albedo-parts exposure"
  done
  nice -n 19 "$PY" training/photo_compare.py --a "--albedo-parts exposure,curve" --b "" \
    --out training/data/photos_albedo
}
# The learned light direction (assets/models/light.onnx, LIGHT_MODEL_CARD.md): 1,700
# layouts with props from id 200000 (3 lights each; from 201000 half the lights are
# lamps in the room), 60 held-out from 290000 (distant lights) and 40 from 291000 (with
# lamps), then the direction error on those and on the re-shader's held-out backgrounds
# (light_eval.py). Two training phases, as the shipped net was made: 40 minutes on the
# first 1,000 scenes (distant lights; from the shipped normals net), then 35 minutes on
# all 1,700 at half the learning rate, resumed from phase one's checkpoint and optimiser
# (copied, so each phase resumes on its own). The export raises y to >= 0.1.
render_lights() { nice -n 19 "$PY" training/render/lights.py --start 200000 --count 1700; }
render_lights_held_out() {
  nice -n 19 "$PY" training/render/lights.py --out training/data/lights_held --start 290000 --count 60
  nice -n 19 "$PY" training/render/lights.py --out training/data/lights_held_near --start 291000 --count 40
}
# Held-out composites in furnished rooms (render/rooms.py: props, light A a lamp in half),
# for composite_eval.py --set rooms (eval-rooms).
render_rooms_held_out() {
  nice -n 19 "$PY" training/render/rooms.py --out training/data/rooms_held --start 390000 --count 40
}
# End to end in those rooms: the shipped pipeline, the same with the classical light,
# and the all-classical pipeline (intrinsic, normals, depth, light).
eval_rooms() {
  for split in select test; do
    nice -n 19 "$PY" training/composite_eval.py --set rooms --split $split \
      --json training/composite_eval_rooms_$split.json --variant "learned=" \
      --variant "classical-light=--model light=classical" \
      --variant "classical=--model intrinsic=classical --model normals=classical --model depth=classical --model light=classical"
  done
}
# Which part of the light costs what in those rooms: the estimate typed back in, with the
# true direction, with the true strength and ambient (README "Learned light").
eval_rooms_parts() {
  for split in select test; do
    nice -n 19 "$PY" training/composite_eval.py --set rooms --split $split --variant "learned=" \
      --light-parts --json training/composite_eval_rooms_parts_$split.json
  done
}
# Fine shading (--fine-shading) on and off, end to end on both held-out sets (README
# "Albedo harmonization"), and how much a better level could win at all (level_floor.py).
eval_fine_shading() {
  for set in render rooms; do
    for split in select test; do
      nice -n 19 "$PY" training/composite_eval.py --set $set --split $split \
        --variant "previous=--fine-shading 0" --variant "default=" \
        --json training/composite_eval_fine_shading_${set}_$split.json
    done
  done
}
level_floor() { nice -n 19 "$PY" training/level_floor.py --json training/level_floor.json; }
train_light() {
  init_at f34764a normals.onnx training/checkpoints_light
  nice -n 19 "$PY" training/light_train.py --init-onnx training/checkpoints_light/init.onnx --minutes 40 --limit 1000
  mkdir -p training/checkpoints_light_lamps
  [ -f training/checkpoints_light_lamps/last.pt ] \
    || cp training/checkpoints_light/last.pt training/checkpoints_light_lamps/last.pt
  nice -n 19 "$PY" training/light_train.py --ckpt training/checkpoints_light_lamps --minutes 35 --lr 5e-4
}
export_light() {
  nice -n 19 "$PY" training/light_export.py --ckpt training/checkpoints_light_lamps/last.pt --min-y 0.1 \
    --json training/light_export_results.json
}
eval_light() {
  for split in select test; do
    nice -n 19 "$PY" training/light_eval.py --split $split --json training/light_eval_$split.json
    nice -n 19 "$PY" training/composite_eval.py --split $split --json training/composite_eval_light_$split.json \
      --variant "learned=" --variant "classical=--model light=classical"
  done
  nice -n 19 "$PY" training/photo_compare.py --a "--model light=classical" --b "" --out training/data/photos_light
}
shadow_eval() {
  for split in select test; do
    nice -n 19 "$PY" training/shadow_eval.py --split $split --json training/shadow_eval_$split.json
  done
}

# The steps run inside main, called on the file's last line with its exit: bash reads a
# script as it runs it, so an edit to this file while a long step runs would otherwise be
# read, half-parsed, when the step returns.
main() {
steps=("$@")
[ ${#steps[@]} -gt 0 ] || steps=(setup render prepare train export eval)
for s in "${steps[@]}"; do
  echo "== $s" >&2
  case $s in
    setup) setup ;; render) render ;; prepare) prepare ;; train) train ;;
    export) export_ ;; eval) eval_ ;;
    render-held-out) render_held_out ;; shadow-eval) shadow_eval ;; eval-albedo) eval_albedo ;;
    render-layers) render_layers ;; render-layers-held-out) render_layers_held_out ;;
    train-layers) train_layers ;; export-layers) export_layers ;; eval-layers) eval_layers ;;
    render-layers-more) render_layers_more ;; train-normals-more) train_normals_more ;;
    export-normals-more) export_normals_more ;;
    render-layers-more2) render_layers_more2 ;; train-normals-more2) train_normals_more2 ;;
    export-normals-more2) export_normals_more2 ;;
    train-intrinsic-more) train_intrinsic_more ;; export-intrinsic-more) export_intrinsic_more ;;
    train-intrinsic-level) train_intrinsic_level ;; export-intrinsic-level) export_intrinsic_level ;;
    train-intrinsic-level2) train_intrinsic_level2 ;; export-intrinsic-level2) export_intrinsic_level2 ;;
    photos-layers) photos_layers ;; light-fit-check) light_fit_check ;;
    train-intrinsic) train_intrinsic ;; export-intrinsic) export_intrinsic ;;
    train-depth) train_depth ;; export-depth) export_depth ;;
    render-rooms-held-out) render_rooms_held_out ;; eval-rooms) eval_rooms ;;
    eval-rooms-parts) eval_rooms_parts ;;
    eval-fine-shading) eval_fine_shading ;; level-floor) level_floor ;;
    render-lights) render_lights ;; render-lights-held-out) render_lights_held_out ;;
    train-light) train_light ;; export-light) export_light ;; eval-light) eval_light ;;
    prepare-reshade-layers) prepare_reshade_layers ;; train-reshade-layers) train_reshade_layers ;;
    export-reshade-layers) export_reshade_layers ;; eval-reshade-layers) eval_reshade_layers ;;
    *) echo "unknown step $s" >&2; exit 2 ;;
  esac
done
}
main "$@"; exit $?
