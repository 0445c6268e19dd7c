# Cross toolchain: 32-bit ARM Linux, hard-float (ARMv7 + VFPv3-D16, Debian "armhf"; 32-bit Raspberry
# Pi OS images on a Pi 2/3/4/Zero 2 W).
#
# Uses Debian 12's cross compiler (g++-arm-linux-gnueabihf) and the target's libraries from Debian
# multiarch (libgpiod-dev:armhf, libgtest-dev:armhf, ...; `scripts/install-deps.sh --cross`), so no
# separate sysroot is needed: headers live in /usr/include(/arm-linux-gnueabihf), libraries and their
# CMake/pkg-config files in /usr/lib/arm-linux-gnueabihf. Arch-independent headers (Eigen) are shared
# with the host.
#
# Optional: -DELBOWCAL_SYSROOT=/path/to/a/target/rootfs makes the compiler, CMake's find_* and
# pkg-config look there instead, and qemu load its libraries from it.
#
# Debian's armhf baseline (ARMv7-A, VFPv3-D16, Thumb-2) is the compiler's default: the binaries run on
# every armhf Debian/Raspberry Pi OS system. Tests run under qemu-arm, see docs/cross.md.
set(ELBOWCAL_CROSS_TRIPLET arm-linux-gnueabihf)
set(ELBOWCAL_CROSS_QEMU qemu-arm)
set(ELBOWCAL_CROSS_DEB_ARCH armhf)
set(CMAKE_SYSTEM_PROCESSOR arm)
# GCC 7.1 changed how 32-bit ARM passes small aggregates such as Fixed<24>; GCC notes it on every
# call (-Wpsabi). It only matters when linking against code built by GCC < 7.1, which never happens.
# GCC 12 at -O3 on 32-bit ARM reports a false -Wrestrict inside libstdc++'s std::string::insert
# (GCC PR 105329; host_tests/test_replay_cli.cpp), which -Werror turns into a build failure.
set(CMAKE_CXX_FLAGS_INIT "-Wno-psabi -Wno-restrict")
include("${CMAKE_CURRENT_LIST_DIR}/linux-gnu-cross.cmake")
