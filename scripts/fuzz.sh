#!/usr/bin/env bash
# Fuzzes every reader (fuzz/fuzz_targets/*) for SECONDS each (default 60) from the
# committed seed corpus (fuzz/corpus/<target>, read only: new inputs go to a scratch
# folder). libFuzzer flags: an input slower than 1 s is a hang, any allocation over
# 2 GiB or RSS over 2 GiB a failure. Prints one line per target and the total number
# of executions; exits 1 on the first crash, leaving its input in fuzz/artifacts/.
# Needs cargo-fuzz (installed here when missing) and RUSTC_BOOTSTRAP=1 for its
# unstable sanitizer flags on the stable toolchain.
set -euo pipefail
cd "$(dirname "$0")/../fuzz"
SECONDS_EACH=${1:-60}
export RUSTC_BOOTSTRAP=1 CARGO_TERM_COLOR=never
command -v cargo-fuzz >/dev/null 2>&1 || cargo install cargo-fuzz --locked
cargo fuzz build -O >/dev/null
total=0
for target in $(cargo fuzz list); do
  scratch=$(mktemp -d)
  log=$(mktemp)
  if ! cargo fuzz run -O "$target" "$scratch" "corpus/$target" -- \
      -max_total_time="$SECONDS_EACH" -timeout=1 -rss_limit_mb=2048 -malloc_limit_mb=2048 \
      -print_final_stats=1 >"$log" 2>&1; then
    tail -40 "$log"
    echo "FUZZ FAILURE in $target (input saved under fuzz/artifacts/$target/)" >&2
    exit 1
  fi
  runs=$(grep -m1 'stat::number_of_executed_units' "$log" | awk '{print $2}')
  rate=$(grep -m1 'stat::average_exec_per_sec' "$log" | awk '{print $2}')
  printf '%-14s %10s executions  %8s/s  %ss  ok\n' "$target" "$runs" "$rate" "$SECONDS_EACH"
  total=$((total + runs))
  rm -rf "$scratch" "$log"
done
echo "total executions: $total"
