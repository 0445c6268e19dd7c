#!/usr/bin/env bash
# Builds the libFuzzer targets (CMake preset "fuzz": clang++-14, ASan + UBSan) and runs the
# recording-reader fuzzer for a bounded time, starting from the seed corpus in
# fuzz/corpus/recording (read-only; new inputs go to build/fuzz/corpus/recording).
#
# Usage: fuzz/run.sh [SECONDS]      (default 60)
# Exit status: 0 when nothing was found; non-zero on a crash, sanitizer report, leak, timeout,
# out-of-memory or a build failure. Reproducers are kept in build/fuzz/artifacts/.
set -euo pipefail

seconds="${1:-60}"
if ! [[ "$seconds" =~ ^[0-9]+$ ]] || [ "$seconds" -lt 1 ]; then
  echo "usage: fuzz/run.sh [SECONDS]" >&2
  exit 2
fi

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
build="$root/build/fuzz"

# The preset instruments the fuzz target's own file; these flags also instrument the libraries it
# links (the reader itself) for coverage feedback and the sanitizers.
cmake --preset fuzz \
  -DCMAKE_CXX_FLAGS="-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=all" >/dev/null
cmake --build --preset fuzz --target fuzz_recording_reader

corpus="$build/corpus/recording"
artifacts="$build/artifacts"
mkdir -p "$corpus" "$artifacts"

export ASAN_OPTIONS="${ASAN_OPTIONS:-abort_on_error=1:detect_leaks=1}"
export UBSAN_OPTIONS="${UBSAN_OPTIONS:-halt_on_error=1:print_stacktrace=1}"

status=0
"$build/fuzz/fuzz_recording_reader" \
  -max_total_time="$seconds" \
  -timeout=10 \
  -rss_limit_mb=2048 \
  -max_len=70000 \
  -print_final_stats=1 \
  -artifact_prefix="$artifacts/" \
  "$corpus" "$root/fuzz/corpus/recording" || status=$?

if [ "$status" -ne 0 ]; then
  echo "fuzz/run.sh: fuzz_recording_reader found a problem (exit $status); reproducers:" >&2
  ls -l "$artifacts" >&2 || true
  echo "replay one with: $build/fuzz/fuzz_recording_reader ARTIFACT" >&2
fi
exit "$status"
