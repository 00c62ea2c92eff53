#!/usr/bin/env bash
# Runs every fuzz target (or the ones named) for SECONDS_EACH seconds each
# (default 1200, the reliability issue's 20 minutes) from the committed seeds
# plus the growing corpus in fuzz/corpus/ (ignored). JOBS libFuzzer workers
# per target (default 2: the machine's two cores); PARALLEL targets at once
# (default 1; PARALLEL=2 JOBS=1 runs the set in half the wall time, each
# target then on about one core). Crashes land in fuzz/artifacts/<target>/;
# each becomes a regression test under tests/ (README "Fuzzing"). Needs
# `cargo install cargo-fuzz` and the nightly toolchain. The last stats line
# of each run goes to fuzz/stats.txt.
#
#   fuzz/run.sh                                  # all targets, 20 minutes each
#   SECONDS_EACH=60 fuzz/run.sh decode_image light_json
#   PARALLEL=2 JOBS=1 fuzz/run.sh                # two at a time
set -euo pipefail
cd "$(dirname "$0")"
export each=${SECONDS_EACH:-1200}
export jobs=${JOBS:-2}
parallel=${PARALLEL:-1}
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(decode_image decode_mask project_file light_json albedo_edit config_toml onnx_model_tract onnx_model_ort)
# ONNX Runtime for onnx_model_ort: the CI's venv (.venv-tools) unless one is set.
if [ -z "${ORT_DYLIB_PATH:-}" ] && [ -z "${VIRTUAL_ENV:-}" ] && [ -d ../.venv-tools ]; then
  export VIRTUAL_ENV="$PWD/../.venv-tools"
fi
# Build every target once, before any runs in parallel.
cargo +nightly fuzz build -O >/dev/null

run_one() {
  local t=$1 extra=()
  if [ "$t" = onnx_model_ort ]; then
    if [ -z "${ORT_DYLIB_PATH:-}" ] && ! compgen -G "${VIRTUAL_ENV:-/nonexistent}/lib/python3*/site-packages/onnxruntime/capi/libonnxruntime.so*" >/dev/null; then
      echo "$t | skipped: no ONNX Runtime (set ORT_DYLIB_PATH or VIRTUAL_ENV)" | tee -a stats.txt
      return
    fi
    # ONNX Runtime is a prebuilt C++ library: its allocations alive at exit
    # are not the target's leaks, and it has no coverage instrumentation (the
    # edges counted are relight's and the ort crate's).
    extra=(-detect_leaks=0)
    export ASAN_OPTIONS="${ASAN_OPTIONS:+$ASAN_OPTIONS:}detect_leaks=0"  # the forked children too
  fi
  mkdir -p "corpus/$t" "artifacts/$t"
  echo "== $t (${each}s, $jobs jobs)" >&2
  local log="artifacts/$t/fuzz.log"
  # -fork: crashes do not stop the run; -ignore_crashes keeps fuzzing after one.
  cargo +nightly fuzz run -O "$t" "corpus/$t" "seeds/$t" -- \
    -max_total_time="$each" -fork="$jobs" -ignore_crashes=1 -timeout=10 -rss_limit_mb=2048 \
    -artifact_prefix="artifacts/$t/" "${extra[@]}" >"$log" 2>&1 || true
  # -fork prints "#N: cov: C ft: F corp: K exec/s: E oom/timeout/crash: a/b/c time: Ts".
  local last crashes
  last=$(grep -E '^#[0-9]+: cov:' "$log" | tail -1 || true)
  crashes=$(find "artifacts/$t" -name 'crash-*' -o -name 'timeout-*' -o -name 'oom-*' | wc -l)
  echo "$t | $last | artifacts: $crashes" | tee -a stats.txt
}
export -f run_one
printf '%s\n' "${targets[@]}" | xargs -P "$parallel" -I{} bash -c 'run_one {}'
