# The part shared by the cross toolchain files: they set ELBOWCAL_CROSS_TRIPLET, _QEMU, _DEB_ARCH and
# CMAKE_SYSTEM_PROCESSOR, then include this file.
set(CMAKE_SYSTEM_NAME Linux)

set(ELBOWCAL_SYSROOT "" CACHE PATH "Optional target root file system (empty: Debian multiarch on this machine)")
# Toolchain files are re-read in every try_compile project: pass the variables on.
list(APPEND CMAKE_TRY_COMPILE_PLATFORM_VARIABLES ELBOWCAL_SYSROOT)

set(CMAKE_C_COMPILER ${ELBOWCAL_CROSS_TRIPLET}-gcc)
set(CMAKE_CXX_COMPILER ${ELBOWCAL_CROSS_TRIPLET}-g++)
# Debian multiarch lib dir (find_library, find_package config files under lib/<triplet>/cmake).
set(CMAKE_LIBRARY_ARCHITECTURE ${ELBOWCAL_CROSS_TRIPLET})

if(ELBOWCAL_SYSROOT)
  set(CMAKE_SYSROOT "${ELBOWCAL_SYSROOT}")
  set(_elbowcal_target_root "${ELBOWCAL_SYSROOT}")
  set(_elbowcal_qemu_prefix "${ELBOWCAL_SYSROOT}")
else()
  set(_elbowcal_target_root "")
  # qemu loads the target's dynamic loader and libc from Debian multiarch (libc6:<arch>, installed
  # with libc6-dev:<arch>): /lib/ld-linux-*.so -> /lib/<triplet>/. Not -L /usr/<triplet>: the cross
  # compiler's libc6-<arch>-cross has a dynamic loader there, but the host's ld.so.cache then makes it
  # load libc.so.6 from /lib/<triplet> (libc6:<arch>, another glibc build), and that mismatched pair
  # hangs in the first pthread_create (docs/cross.md, "Findings").
  set(_elbowcal_qemu_prefix "/")
endif()

# find_*: libraries and packages only from the target (a host x86 libgtest must never be picked up),
# programs only from the host.
set(CMAKE_FIND_ROOT_PATH "${_elbowcal_target_root}/usr/${ELBOWCAL_CROSS_TRIPLET}")
if(ELBOWCAL_SYSROOT)
  list(APPEND CMAKE_FIND_ROOT_PATH "${ELBOWCAL_SYSROOT}")
else()
  list(APPEND CMAKE_FIND_ROOT_PATH "/")
endif()
set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_PACKAGE ONLY)

# pkg-config (libgpiod, tomlplusplus): the target's .pc files only, never the host's.
set(ENV{PKG_CONFIG_LIBDIR}
    "${_elbowcal_target_root}/usr/lib/${ELBOWCAL_CROSS_TRIPLET}/pkgconfig:${_elbowcal_target_root}/usr/share/pkgconfig")
set(ENV{PKG_CONFIG_PATH} "")
set(ENV{PKG_CONFIG_SYSROOT_DIR} "${_elbowcal_target_root}")

# Run target binaries (tests, gtest discovery) under Debian's qemu-user. -L: the root in which the
# target's /lib/ld-linux-*.so and libraries are looked up first (the sysroot, or / for multiarch);
# everything else falls back to the host paths, which hold the multiarch libraries (/usr/lib/<triplet>).
set(CMAKE_CROSSCOMPILING_EMULATOR "${ELBOWCAL_CROSS_QEMU};-L;${_elbowcal_qemu_prefix}")

# What the packaging needs to know (cmake/Packaging.cmake).
set(ELBOWCAL_DEB_ARCHITECTURE ${ELBOWCAL_CROSS_DEB_ARCH})
