# Debian package (CPack DEB): elbowcal_<version>_<arch>.deb with elbowd, elbow-replay, elbow-sim,
# elbow-convert, the systemd unit, the udev rule, the sysusers entry and /etc/elbowd/elbowd.toml (a conffile).
# The install() rules live next to their targets (tools/, firmware/); this file only describes the
# package, writes its maintainer scripts and registers the package test (scripts/package.sh).
#
#   cmake --preset amd64-package && cmake --build --preset amd64-package && cpack --preset amd64-package
#   (or aarch64-release / armhf-release; scripts/package.sh does all three; docs/flashing.md)
#
# Package builds must be configured with CMAKE_INSTALL_PREFIX=/usr (the presets do): GNUInstallDirs then
# puts the config in /etc instead of /usr/local/etc.

# Debian architecture of the target: the toolchain file says so for cross builds; otherwise ask dpkg.
if(NOT ELBOWCAL_DEB_ARCHITECTURE)
  find_program(ELBOWCAL_DPKG dpkg)
  if(ELBOWCAL_DPKG AND NOT CMAKE_CROSSCOMPILING)
    execute_process(COMMAND "${ELBOWCAL_DPKG}" --print-architecture
                    OUTPUT_VARIABLE ELBOWCAL_DEB_ARCHITECTURE OUTPUT_STRIP_TRAILING_WHITESPACE)
  elseif(CMAKE_SYSTEM_PROCESSOR MATCHES "^(aarch64|arm64)$")
    set(ELBOWCAL_DEB_ARCHITECTURE arm64)
  elseif(CMAKE_SYSTEM_PROCESSOR MATCHES "^arm")
    set(ELBOWCAL_DEB_ARCHITECTURE armhf)
  elseif(CMAKE_SYSTEM_PROCESSOR MATCHES "^(x86_64|AMD64)$")
    set(ELBOWCAL_DEB_ARCHITECTURE amd64)
  else()
    message(FATAL_ERROR "Packaging: no Debian architecture for CMAKE_SYSTEM_PROCESSOR "
                        "'${CMAKE_SYSTEM_PROCESSOR}'; set ELBOWCAL_DEB_ARCHITECTURE")
  endif()
endif()
# The multiarch triplet whose libraries the binaries link (dpkg-shlibdeps, the package test).
if(CMAKE_LIBRARY_ARCHITECTURE)
  set(ELBOWCAL_DEB_MULTIARCH "${CMAKE_LIBRARY_ARCHITECTURE}")
else()
  set(ELBOWCAL_DEB_MULTIARCH "")
endif()

if(NOT CMAKE_INSTALL_PREFIX STREQUAL "/usr")
  message(STATUS "Packaging: CMAKE_INSTALL_PREFIX is ${CMAKE_INSTALL_PREFIX}, not /usr: the .deb would "
                 "carry ${CMAKE_INSTALL_PREFIX}/etc; package from a preset (amd64-package, aarch64-release, "
                 "armhf-release). The package test skips in this build.")
endif()

# The service user and the files the maintainer scripts know by name (firmware/deploy/).
set(ELBOWCAL_SERVICE_USER elbowd)
set(ELBOWCAL_SERVICE_GROUPS "gpio i2c spi")
set(ELBOWCAL_CONFFILE /etc/elbowd/elbowd.toml)

# Documentation next to the binaries (the unit's Documentation= points at firmware.md).
file(GLOB _elbowcal_docs CONFIGURE_DEPENDS "${CMAKE_SOURCE_DIR}/docs/*.md")
install(FILES ${_elbowcal_docs} "${CMAKE_SOURCE_DIR}/README.md" DESTINATION share/doc/elbowcal)

# --- Maintainer scripts. POSIX sh, set -e, every dpkg action handled. They honour DPKG_ROOT (dpkg
# --root with --force-script-chrootless), which the package test uses to install into a throw-away
# root: nothing then touches the running system (no systemctl, no udevadm).
set(_deb_dir "${CMAKE_BINARY_DIR}/packaging/deb")
file(MAKE_DIRECTORY "${_deb_dir}")

file(CONFIGURE OUTPUT "${_deb_dir}/postinst" @ONLY CONTENT [=[#!/bin/sh
# elbowcal postinst: the service user @ELBOWCAL_SERVICE_USER@ in the device groups @ELBOWCAL_SERVICE_GROUPS@ (each created
# when missing), then systemd and udev reload. Idempotent. The raw-log directory /var/lib/elbowd is
# the unit's StateDirectory: systemd creates it for the user; upgrades never touch it.
set -e

user=@ELBOWCAL_SERVICE_USER@
groups="@ELBOWCAL_SERVICE_GROUPS@"
root="${DPKG_ROOT:-}"

has_entry() {  # has_entry passwd|group NAME
  if [ -n "$root" ]; then
    grep -q "^$2:" "$root/etc/$1" 2>/dev/null
  else
    getent "$1" "$2" >/dev/null
  fi
}
member_of() {  # member_of GROUP: is $user listed in GROUP?
  if [ -n "$root" ]; then
    grep "^$1:" "$root/etc/group" | cut -d: -f4 | tr ',' '\n' | grep -qx "$user"
  else
    getent group "$1" | cut -d: -f4 | tr ',' '\n' | grep -qx "$user"
  fi
}

create_service_user() {
  if command -v systemd-sysusers >/dev/null 2>&1 && [ -f "$root/usr/lib/sysusers.d/elbowd.conf" ]; then
    systemd-sysusers ${root:+--root="$root"} elbowd.conf
  fi
  # Without systemd-sysusers, or a user left from an older install: the same with shadow's tools.
  for g in $groups; do
    has_entry group "$g" || groupadd ${root:+--prefix "$root"} --system "$g"
  done
  if ! has_entry passwd "$user"; then
    has_entry group "$user" || groupadd ${root:+--prefix "$root"} --system "$user"
    useradd ${root:+--prefix "$root"} --system --gid "$user" --home-dir /var/lib/elbowd --no-create-home \
      --shell /usr/sbin/nologin --comment "elbowcal elbow-angle daemon" "$user"
  fi
  for g in $groups; do
    member_of "$g" || usermod ${root:+--prefix "$root"} --append --groups "$g" "$user"
  done
}

case "$1" in
  configure)
    create_service_user
    if [ -z "$root" ]; then
      if [ -d /run/systemd/system ]; then
        systemctl daemon-reload || true
        # Upgrade ($2 = the old version): a running elbowd restarts on the new binary. The config is
        # a conffile and the raw logs are the StateDirectory: both stay.
        if [ -n "$2" ]; then systemctl try-restart elbowd.service || true; fi
      fi
      if command -v udevadm >/dev/null 2>&1 && [ -d /run/udev ]; then
        udevadm control --reload-rules || true
        udevadm trigger --action=change --subsystem-match=i2c-dev --subsystem-match=spidev \
          --subsystem-match=gpio || true
      fi
    fi
    ;;
  abort-upgrade|abort-remove|abort-deconfigure)
    ;;
  *)
    echo "elbowcal postinst: unknown action '$1'" >&2
    exit 1
    ;;
esac
exit 0
]=])

file(CONFIGURE OUTPUT "${_deb_dir}/prerm" @ONLY CONTENT [=[#!/bin/sh
# elbowcal prerm: stop elbowd before its files go away. An upgrade keeps it running; the new postinst
# restarts it (so the gap in the data is one restart, not a whole unpack).
set -e
case "$1" in
  remove|deconfigure)
    if [ -z "${DPKG_ROOT:-}" ] && [ -d /run/systemd/system ]; then
      systemctl stop elbowd.service || true
    fi
    ;;
  upgrade|failed-upgrade)
    ;;
  *)
    echo "elbowcal prerm: unknown action '$1'" >&2
    exit 1
    ;;
esac
exit 0
]=])

file(CONFIGURE OUTPUT "${_deb_dir}/postrm" @ONLY CONTENT [=[#!/bin/sh
# elbowcal postrm. Purge removes the config (dpkg does, it is a conffile), the unit's enablement link
# and local drop-ins. It keeps the raw logs in /var/lib/elbowd (measurements, not configuration) and
# the system user (Debian practice: files owned by it may remain).
set -e
root="${DPKG_ROOT:-}"
case "$1" in
  purge)
    rm -f "$root/etc/systemd/system/multi-user.target.wants/elbowd.service"
    rm -rf "$root/etc/systemd/system/elbowd.service.d"
    rmdir "$root/etc/elbowd" 2>/dev/null || true
    ;;
  remove|upgrade|failed-upgrade|abort-install|abort-upgrade|disappear)
    ;;
  *)
    echo "elbowcal postrm: unknown action '$1'" >&2
    exit 1
    ;;
esac
if [ -z "$root" ] && [ -d /run/systemd/system ] && { [ "$1" = remove ] || [ "$1" = purge ]; }; then
  systemctl daemon-reload || true
fi
exit 0
]=])

file(WRITE "${_deb_dir}/conffiles" "${ELBOWCAL_CONFFILE}\n")

# --- CPack.
set(CPACK_GENERATOR DEB)
set(CPACK_PACKAGE_NAME elbowcal)
set(CPACK_PACKAGE_VERSION "${PROJECT_VERSION}")
set(CPACK_PACKAGE_VENDOR "elbowcal")
set(CPACK_PACKAGE_CONTACT "elbowcal maintainers <elbowcal@localhost>")
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY
    "self-calibrating elbow angles from two IMUs (daemon and host tools)")
set(CPACK_PACKAGE_DESCRIPTION
    "elbowd reads two IMUs (upper arm, forearm) at 100 Hz, calibrates the elbow's flexion and
pronation axes from ordinary motion and prints flexion/extension and pronation/supination
angles. elbow-replay runs the same core on a recording; elbow-sim writes simulated recordings;
elbow-convert turns Movella DOT and other CSV files into recordings.")
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
set(CPACK_STRIP_FILES ON)

set(CPACK_DEBIAN_PACKAGE_ARCHITECTURE "${ELBOWCAL_DEB_ARCHITECTURE}")
set(CPACK_DEBIAN_FILE_NAME "elbowcal_${PROJECT_VERSION}_${ELBOWCAL_DEB_ARCHITECTURE}.deb")
set(CPACK_DEBIAN_PACKAGE_SECTION misc)
set(CPACK_DEBIAN_PACKAGE_PRIORITY optional)
# passwd: groupadd/useradd/usermod in the postinst (fallback when systemd-sysusers is missing).
set(CPACK_DEBIAN_PACKAGE_DEPENDS "passwd")
set(CPACK_DEBIAN_PACKAGE_RECOMMENDS "systemd, udev")
# Library dependencies from the binaries. For a cross build dpkg-shlibdeps finds the target's libraries
# through dpkg-architecture (DEB_HOST_ARCH, set in the CPack project config below) in the multiarch dirs,
# and their versions in the :arm64/:armhf packages' symbols files (scripts/install-deps.sh --cross).
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
set(CPACK_DEBIAN_PACKAGE_CONTROL_EXTRA
    "${_deb_dir}/postinst;${_deb_dir}/prerm;${_deb_dir}/postrm;${_deb_dir}/conffiles")
set(CPACK_DEBIAN_PACKAGE_CONTROL_STRICT_PERMISSION ON)

# Read by cpack at package time: the environment for dpkg-shlibdeps (a child of cpack) and the
# cross objdump it calls.
set(CPACK_PROJECT_CONFIG_FILE "${CMAKE_BINARY_DIR}/packaging/CPackProjectConfig.cmake")
file(CONFIGURE OUTPUT "${CPACK_PROJECT_CONFIG_FILE}" @ONLY CONTENT [=[
# Generated by cmake/Packaging.cmake.
set(ENV{DEB_HOST_ARCH} "@ELBOWCAL_DEB_ARCHITECTURE@")
if("@ELBOWCAL_DEB_MULTIARCH@" STREQUAL "")
else()
  set(ENV{DEB_HOST_MULTIARCH} "@ELBOWCAL_DEB_MULTIARCH@")
endif()
]=])

include(CPack)

# --- The package test: builds the .deb with cpack, checks it with dpkg-deb -I/-c/-e, installs it into
# a throw-away root with dpkg --root, and runs the installed elbowd --check-config on the installed
# config (under the emulator for cross builds). Exit 77 (skip) without dpkg-deb or with a non-/usr prefix.
if(ELBOWCAL_BUILD_TESTS)
  set(_emulator "")
  if(CMAKE_CROSSCOMPILING_EMULATOR)
    list(JOIN CMAKE_CROSSCOMPILING_EMULATOR " " _emulator)
  endif()
  add_test(NAME package_deb
           COMMAND bash "${CMAKE_SOURCE_DIR}/scripts/package.sh" --ctest
                   --build-dir "${CMAKE_BINARY_DIR}" --arch "${ELBOWCAL_DEB_ARCHITECTURE}"
                   --prefix "${CMAKE_INSTALL_PREFIX}" --emulator "${_emulator}")
  set_tests_properties(package_deb PROPERTIES SKIP_RETURN_CODE 77 LABELS "package" TIMEOUT 600
                       RUN_SERIAL TRUE)
endif()
