#!/usr/bin/env bash
# Builds and checks the Debian packages (docs/flashing.md).
#
#   scripts/package.sh [amd64|arm64|armhf ...]   configure + build the preset (amd64-package,
#                                                aarch64-release, armhf-release), run cpack, check the
#                                                .deb; default: all three. Packages end up in dist/.
#   scripts/package.sh --verify DEB [--emulator "qemu-aarch64 -L /"]
#                                                check an existing package
#   scripts/package.sh --ctest --build-dir DIR --arch ARCH --prefix PREFIX [--emulator CMD]
#                                                the CTest test package_deb (cmake/Packaging.cmake)
#
# The check: dpkg-deb -I (name, version, architecture, a Depends entry for every shared library the
# binaries need, found with dpkg -S in the target's multiarch dir), dpkg-deb -c (the files, nothing in
# /usr/local), dpkg-deb -e (conffiles, maintainer scripts), the ELF machine of every binary; then an
# install into a throw-away root with dpkg --root (maintainer scripts run with DPKG_ROOT, so the
# service user is created in that root, never on this machine), the installed elbowd --check-config
# on the installed default config (under the emulator for a foreign architecture), a reinstall that
# keeps a locally edited config and a raw log, remove (config kept) and purge (config gone, raw log
# kept). Exit 0: all good; 1: a check failed (each failure is printed); 77: cannot run (no dpkg-deb).
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
src="$(cd "$here/.." && pwd)"
jobs="${JOBS:-2}"

die() { echo "package.sh: $*" >&2; exit 1; }
skip() { echo "package.sh: SKIP: $*" >&2; exit 77; }

failures=0
fail() { echo "FAIL: $*" >&2; failures=$((failures + 1)); }
pass() { echo "ok: $*"; }

# --- verify_deb DEB ARCH EMULATOR ----------------------------------------------------------------
verify_deb() {
  local deb="$1" arch="$2" emulator="$3"
  local tmp
  tmp="$(mktemp -d /tmp/elbowcal-pkg.XXXXXX)"
  # shellcheck disable=SC2064
  trap "rm -rf '$tmp'" RETURN
  [ -f "$deb" ] || { fail "no package at $deb"; return; }
  echo "== checking $deb (architecture $arch)"

  local name
  name="$(basename "$deb")"
  [[ "$name" =~ ^elbowcal_[0-9][0-9A-Za-z.+~-]*_${arch}\.deb$ ]] || fail "file name $name is not elbowcal_<version>_${arch}.deb"
  local version="${name#elbowcal_}"
  version="${version%_"${arch}".deb}"

  # dpkg-deb -I: control fields.
  local field
  field() { dpkg-deb -f "$deb" "$1" 2>/dev/null || true; }
  [ "$(field Package)" = elbowcal ] || fail "Package is '$(field Package)', not elbowcal"
  [ "$(field Version)" = "$version" ] || fail "Version '$(field Version)' does not match the file name ($version)"
  [ "$(field Architecture)" = "$arch" ] || fail "Architecture is '$(field Architecture)', not $arch"
  [ -n "$(field Maintainer)" ] || fail "no Maintainer field"
  local depends
  depends="$(field Depends)"
  echo "   Depends: $depends"
  dpkg-deb -I "$deb" > "$tmp/info.txt" || fail "dpkg-deb -I failed"
  # The live view's HTTP server (dpkg-shlibdeps finds it from elbowd's NEEDED entries).
  case "$depends" in *libmicrohttpd*) ;; *) fail "Depends lacks libmicrohttpd: $depends" ;; esac

  # dpkg-deb -c: the file list.
  dpkg-deb -c "$deb" > "$tmp/contents.txt" || fail "dpkg-deb -c failed"
  local path
  for path in ./usr/bin/elbowd ./usr/bin/elbow-replay ./usr/bin/elbow-sim ./etc/elbowd/elbowd.toml \
              ./usr/lib/udev/rules.d/60-elbowcal.rules ./usr/lib/sysusers.d/elbowd.conf \
              ./usr/lib/systemd/system/elbowd.service ./usr/share/elbowcal/web/index.html \
              ./usr/share/elbowcal/web/app.js ./usr/share/elbowcal/web/style.css; do
    # /lib and /usr/lib are the same directory on Debian 12 (merged /usr): accept either.
    local alt="${path/#.\/usr\/lib\//./lib/}"
    if ! awk '{print $6}' "$tmp/contents.txt" | grep -qxF -e "$path" -e "$alt"; then
      fail "$path missing from the package"
    fi
  done
  if awk '{print $6}' "$tmp/contents.txt" | grep -q '^\./usr/local/'; then
    fail "files under /usr/local (configure with CMAKE_INSTALL_PREFIX=/usr): $(grep -c /usr/local/ "$tmp/contents.txt")"
  fi
  local bin
  for bin in elbowd elbow-replay elbow-sim; do
    grep -E "^-rwxr-xr-x root/root .* \./usr/bin/$bin\$" "$tmp/contents.txt" >/dev/null ||
      fail "/usr/bin/$bin is not -rwxr-xr-x root/root"
  done
  grep -E '^-rw-r--r-- root/root .* \./etc/elbowd/elbowd\.toml$' "$tmp/contents.txt" >/dev/null ||
    fail "/etc/elbowd/elbowd.toml is not -rw-r--r-- root/root"

  # dpkg-deb -e: conffiles and maintainer scripts.
  dpkg-deb -e "$deb" "$tmp/control" || fail "dpkg-deb -e failed"
  if [ -f "$tmp/control/conffiles" ]; then
    grep -qxF /etc/elbowd/elbowd.toml "$tmp/control/conffiles" || fail "/etc/elbowd/elbowd.toml is not a conffile"
    local c
    while read -r c; do
      [ -z "$c" ] && continue
      awk '{print $6}' "$tmp/contents.txt" | grep -qxF ".$c" || fail "conffile $c is not in the package"
    done < "$tmp/control/conffiles"
  else
    fail "no conffiles in the control archive"
  fi
  local script
  for script in postinst prerm postrm; do
    if [ -f "$tmp/control/$script" ]; then
      [ -x "$tmp/control/$script" ] || fail "$script is not executable"
      sh -n "$tmp/control/$script" || fail "$script: shell syntax error"
    else
      fail "no $script"
    fi
  done

  # Unpack: the binaries are for the package's architecture, and Depends covers their libraries.
  dpkg-deb -x "$deb" "$tmp/x" || fail "dpkg-deb -x failed"
  local machine triplet
  case "$arch" in
    amd64) machine="Advanced Micro Devices X86-64"; triplet=x86_64-linux-gnu ;;
    arm64) machine="AArch64"; triplet=aarch64-linux-gnu ;;
    armhf) machine="ARM"; triplet=arm-linux-gnueabihf ;;
    *) fail "unknown architecture $arch"; return ;;
  esac
  local soname owner pkg dir
  for bin in "$tmp"/x/usr/bin/*; do
    [ "$(readelf -h "$bin" | sed -n 's/^ *Machine: *//p')" = "$machine" ] ||
      fail "$(basename "$bin") is not a $machine binary"
    for soname in $(readelf -d "$bin" | sed -n 's/.*(NEEDED).*\[\(.*\)\]/\1/p'); do
      owner=""
      for dir in "/lib/$triplet" "/usr/lib/$triplet"; do
        owner="$(dpkg -S "$dir/$soname" 2>/dev/null | head -n1 || true)"
        [ -n "$owner" ] && break
      done
      if [ -z "$owner" ]; then
        fail "$(basename "$bin") needs $soname, which no installed $arch package provides"
        continue
      fi
      pkg="${owner%%:*}"
      if ! printf '%s\n' "$depends" | tr ',' '\n' | sed 's/^ *//; s/[ (].*//' | grep -qxF "$pkg"; then
        fail "$(basename "$bin") needs $soname from $pkg, which is not in Depends ($depends)"
      fi
    done
  done
  [ "$failures" -eq 0 ] && pass "metadata, contents, conffiles, maintainer scripts, ELF machine, Depends"

  install_test "$deb" "$arch" "$emulator" "$tmp"
}

# --- install_test DEB ARCH EMULATOR TMP ------------------------------------------------------------
install_test() {
  local deb="$1" arch="$2" emulator="$3" tmp="$4"
  if ! command -v dpkg >/dev/null; then
    echo "   (no dpkg: install test skipped)"
    return
  fi
  local root="$tmp/root"
  local host_had_user=0
  getent passwd elbowd >/dev/null && host_had_user=1
  mkdir -p "$root/var/lib/dpkg/info" "$root/var/lib/dpkg/updates" "$root/var/lib/dpkg/triggers" "$root/etc"
  : > "$root/var/lib/dpkg/status"
  : > "$root/var/lib/dpkg/available"
  printf 'root:x:0:0:root:/root:/bin/sh\n' > "$root/etc/passwd"
  printf 'root:x:0:\n' > "$root/etc/group"
  printf 'root:*::0:99999:7:::\n' > "$root/etc/shadow"
  printf 'root:*::\n' > "$root/etc/gshadow"
  chmod 0600 "$root/etc/shadow" "$root/etc/gshadow"
  local native
  native="$(dpkg --print-architecture)"
  if [ "$arch" != "$native" ]; then
    dpkg --root="$root" --add-architecture "$arch"
  fi
  local dpkg_opts=(--root="$root" --force-not-root --force-depends --force-script-chrootless
                   --force-bad-path --log=/dev/null)
  dpkgr() { dpkg "${dpkg_opts[@]}" "$@"; }

  if ! dpkgr -i "$deb" > "$tmp/dpkg-install.log" 2>&1; then
    cat "$tmp/dpkg-install.log" >&2
    fail "dpkg --root -i failed"
    return
  fi
  dpkgr -s elbowcal > "$tmp/status.txt" 2>&1 || true
  grep -qx 'Status: install ok installed' "$tmp/status.txt" || fail "not 'install ok installed' after dpkg -i: $(grep ^Status "$tmp/status.txt")"
  grep -Eq '^ /etc/elbowd/elbowd\.toml [0-9a-f]{32}$' "$tmp/status.txt" ||
    fail "dpkg's database does not list /etc/elbowd/elbowd.toml as a conffile"
  local f
  for f in usr/bin/elbowd usr/bin/elbow-replay usr/bin/elbow-sim etc/elbowd/elbowd.toml \
           usr/lib/systemd/system/elbowd.service usr/lib/udev/rules.d/60-elbowcal.rules \
           usr/share/elbowcal/web/index.html; do
    [ -f "$root/$f" ] || [ -f "$root/${f/#usr\/lib\//lib/}" ] || fail "/$f not installed"
  done
  # The postinst made the service user in the throw-away root, in every device group.
  [ "$(grep -c '^elbowd:' "$root/etc/passwd")" = 1 ] || fail "user elbowd not created exactly once in the root's /etc/passwd"
  local g
  for g in gpio i2c spi; do
    grep "^$g:" "$root/etc/group" | cut -d: -f4 | tr ',' '\n' | grep -qx elbowd ||
      fail "elbowd is not in group $g in the root's /etc/group"
  done
  if [ "$host_had_user" = 0 ] && getent passwd elbowd >/dev/null; then
    fail "the postinst created user elbowd on THIS machine (DPKG_ROOT ignored)"
  fi

  # The installed binary accepts the installed default config, and rejects a broken one.
  local run=()
  if [ -n "$emulator" ]; then read -r -a run <<< "$emulator"; fi
  if "${run[@]}" "$root/usr/bin/elbowd" --check-config "$root/etc/elbowd/elbowd.toml" > "$tmp/check.log" 2>&1; then
    pass "installed elbowd --check-config /etc/elbowd/elbowd.toml"
  else
    cat "$tmp/check.log" >&2
    fail "installed elbowd --check-config rejects the installed default config"
  fi
  sed 's/^priority = 50 /priority = 500 /' "$root/etc/elbowd/elbowd.toml" > "$tmp/bad.toml"
  if cmp -s "$tmp/bad.toml" "$root/etc/elbowd/elbowd.toml"; then
    fail "could not make a broken config (realtime.priority line changed?)"
  elif "${run[@]}" "$root/usr/bin/elbowd" --check-config "$tmp/bad.toml" > "$tmp/bad.log" 2>&1; then
    fail "installed elbowd --check-config accepts realtime.priority = 500"
  fi
  for f in elbow-replay elbow-sim; do
    "${run[@]}" "$root/usr/bin/$f" --help > /dev/null 2>&1 || fail "installed $f --help fails"
  done
  # The installed tools work together: a short simulated recording replays.
  if "${run[@]}" "$root/usr/bin/elbow-sim" -o "$tmp/sim.csv" --duration 4 --seed 3 > /dev/null 2>&1 &&
     "${run[@]}" "$root/usr/bin/elbow-replay" "$tmp/sim.csv" -o "$tmp/out.csv" > /dev/null 2>&1 &&
     [ "$(wc -l < "$tmp/out.csv")" -gt 300 ]; then
    pass "installed elbow-sim -> elbow-replay"
  else
    fail "installed elbow-sim -> elbow-replay did not produce 400 rows"
  fi

  # Upgrade path (reinstall): a locally edited config and the raw logs survive.
  printf '\n# local edit\n' >> "$root/etc/elbowd/elbowd.toml"
  mkdir -p "$root/var/lib/elbowd"
  printf 'raw\n' > "$root/var/lib/elbowd/elbowd-20260101-000000.csv"
  if ! dpkgr -i "$deb" > "$tmp/dpkg-reinstall.log" 2>&1; then
    cat "$tmp/dpkg-reinstall.log" >&2
    fail "reinstall failed"
  fi
  tail -n1 "$root/etc/elbowd/elbowd.toml" | grep -qx '# local edit' || fail "reinstall replaced the edited config"
  [ -f "$root/var/lib/elbowd/elbowd-20260101-000000.csv" ] || fail "reinstall lost a raw log"
  [ "$(grep -c '^elbowd:' "$root/etc/passwd")" = 1 ] || fail "reinstall duplicated user elbowd"

  # Remove keeps the config; purge removes it; neither touches the raw logs.
  dpkgr -r elbowcal > "$tmp/dpkg-remove.log" 2>&1 || { cat "$tmp/dpkg-remove.log" >&2; fail "dpkg -r failed"; }
  [ ! -e "$root/usr/bin/elbowd" ] || fail "dpkg -r left /usr/bin/elbowd"
  [ -f "$root/etc/elbowd/elbowd.toml" ] || fail "dpkg -r removed the config"
  dpkgr -P elbowcal > "$tmp/dpkg-purge.log" 2>&1 || { cat "$tmp/dpkg-purge.log" >&2; fail "dpkg -P failed"; }
  [ ! -e "$root/etc/elbowd/elbowd.toml" ] || fail "dpkg -P left the config"
  [ -f "$root/var/lib/elbowd/elbowd-20260101-000000.csv" ] || fail "dpkg -P removed a raw log"
  pass "dpkg --root install, conffile, service user, reinstall, remove, purge"
}

# --- modes -----------------------------------------------------------------------------------------
build_and_package() {
  local arch="$1" preset
  case "$arch" in
    amd64) preset=amd64-package ;;
    arm64|aarch64) arch=arm64; preset=aarch64-release ;;
    armhf) preset=armhf-release ;;
    *) die "unknown architecture '$arch' (amd64, arm64, armhf)" ;;
  esac
  echo "== $arch: preset $preset"
  (cd "$src" && cmake --preset "$preset" > /dev/null && cmake --build --preset "$preset" -j "$jobs" &&
   cpack --preset "$preset" -B "$src/dist")
  local emulator=""
  case "$arch" in
    arm64) emulator="qemu-aarch64 -L /" ;;
    armhf) emulator="qemu-arm -L /" ;;
  esac
  local version
  version="$(sed -n 's/^project(elbowcal VERSION \([0-9.]*\).*/\1/p' "$src/CMakeLists.txt")"
  verify_deb "$src/dist/elbowcal_${version}_${arch}.deb" "$arch" "$emulator"
}

command -v dpkg-deb >/dev/null || skip "dpkg-deb not found"

case "${1:-}" in
  --verify)
    shift
    deb="${1:?--verify needs a .deb}"; shift
    emulator=""
    if [ "${1:-}" = --emulator ]; then emulator="${2:-}"; fi
    arch="$(dpkg-deb -f "$deb" Architecture)"
    verify_deb "$deb" "$arch" "$emulator"
    ;;
  --ctest)
    shift
    build_dir="" arch="" prefix="" emulator=""
    while [ $# -gt 0 ]; do
      case "$1" in
        --build-dir) build_dir="$2"; shift 2 ;;
        --arch) arch="$2"; shift 2 ;;
        --prefix) prefix="$2"; shift 2 ;;
        --emulator) emulator="$2"; shift 2 ;;
        *) die "--ctest: unknown option '$1'" ;;
      esac
    done
    [ -n "$build_dir" ] && [ -n "$arch" ] || die "--ctest needs --build-dir and --arch"
    [ "$prefix" = /usr ] || skip "CMAKE_INSTALL_PREFIX is '$prefix', not /usr: configure with a package preset"
    out="$(mktemp -d /tmp/elbowcal-cpack.XXXXXX)"
    trap 'rm -rf "$out"' EXIT
    (cd "$build_dir" && cpack -G DEB -B "$out" > "$out/cpack.log" 2>&1) || { cat "$out/cpack.log" >&2; die "cpack failed"; }
    debs=("$out"/elbowcal_*_"$arch".deb)
    [ -f "${debs[0]}" ] || { cat "$out/cpack.log" >&2; die "cpack made no elbowcal_*_$arch.deb in $out"; }
    verify_deb "${debs[0]}" "$arch" "$emulator"
    ;;
  -h|--help)
    sed -n '2,20p' "$0"; exit 0 ;;
  *)
    arches=("$@")
    [ ${#arches[@]} -gt 0 ] || arches=(amd64 arm64 armhf)
    for a in "${arches[@]}"; do build_and_package "$a"; done
    ;;
esac

if [ "$failures" -ne 0 ]; then
  echo "package.sh: $failures check(s) failed" >&2
  exit 1
fi
echo "package.sh: all checks passed"
