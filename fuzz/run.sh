#!/usr/bin/env bash
# Runs every fuzz target (or the ones named) for SECONDS each (default 1200,
# the issue's 20 minutes), one at a time on JOBS cores (default 2), from the
# committed seeds plus the growing corpus in fuzz/corpus/ (ignored). Crashes
# land in fuzz/artifacts/<target>/; each becomes a regression test under
# tests/ (see README "Fuzzing"). Needs `cargo install cargo-fuzz` and the
# nightly toolchain. The last stats line of each run goes to fuzz/stats.txt.
#
#   fuzz/run.sh                      # all targets, 20 minutes each
#   SECONDS_EACH=60 fuzz/run.sh decode_image light_json
set -euo pipefail
cd "$(dirname "$0")"
each=${SECONDS_EACH:-1200}
jobs=${JOBS:-2}
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(decode_image decode_mask project_file light_json config_toml onnx_model_tract onnx_model_ort)
for t in "${targets[@]}"; do
  mkdir -p "corpus/$t" "artifacts/$t"
  echo "== $t (${each}s, $jobs jobs)" >&2
  log="artifacts/$t/fuzz.log"
  # -fork: crashes do not stop the run; -ignore_crashes keeps fuzzing after one.
  cargo +nightly fuzz run -O "$t" "corpus/$t" "seeds/$t" -- \
    -max_total_time="$each" -fork="$jobs" -ignore_crashes=1 -timeout=10 -rss_limit_mb=2048 \
    -artifact_prefix="artifacts/$t/" >"$log" 2>&1 || true
  # -fork prints "#N: cov: C ft: F corp: K exec/s: E oom/timeout/crash: a/b/c time: Ts".
  last=$(grep -E '^#[0-9]+: cov:' "$log" | tail -1 || true)
  crashes=$(find "artifacts/$t" -name 'crash-*' -o -name 'timeout-*' -o -name 'oom-*' | wc -l)
  echo "$t | $last | artifacts: $crashes" | tee -a stats.txt
done
