#!/usr/bin/env bash
# Install the Debian packages vansdem needs (Debian 12 or 13, as root or with sudo).
# Idempotent: when everything is present it only checks, in well under a second.
set -euo pipefail

PACKAGES=(
  python3-dolfinx python3-petsc4py python3-mpi4py python3-numba python3-gmsh
  python3-pytest python3-pytest-xdist python3-scipy python3-matplotlib openmpi-bin
  python3-venv python3-setuptools python3-wheel  # make install: the vansdem command's venv
  libopenblas0-serial  # optimised BLAS: MUMPS factorisations are 4x faster than with reference BLAS
)

if [ ! -r /etc/debian_version ]; then
  echo "install-debian: this is not a Debian system (no /etc/debian_version);" \
       "install DOLFINx, petsc4py, numba, gmsh, pytest, scipy, matplotlib and MPI yourself" >&2
  exit 1
fi
major=$(cut -d. -f1 /etc/debian_version)
case "$major" in
  12|13) ;;
  *) echo "install-debian: Debian '$(cat /etc/debian_version)' is untested; trying anyway" >&2 ;;
esac

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done
if [ ${#missing[@]} -eq 0 ]; then
  exit 0
fi

SUDO=""
if [ "$(id -u)" -ne 0 ]; then
  if command -v sudo >/dev/null; then SUDO=sudo; else
    echo "install-debian: need root (or sudo) to install: ${missing[*]}" >&2; exit 1
  fi
fi
echo "install-debian: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -q
$SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
/usr/bin/python3 -c "import dolfinx, petsc4py, numba, gmsh, pytest; print('install-debian: DOLFINx', dolfinx.__version__)"
