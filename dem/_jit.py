"""numba settings shared by every DEM kernel (imported first by ``dem``).

The threading layer: OpenMP first.  With numba 0.68 from PyPI the default TBB layer made each
step of a 125-particle system cost 2.2 ms instead of 23 µs (six parallel regions per step, each
paying TBB's scheduling); OpenMP's fork-join is cheap.  TBB and workqueue remain fallbacks.

The cache directory: numba invalidates a cached function when its own source file changes, not
when a function it calls from another file does, so an edit of ``pairs.py`` would leave the
cached step loop of ``solver.py`` running the old contact law.  The kernels are therefore
cached under a directory named after a hash of all of ``dem``'s sources: any edit starts a
fresh cache.  The base is ``$NUMBA_CACHE_DIR`` if set, else ``dem/__pycache__`` (or
``~/.cache/vansdem/numba`` where the package is read-only).
"""

import hashlib
import os

import numba

numba.config.THREADING_LAYER_PRIORITY = ["omp", "tbb", "workqueue"]


def _cache_dir() -> str:
    here = os.path.dirname(os.path.abspath(__file__))
    h = hashlib.sha1(numba.__version__.encode())
    for name in sorted(os.listdir(here)):
        if name.endswith(".py"):
            with open(os.path.join(here, name), "rb") as f:
                h.update(name.encode() + b"\0" + f.read())
    base = os.environ.get("NUMBA_CACHE_DIR") or os.path.join(here, "__pycache__")
    try:  # a read-only install: the user's cache instead
        os.makedirs(base, exist_ok=True)
        writable = os.access(base, os.W_OK)
    except OSError:
        writable = False
    if not writable:
        base = os.path.join(os.path.expanduser("~"), ".cache", "vansdem", "numba")
    return os.path.join(base, f"dem-{h.hexdigest()[:12]}")


numba.config.CACHE_DIR = _cache_dir()
