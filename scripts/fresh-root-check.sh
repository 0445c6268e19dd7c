#!/usr/bin/env bash
# Proves the README's two commands on a fresh Debian 12: makes a minimal bookworm root with debootstrap,
# puts a clean git clone of this repository's HEAD (committed work only) at /work/elbowcal in it and
# ../shared beside it (read-only bind mount at /work/shared), and runs inside the chroot, as root:
#   scripts/demo.sh        the main job (it runs scripts/install-deps.sh first)
#   scripts/test.sh        the test command (install-deps, build with warnings as errors, ctest)
# Each step's time and exit status are printed and written to DIR/fresh-root-check.log.
#   scripts/fresh-root-check.sh [--root DIR] [--reuse-root] [--only-debootstrap] [--shared DIR]
#                               [--jobs N] [--keep]
#   --root DIR      where to make the root (default /var/tmp/elbowcal-fresh-root); must not exist
#                   unless --reuse-root
#   --reuse-root    keep an existing debootstrapped DIR (skip debootstrap; the clone is made anew)
#   --only-debootstrap  make the root and stop (to prepare it ahead of time)
#   --shared DIR    the shared/ data to put beside the clone (default: ../shared beside this checkout)
#   --jobs N        cap the build parallelism inside the chroot (a nproc shim; default: all cores)
#   --keep          leave DIR in place afterwards (default: unmount, and delete it when the check passed)
# Needs root (debootstrap, chroot, mount) and the network path to the Debian mirror that apt uses.
# docs/fresh-root.md: what it checks, how long it takes, what it caught.
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
root=/var/tmp/elbowcal-fresh-root
reuse=0; keep=0; jobs=""; only_bootstrap=0; shared=""
mirror="${ELBOWCAL_DEBIAN_MIRROR:-http://deb.debian.org/debian}"
while [ $# -gt 0 ]; do
  case "$1" in
    --root) root="$2"; shift 2 ;;
    --reuse-root) reuse=1; shift ;;
    --shared) shared="$2"; shift 2 ;;
    --only-debootstrap) only_bootstrap=1; shift ;;
    --jobs) jobs="$2"; shift 2 ;;
    --keep) keep=1; shift ;;
    -h|--help) sed -n '2,19p' "$0"; exit 0 ;;
    *) echo "fresh-root-check.sh: unknown option '$1' (try --help)" >&2; exit 2 ;;
  esac
done
if [ "$(id -u)" -ne 0 ]; then
  echo "fresh-root-check.sh: needs root (debootstrap, chroot, mount)" >&2; exit 2
fi

log() { echo "fresh-root-check: $*" | tee -a "$root/fresh-root-check.log"; }
mounted=()
cleanup() {
  local i
  for (( i=${#mounted[@]}-1; i>=0; i-- )); do umount -l "${mounted[$i]}" 2>/dev/null || true; done
}
trap cleanup EXIT

if ! command -v debootstrap > /dev/null; then
  echo "fresh-root-check.sh: installing debootstrap"
  DEBIAN_FRONTEND=noninteractive apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends debootstrap
fi

if [ -e "$root" ] && [ "$reuse" = 0 ]; then
  echo "fresh-root-check.sh: $root exists (remove it, or pass --reuse-root)" >&2; exit 2
fi
mkdir -p "$root"
if [ ! -e "$root/.elbowcal-debootstrap-done" ]; then
  t0=$(date +%s)
  echo "fresh-root-check: debootstrap --variant=minbase bookworm $root $mirror" | tee "$root.debootstrap.log"
  debootstrap --variant=minbase bookworm "$root" "$mirror" >> "$root.debootstrap.log" 2>&1 ||
    { tail -20 "$root.debootstrap.log" >&2; echo "fresh-root-check.sh: debootstrap failed" >&2; exit 1; }
  touch "$root/.elbowcal-debootstrap-done"
  log "debootstrap took $(( $(date +%s) - t0 )) s"
fi
[ "$only_bootstrap" = 1 ] && { log "root ready at $root (--only-debootstrap)"; exit 0; }
[ -n "$shared" ] || shared="$(cd "$repo/.." && pwd)/shared"
[ -d "$shared" ] || { echo "fresh-root-check.sh: $shared not found (../shared beside the repo; or --shared DIR)" >&2; exit 2; }
shared="$(cd "$shared" && pwd)"

# The clone: committed work only, at this checkout's HEAD (a worktree's HEAD, too).
head="$(git -C "$repo" rev-parse HEAD)"
rm -rf "$root/work/elbowcal"
mkdir -p "$root/work/elbowcal" "$root/work/shared"
git clone -q --no-checkout "$repo" "$root/work/elbowcal"
git -C "$root/work/elbowcal" -c advice.detachedHead=false checkout -q --detach "$head"
log "clone of $head at $root/work/elbowcal; $shared bind-mounted read-only at /work/shared"

for fs in proc sys dev dev/pts; do
  mkdir -p "$root/$fs"; mount --bind "/$fs" "$root/$fs"; mounted+=("$root/$fs")
done
mount --bind "$shared" "$root/work/shared"; mounted+=("$root/work/shared")
mount -o remount,bind,ro "$root/work/shared"
cp -L /etc/resolv.conf "$root/etc/resolv.conf"
if [ -n "$jobs" ]; then  # the scripts build with -j "$(nproc)": cap it on a shared machine
  printf '#!/bin/sh\necho %s\n' "$jobs" > "$root/usr/local/bin/nproc"; chmod 755 "$root/usr/local/bin/nproc"
fi

status=0
run_step() {  # run_step NAME COMMAND: runs COMMAND in the chroot from the clone, timed
  local name="$1" cmd="$2" t0 rc
  t0=$(date +%s)
  log "== $name: $cmd"
  set +e
  chroot "$root" /usr/bin/env -i HOME=/root PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin \
    LANG=C.UTF-8 TERM=dumb bash -c "cd /work/elbowcal && $cmd" > "$root/$name.log" 2>&1
  rc=$?
  set -e
  log "$name: exit $rc after $(( $(date +%s) - t0 )) s (log $root/$name.log)"
  if [ "$rc" -ne 0 ]; then tail -30 "$root/$name.log"; status=1; fi
}
run_step demo "scripts/demo.sh"
run_step test "scripts/test.sh"
[ -n "$jobs" ] && rm -f "$root/usr/local/bin/nproc"

cleanup; mounted=()
if [ "$status" = 0 ]; then
  log "PASSED: both README commands on a fresh Debian 12 root"
  cp "$root/fresh-root-check.log" "$root.log"
  if [ "$keep" = 0 ]; then
    if grep -qF " $root/" /proc/mounts; then
      echo "fresh-root-check.sh: something is still mounted under $root; not deleting it" >&2
    else
      rm -rf "$root"; echo "root deleted; log kept: $root.log"
    fi
  fi
else
  log "FAILED (root kept at $root)"
fi
exit "$status"
