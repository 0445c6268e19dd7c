#!/usr/bin/env bash
# Instructions per tracker tick, counted by callgrind (stable on noisy machines, unlike times).
#   scripts/callgrind_tick.sh [BUILD_DIR] [M...]     default: build/host-release, M = 100 250 500 1000
set -euo pipefail
build="${1:-build/host-release}"; shift || true
windows=("$@"); [ ${#windows[@]} -gt 0 ] || windows=(100 250 500 1000)
ticks=2000
out=$(mktemp -d)
for m in "${windows[@]}"; do
  valgrind --tool=callgrind --instr-atstart=no --callgrind-out-file="$out/cg.$m" \
    "$build/benchmarks/bench_tick" --callgrind "$m" "$ticks" > /dev/null 2> "$out/log.$m"
  total=$(grep -E '^totals:' "$out/cg.$m" | tail -1 | awk '{print $2}')
  echo "M=$m: $((total / ticks)) instructions per tick ($total over $ticks ticks)"
done
rm -rf "$out"
