"""numba settings shared by every DEM kernel (imported first by ``dem``).

The threading layer: OpenMP first.  With numba 0.68 from PyPI the default TBB layer made each
step of a 125-particle system cost 2.2 ms instead of 23 µs (six parallel regions per step, each
paying TBB's scheduling); OpenMP's fork-join is cheap.  TBB and workqueue remain fallbacks.
"""

import numba

numba.config.THREADING_LAYER_PRIORITY = ["omp", "tbb", "workqueue"]
