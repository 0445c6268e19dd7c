# Cross toolchain: 64-bit ARM Linux (Raspberry Pi Zero 2 W / 3 / 4 / 5, CM4 on a 64-bit image).
#
# Uses Debian 12's cross compiler (g++-aarch64-linux-gnu) and the target's libraries from Debian
# multiarch (libgpiod-dev:arm64, libgtest-dev:arm64, ...; `scripts/install-deps.sh --cross`), so no
# separate sysroot is needed: headers live in /usr/include(/aarch64-linux-gnu), libraries and their
# CMake/pkg-config files in /usr/lib/aarch64-linux-gnu. Arch-independent headers (Eigen) are shared
# with the host.
#
# Optional: -DELBOWCAL_SYSROOT=/path/to/a/target/rootfs (e.g. a mounted Raspberry Pi OS image) makes
# the compiler, CMake's find_* and pkg-config look there instead, and qemu load its libraries from it.
#
# Tests run under qemu-user (CMAKE_CROSSCOMPILING_EMULATOR), see docs/cross.md.
set(ELBOWCAL_CROSS_TRIPLET aarch64-linux-gnu)
set(ELBOWCAL_CROSS_QEMU qemu-aarch64)
set(ELBOWCAL_CROSS_DEB_ARCH arm64)
set(CMAKE_SYSTEM_PROCESSOR aarch64)
include("${CMAKE_CURRENT_LIST_DIR}/linux-gnu-cross.cmake")
