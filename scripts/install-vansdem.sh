#!/usr/bin/env bash
# Put the `vansdem` command on PATH for Debian's DOLFINx.  Debian's own python3 refuses
# `pip install` (PEP 668, externally-managed-environment), so vansdem goes into a venv that sees
# Debian's packages (--system-site-packages), installed editable (this clone stays the source:
# `git pull` updates the command) and without dependencies from PyPI (numpy, numba, ... stay
# Debian's, which DOLFINx and petsc4py were built against).  Idempotent.
#
#   PREFIX        where bin/vansdem goes (default /usr/local as root, else ~/.local)
#   VANSDEM_VENV  the venv (default $PREFIX/lib/vansdem/venv)
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
if [ -z "${PREFIX:-}" ]; then
  if [ "$(id -u)" -eq 0 ]; then PREFIX=/usr/local; else PREFIX=$HOME/.local; fi
fi
VENV=${VANSDEM_VENV:-$PREFIX/lib/vansdem/venv}
mkdir -p "$PREFIX/bin" "$(dirname "$VENV")"
[ -x "$VENV/bin/python" ] || /usr/bin/python3 -m venv --system-site-packages "$VENV"
"$VENV/bin/python" -m pip install -q --no-deps --no-build-isolation --no-index -e "$here" >&2
ln -sf "$VENV/bin/vansdem" "$PREFIX/bin/vansdem"
"$PREFIX/bin/vansdem" --help >/dev/null
echo "install-vansdem: $PREFIX/bin/vansdem -> $VENV (vansdem from $here)"
case ":$PATH:" in
  *":$PREFIX/bin:"*) ;;
  *) echo "install-vansdem: $PREFIX/bin is not on your PATH; add it, e.g." \
          "echo 'export PATH=\"$PREFIX/bin:\$PATH\"' >> ~/.bashrc" ;;
esac
