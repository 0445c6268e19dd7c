#!/usr/bin/env bash
# The README's test command: installs the dependencies, builds the host release preset (warnings are
# errors) and runs every host test through CTest.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
preset="${1:-host-release}"
cmake --preset "$preset"
cmake --build --preset "$preset" -j "$(nproc)"
ctest --preset "$preset" -j "$(nproc)"
