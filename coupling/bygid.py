"""Per-particle tables indexed by global id (rows survive the DEM's re-sorting and removals)."""

import numpy as np


def grown(a: np.ndarray, size: int, fill) -> np.ndarray:
    """``a`` if it holds ``size`` rows, else a copy at least twice as long padded with fill."""
    if len(a) >= size:
        return a
    out = np.full((max(size, 2 * len(a)),) + a.shape[1:], fill, dtype=a.dtype)
    out[: len(a)] = a
    return out
