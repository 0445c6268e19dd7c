#!/usr/bin/env bash
# Instructions per tracker tick, counted by callgrind (stable on noisy machines, unlike times).
#   scripts/callgrind_tick.sh [BUILD_DIR] [6d|9d|start|start-soft] [M...]
# default: build/host-release, 9d (simulated magnetometers), M = 100 250 500 1000.
# 6d: the same recording without magnetometer columns (the estimator also fits the heading offset).
# start: auto's start phase held for good (6D step plus the 9d filters and their window alongside).
# start-soft: the same with the soft-tissue low-pass engaged on both windows (TrackerParams::window_wobble_share 0).
set -euo pipefail
build="${1:-build/host-release}"; shift || true
mode=9d
if [ $# -gt 0 ] && { [ "$1" = 6d ] || [ "$1" = 9d ] || [ "$1" = start ] || [ "$1" = start-soft ]; }; then mode="$1"; shift; fi
windows=("$@"); [ ${#windows[@]} -gt 0 ] || windows=(100 250 500 1000)
ticks=2000
out=$(mktemp -d)
for m in "${windows[@]}"; do
  valgrind --tool=callgrind --instr-atstart=no --callgrind-out-file="$out/cg.$m" \
    "$build/benchmarks/bench_tick" --callgrind "$m" "$ticks" "$mode" > "$out/run.$m" 2> "$out/log.$m"
  total=$(grep -E '^totals:' "$out/cg.$m" | tail -1 | awk '{print $2}')
  echo "M=$m ($mode): $((total / ticks)) instructions per tick ($total over $ticks ticks; $(sed 's/^callgrind: //' "$out/run.$m"))"
done
rm -rf "$out"
