#!/usr/bin/env bash
# Run `make test` (or the command given) on Debian 13 (DOLFINx 0.9.0 from Debian's packages) from
# a Debian 12 machine: a Debian 13 root made once with debootstrap and reused, the working tree
# copied into it (uncommitted changes included), the stack installed there by the project's own
# scripts/install-debian.sh (through `make test`'s setup).  Needs root.
#
#   DEBIAN13_ROOT   where the root lives (default /var/cache/vansdem/debian13; about 1.6 GB)
#   DEBIAN_MIRROR   the package mirror (default http://deb.debian.org/debian)
#
# The bind mounts (proc, sys, dev, dev/pts, dev/shm) are undone by a trap on exit, and a root is
# only ever deleted (when a first debootstrap broke off) after checking that nothing is mounted
# in it.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
ROOT=${DEBIAN13_ROOT:-/var/cache/vansdem/debian13}
MIRROR=${DEBIAN_MIRROR:-http://deb.debian.org/debian}
cmd=${*:-make test}

if [ "$(cut -d. -f1 /etc/debian_version 2>/dev/null)" = 13 ]; then
  echo "test-debian13: this machine is Debian 13 already; running '$cmd' here" >&2
  cd "$here" && exec bash -c "$cmd"
fi
if [ "$(id -u)" -ne 0 ]; then
  echo "test-debian13: needs root (debootstrap, chroot and bind mounts); run it as root or" \
       "with sudo" >&2
  exit 1
fi

mounted_under() {  # lists the mount points at or below $1
  awk -v r="$1" '$2 == r || index($2, r "/") == 1 {print $2}' /proc/self/mounts
}
undo_mounts() {
  local m
  for m in $(mounted_under "$ROOT" | sort -r); do umount "$m" || umount -l "$m"; done
}

mkdir -p "$(dirname "$ROOT")"
exec 9>"$ROOT.lock"
if ! flock -n 9; then
  echo "test-debian13: another run holds $ROOT.lock; waiting for it" >&2
  flock 9
fi
trap undo_mounts EXIT
undo_mounts  # left by a run that was killed before its trap ran

if [ ! -f "$ROOT/.vansdem-root" ]; then
  if [ -e "$ROOT" ]; then
    if [ -n "$(mounted_under "$ROOT")" ]; then
      echo "test-debian13: $ROOT is incomplete and still has mounts; not deleting it" >&2; exit 1
    fi
    echo "test-debian13: removing the incomplete root $ROOT" >&2
    rm -rf --one-file-system "$ROOT"
  fi
  if ! command -v debootstrap >/dev/null; then
    echo "test-debian13: installing debootstrap" >&2
    DEBIAN_FRONTEND=noninteractive apt-get install -y -q debootstrap >&2 || {
      apt-get update -q >&2; DEBIAN_FRONTEND=noninteractive apt-get install -y -q debootstrap >&2; }
  fi
  echo "test-debian13: making a Debian 13 (trixie) root in $ROOT (a few minutes, once)" >&2
  t0=$(date +%s)
  debootstrap --variant=minbase trixie "$ROOT" "$MIRROR" >"$ROOT.debootstrap.log" 2>&1 || {
    echo "test-debian13: debootstrap failed; its log: $ROOT.debootstrap.log" >&2; tail -5 \
      "$ROOT.debootstrap.log" >&2; exit 1; }
  echo "test-debian13: root made in $(( $(date +%s) - t0 )) s" >&2
  touch "$ROOT/.vansdem-root"
fi

cp /etc/resolv.conf "$ROOT/etc/resolv.conf"
for m in proc sys dev dev/pts dev/shm; do
  mkdir -p "$ROOT/$m"
  mount --bind "/$m" "$ROOT/$m"
done

# the working tree as git sees it (tracked and untracked, not ignored), into a clean folder
dest=/root/vansdem
rm -rf --one-file-system "${ROOT:?}$dest"
mkdir -p "$ROOT$dest"
(cd "$here" && git ls-files -z --cached --others --exclude-standard \
  | xargs -0 -r sh -c 'for f; do [ -e "$f" ] && printf "%s\0" "$f"; done' sh \
  | tar --null -T - -cf -) | tar -C "$ROOT$dest" -xf -
echo "test-debian13: copied the working tree to $ROOT$dest; running '$cmd' there" >&2

chroot "$ROOT" /usr/bin/env -i HOME=/root LANG=C.UTF-8 TERM="${TERM:-dumb}" \
  PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin \
  bash -c "set -e; command -v make >/dev/null || { apt-get update -q && \
    DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends make; }; \
    cd $dest && $cmd"
