#!/usr/bin/env bash
# Runs every fuzz target (or those named) for SECONDS each on its saved corpus, two at a time,
# under nice. Skips with a message (exit 0) when the nightly toolchain is missing; installs
# cargo-fuzz (a pinned version) into target/tools when it is missing (about a minute). Any
# crash, timeout (> 10 s for one input) or RSS above 2 GB fails the run; the input is left in
# target/fuzz-artifacts/.
#
#   fuzz/run.sh 30                 # what .ci/run does
#   fuzz/run.sh 600 obj ply        # longer runs of some targets
#   FUZZ_NICE=5 fuzz/run.sh 660    # a long campaign with a fairer CPU share
#
# New inputs go to target/fuzz-corpus/<target>/ (the committed fuzz/corpus/ is only read);
# `fuzz/run.sh --merge` folds them, minimised, back into fuzz/corpus/.
set -euo pipefail
cd "$(dirname "$0")/.."

merge=0
if [ "${1:-}" = "--merge" ]; then
  merge=1
  shift
fi
secs="${1:-30}"
shift || true
parallel="${FUZZ_PARALLEL:-2}"
# Long campaigns beside other work may want a fairer share of the CPU than nice 19 gives.
niceness="${FUZZ_NICE:-19}"

if ! cargo +nightly --version >/dev/null 2>&1; then
  echo "fuzz: skipped (no nightly toolchain; rustup toolchain install nightly to run the fuzz targets)"
  exit 0
fi
export PATH="$PWD/target/tools/cargo-fuzz/bin:$PATH"
# One version, so a cargo-fuzz release cannot change what CI runs from one day to the next.
cargo_fuzz_version=0.13.2
if [ "$(cargo fuzz --version 2>/dev/null)" != "cargo-fuzz $cargo_fuzz_version" ]; then
  echo "fuzz: installing cargo-fuzz $cargo_fuzz_version into target/tools/cargo-fuzz"
  cargo +nightly install --quiet --locked --force cargo-fuzz --version "$cargo_fuzz_version" \
    --root target/tools/cargo-fuzz
fi

# The fuzz crate is its own workspace, so the root `cargo fmt --all` does not see it.
cargo fmt --manifest-path fuzz/Cargo.toml -- --check

# The fuzz crate's own Cargo.lock must hold what the crates it fuzzes now depend on: a stale one
# would be rewritten by the build below, with whatever versions are newest that day.
if ! fetch_err=$(cargo fetch --locked --manifest-path fuzz/Cargo.toml 2>&1); then
  echo "$fetch_err"
  if grep -q "lock file" <<<"$fetch_err"; then
    echo "fuzz/Cargo.lock is out of date: run 'cargo metadata --manifest-path fuzz/Cargo.toml --format-version 1 >/dev/null' and commit it"
  fi
  exit 1
fi

# No sanitizer: the code is safe Rust, so ASan would only slow executions; panics, aborts,
# timeouts and RSS are caught by libFuzzer itself. -a keeps overflow checks and debug
# assertions on, so arithmetic overflow on hostile input is a finding too.
build=(cargo +nightly fuzz build -s none -a --codegen-units 16 --target-dir target/fuzz)
nice -n 19 "${build[@]}"
bin=target/fuzz/x86_64-unknown-linux-gnu/release

targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
  mapfile -t targets < <(cargo +nightly fuzz list)
fi

run_one() {
  local t="$1"
  mkdir -p "target/fuzz-corpus/$t" "target/fuzz-artifacts/$t" target/fuzz-logs "fuzz/corpus/$t"
  if [ "$merge" = 1 ]; then
    # Minimise: a small set of inputs covering the edges either folder reaches. Set cover on
    # edges alone (-use_counters=0) keeps ~99.5% of the edges in a tenth of the files that
    # the default feature-preserving merge keeps, so the committed corpora stay ~2 MB.
    local fresh="target/fuzz-corpus/$t.min"
    rm -rf "$fresh" && mkdir -p "$fresh"
    nice -n 19 "$bin/$t" -set_cover_merge=1 -use_counters=0 -rss_limit_mb=2048 -timeout=10 \
      "$fresh" "fuzz/corpus/$t" \
      "target/fuzz-corpus/$t" >"target/fuzz-logs/$t.merge.log" 2>&1
    rm -rf "fuzz/corpus/$t" && mv "$fresh" "fuzz/corpus/$t"
    echo "fuzz $t: corpus minimised to $(ls "fuzz/corpus/$t" | wc -l) inputs"
    return
  fi
  local log="target/fuzz-logs/$t.log"
  # CPU seconds (user + sys) of the run, from bash's `time`: wall time says little on a busy
  # machine, and the issue counts CPU-hours.
  local TIMEFORMAT="%U %S"
  local cpu
  if { time nice -n "$niceness" "$bin/$t" "target/fuzz-corpus/$t" "fuzz/corpus/$t" -max_total_time="$secs" \
    -rss_limit_mb=2048 -timeout=10 -print_final_stats=1 \
    -artifact_prefix="target/fuzz-artifacts/$t/" >"$log" 2>&1; } 2>"$log.cpu"; then
    cpu=$(awk '{printf "%.0f", $1 + $2}' "$log.cpu")
    echo "fuzz $t: ok, $(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$') executions," \
      "$(grep -o 'cov: [0-9]*' "$log" | tail -1), $cpu CPU-s"
  else
    echo "fuzz $t: FAILED (log $log, input in target/fuzz-artifacts/$t/)"
    grep -E "panicked|ERROR|SUMMARY" "$log" | head -5
    return 1
  fi
}

failed=0
running=0
pids=()
for t in "${targets[@]}"; do
  run_one "$t" &
  pids+=($!)
  running=$((running + 1))
  if [ "$running" -ge "$parallel" ]; then
    wait "${pids[0]}" || failed=1
    pids=("${pids[@]:1}")
    running=$((running - 1))
  fi
done
for p in "${pids[@]}"; do
  wait "$p" || failed=1
done
exit "$failed"
