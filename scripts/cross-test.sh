#!/usr/bin/env bash
# Cross-builds the whole tree for the wearable's CPU and runs the complete host_tests suite there,
# under qemu-user, through CTest (docs/cross.md).
#
#   scripts/cross-test.sh aarch64|armhf [--build-only] [--build-dir DIR] [-j N] [-- CTEST_ARGS...]
#
# aarch64: preset aarch64-release (toolchains/aarch64-linux-gnu.cmake), tests under qemu-aarch64;
# armhf:   preset armhf-release (toolchains/arm-linux-gnueabihf.cmake), tests under qemu-arm.
# Default build directory: build/<preset> (the preset's). Needs `scripts/install-deps.sh --cross`.
# Prints the configure, build and test wall times. Exit status: that of the failing step.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
src="$(cd "$here/.." && pwd)"

usage() { sed -n '2,10p' "$0"; }
die() { echo "cross-test.sh: $*" >&2; exit 2; }

target="${1:-}"
[ -n "$target" ] || { usage >&2; exit 2; }
shift
case "$target" in
  aarch64|arm64) preset=aarch64-release; triplet=aarch64-linux-gnu; qemu=qemu-aarch64 ;;
  armhf|arm) preset=armhf-release; triplet=arm-linux-gnueabihf; qemu=qemu-arm ;;
  -h|--help) usage; exit 0 ;;
  *) die "unknown target '$target' (aarch64 or armhf)" ;;
esac

build_only=0
build_dir="$src/build/$preset"
jobs="${JOBS:-2}"
ctest_args=()
while [ $# -gt 0 ]; do
  case "$1" in
    --build-only) build_only=1; shift ;;
    --build-dir) build_dir="${2:?--build-dir needs a directory}"; shift 2 ;;
    -j) jobs="${2:?-j needs a number}"; shift 2 ;;
    -j*) jobs="${1#-j}"; shift ;;
    --) shift; ctest_args=("$@"); break ;;
    *) die "unknown option '$1'" ;;
  esac
done

# The cross packages, named so that a missing one says what to install.
missing=()
command -v "$triplet-g++" >/dev/null || missing+=("g++-$triplet")
[ "$build_only" = 1 ] || command -v "$qemu" >/dev/null || missing+=(qemu-user)
for f in "/usr/lib/$triplet/libgtest.a" "/usr/lib/$triplet/pkgconfig/libgpiod.pc" \
         "/usr/lib/$triplet/pkgconfig/libmicrohttpd.pc" \
         "/usr/lib/$triplet/cmake/tomlplusplus"; do
  [ -e "$f" ] || missing+=("$f")
done
if [ ${#missing[@]} -gt 0 ]; then
  die "missing ${missing[*]}: run 'bash scripts/install-deps.sh --cross'"
fi

now() { date +%s.%N; }
elapsed() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.1f", b - a }'; }

mkdir -p "$build_dir"
t0="$(now)"
(cd "$src" && cmake --preset "$preset" -B "$build_dir") > "$build_dir/configure.log" 2>&1 ||
  { cat "$build_dir/configure.log" >&2; die "configure failed"; }
t1="$(now)"
echo "cross-test.sh: $target configure $(elapsed "$t0" "$t1") s ($build_dir)"
cmake --build "$build_dir" -j "$jobs"
t2="$(now)"
echo "cross-test.sh: $target build $(elapsed "$t1" "$t2") s (-j $jobs)"
if [ "$build_only" = 1 ]; then
  exit 0
fi

status=0
ctest --test-dir "$build_dir" -j "$jobs" --output-on-failure --no-tests=error "${ctest_args[@]}" || status=$?
t3="$(now)"
echo "cross-test.sh: $target tests under $qemu $(elapsed "$t2" "$t3") s (-j $jobs), exit $status"
echo "cross-test.sh: $target total $(elapsed "$t0" "$t3") s"
exit "$status"
