#!/usr/bin/env bash
# Installs every Debian 12 package that the README's commands (scripts/demo.sh, scripts/test.sh), the
# build and the tools they call need. Idempotent: packages already present are not
# touched, and apt-get update runs only when something is missing.
#   scripts/install-deps.sh            host build, tests, benchmarks, fuzzing
#   scripts/install-deps.sh --cross    also the aarch64/armhf cross toolchains and qemu-user
set -euo pipefail

HOST_PACKAGES=(
  cmake ninja-build g++ pkg-config
  libeigen3-dev          # core/ linear algebra (fixed-size types only)
  libgtest-dev libgmock-dev
  libbenchmark-dev       # benchmarks/
  libgpiod-dev           # hal/ GPIO (v1.6 API on Debian 12)
  libtomlplusplus-dev    # elbowd config parser
  libmicrohttpd-dev      # elbowd's live web view (HTTP server)
  libhdf5-dev            # elbow-broad only (host tool, never the firmware)
  clang-14 libclang-rt-14-dev   # libFuzzer target for the CSV reader
  valgrind               # callgrind instruction counts
  python3                # scripts/*.py (demo's table, rig_report test, reports)
  python3-numpy python3-matplotlib   # elbow-plot (tools/plot): demo's figure, the plot_* tests
  dpkg-dev file          # cpack's DEB generator: dpkg-shlibdeps, and file to find the ELF binaries
  pybind11-dev python3-dev python3-pytest   # the Python module elbowcal (python/) and its pytest suite
  python3-h5py           # python/ tests: the OrientationFilter against elbow-broad on a BROAD trial
  chromium               # headless: the live view's page test (live_view_page)
)
CROSS_ARCHES=(arm64 armhf)
CROSS_PACKAGES=(qemu-user g++-aarch64-linux-gnu g++-arm-linux-gnueabihf)
CROSS_LIBS=(libgpiod-dev libgtest-dev libgmock-dev libtomlplusplus-dev libmicrohttpd-dev libstdc++6 libc6-dev)

want_cross=0
for arg in "$@"; do
  case "$arg" in
    --cross) want_cross=1 ;;
    -h|--help) sed -n '2,6p' "$0"; exit 0 ;;
    *) echo "install-deps.sh: unknown option '$arg' (try --help)" >&2; exit 2 ;;
  esac
done

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi

missing=()
need() {  # need PKG...: collect the packages that are not installed yet
  local p
  for p in "$@"; do
    if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
      missing+=("$p")
    fi
  done
}

need "${HOST_PACKAGES[@]}"
if [ "$want_cross" = 1 ]; then
  for arch in "${CROSS_ARCHES[@]}"; do
    if ! dpkg --print-foreign-architectures | grep -qx "$arch"; then
      echo "install-deps.sh: adding foreign architecture $arch"
      $SUDO dpkg --add-architecture "$arch"
      added_arch=1
    fi
  done
  need "${CROSS_PACKAGES[@]}"
  for arch in "${CROSS_ARCHES[@]}"; do
    for lib in "${CROSS_LIBS[@]}"; do need "$lib:$arch"; done
  done
fi

if [ "${#missing[@]}" -eq 0 ] && [ -z "${added_arch:-}" ]; then
  echo "install-deps.sh: all packages present"
  exit 0
fi
echo "install-deps.sh: installing ${missing[*]:-}"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
if [ "${#missing[@]}" -gt 0 ]; then
  $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi
