#!/usr/bin/env bash
# Fuzzes every reader (fuzz/fuzz_targets/*) for SECONDS each (default 60) from the
# committed seed corpus (fuzz/corpus/<target>, read only: new inputs go to a scratch
# folder), JOBS targets at a time (default: the number of cores), libFuzzer seed
# FUZZ_SEED (default 1), built with sanitizer FUZZ_SANITIZER (default none; address
# builds ASan in: 2.4 min more to build on 2 cores, and runs the targets 1.5-3x
# slower). An input slower than 1 s is a hang, RSS over 2 GiB (libFuzzer's limit) or
# one allocation over 2 GiB (the targets' allocator, fuzz/src/lib.rs; libFuzzer's
# -malloc_limit_mb too, under a sanitizer) a failure. Prints one line per target and
# the total number of executions; exits 1 on a crash, leaving its input in
# fuzz/artifacts/<target>/.
# Needs cargo-fuzz (installed here when missing) and RUSTC_BOOTSTRAP=1 for its
# unstable sanitizer flags on the stable toolchain.
# `scripts/fuzz.sh --build` only builds the targets (.ci/run builds them in the
# background while the tests run, then fuzzes).
set -euo pipefail
cd "$(dirname "$0")/../fuzz"
BUILD_ONLY=0
if [ "${1:-}" = --build ]; then
  BUILD_ONLY=1
  shift
fi
SECONDS_EACH=${1:-60}
case $SECONDS_EACH in
  '' | *[!0-9]*)
    echo "usage: scripts/fuzz.sh [--build] [SECONDS]" >&2
    exit 2
    ;;
esac
JOBS=${JOBS:-$(nproc 2>/dev/null || echo 2)}
# libFuzzer's own random seed, fixed so a run can be repeated (FUZZ_SEED=0: random).
FUZZ_SEED=${FUZZ_SEED:-1}
SANITIZER=${FUZZ_SANITIZER:-none}
export RUSTC_BOOTSTRAP=1 CARGO_TERM_COLOR=never
command -v cargo-fuzz >/dev/null 2>&1 || cargo install cargo-fuzz --locked
cargo fuzz build -O -s "$SANITIZER" >/dev/null
if [ "$BUILD_ONLY" = 1 ]; then
  exit 0
fi
logs=$(mktemp -d)
run_one() {
  local target=$1 scratch
  scratch=$(mktemp -d)
  if cargo fuzz run -O -s "$SANITIZER" "$target" "$scratch" "corpus/$target" -- \
      -max_total_time="$SECONDS_EACH" -seed="$FUZZ_SEED" -timeout=1 -rss_limit_mb=2048 -malloc_limit_mb=2048 \
      -print_final_stats=1 >"$logs/$target.log" 2>&1; then
    echo ok >"$logs/$target.status"
  else
    echo failed >"$logs/$target.status"
  fi
  rm -rf "$scratch"
}
targets=$(cargo fuzz list)
running=0
for target in $targets; do
  run_one "$target" &
  running=$((running + 1))
  if [ "$running" -ge "$JOBS" ]; then
    wait -n
    running=$((running - 1))
  fi
done
wait
total=0
status=0
for target in $targets; do
  if [ "$(cat "$logs/$target.status")" != ok ]; then
    tail -40 "$logs/$target.log"
    echo "FUZZ FAILURE in $target (input saved under fuzz/artifacts/$target/)" >&2
    status=1
    continue
  fi
  runs=$(grep -m1 'stat::number_of_executed_units' "$logs/$target.log" | awk '{print $2}')
  rate=$(grep -m1 'stat::average_exec_per_sec' "$logs/$target.log" | awk '{print $2}')
  printf '%-14s %10s executions  %8s/s  %ss  ok\n' "$target" "$runs" "$rate" "$SECONDS_EACH"
  total=$((total + runs))
done
rm -rf "$logs"
echo "total executions: $total"
exit $status
