"""Linked-cell neighbour search with a Verlet skin, and contact history across rebuilds.

At a rebuild particles are binned into cells of edge >= 2 R_max + skin, sorted by cell (so that
neighbours are close in memory), and a half list (pairs i < j in the sorted order, within
R_i + R_j + skin) is built in two parallel passes (count, then fill: deterministic).  The list
stays valid until some particle has moved more than skin/2.  Pair history is carried over by
global-id pair, with its sign flipped when the pair's orientation in the list changed.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

KEY_SHIFT = np.int64(1) << np.int64(31)  # gid < 2^31


@njit(cache=True)
def grid_geometry(x, radius, n, skin):
    """Lower corner, inverse cell size and cell counts of a grid that covers the particles."""
    lo = np.empty(3)
    hi = np.empty(3)
    for d in range(3):
        lo[d] = np.inf
        hi[d] = -np.inf
    rmax = 0.0
    for i in range(n):
        for d in range(3):
            lo[d] = min(lo[d], x[i, d])
            hi[d] = max(hi[d], x[i, d])
        rmax = max(rmax, radius[i])
    cell = 2.0 * rmax + skin
    dims = np.empty(3, dtype=np.int64)
    # keep the number of cells O(n) for sparse systems
    while True:
        total = 1
        for d in range(3):
            dims[d] = max(1, int(math.floor((hi[d] - lo[d]) / cell)) + 1)
            total *= dims[d]
        if total <= 8 * n + 27:
            break
        cell *= 1.5
    return lo, 1.0 / cell, dims


@njit(cache=True)
def cell_of(x, n, lo, inv_cell, dims):
    c = np.empty(n, dtype=np.int64)
    for i in range(n):
        ix = min(dims[0] - 1, max(0, int((x[i, 0] - lo[0]) * inv_cell)))
        iy = min(dims[1] - 1, max(0, int((x[i, 1] - lo[1]) * inv_cell)))
        iz = min(dims[2] - 1, max(0, int((x[i, 2] - lo[2]) * inv_cell)))
        c[i] = (iz * dims[1] + iy) * dims[0] + ix
    return c


@njit(cache=True)
def sort_by_cell(cell, alive, ncell):
    """Stable counting sort of the alive particles by cell: (order, cell_start)."""
    n = len(cell)
    count = np.zeros(ncell + 1, dtype=np.int64)
    for i in range(n):
        if alive[i]:
            count[cell[i] + 1] += 1
    for c in range(ncell):
        count[c + 1] += count[c]
    start = count.copy()
    order = np.empty(count[ncell], dtype=np.int64)
    for i in range(n):
        if alive[i]:
            c = cell[i]
            order[start[c]] = i
            start[c] += 1
    return order, count


@njit(cache=True, parallel=True)
def half_list(x, radius, n, cell, sidx, cell_start, dims, skin):
    """Pairs (i < n, j > i) closer than R_i + R_j + skin; ``sidx`` lists the rows by cell
    (``cell_start`` its cell ranges).  Rows from ``n`` on (ghosts, see :mod:`dem.halo`) are
    partners only, never the first of a pair."""
    count = np.zeros(n + 1, dtype=np.int64)
    none = np.empty(0, dtype=np.int64)
    for i in prange(n):
        count[i + 1] = _neighbours(x, radius, i, cell, sidx, cell_start, dims, skin, 0, none,
                                   False)
    for i in range(n):
        count[i + 1] += count[i]
    nbr = np.empty(count[n], dtype=np.int64)
    for i in prange(n):
        _neighbours(x, radius, i, cell, sidx, cell_start, dims, skin, count[i], nbr, True)
    return count, nbr


@njit(cache=True)
def _neighbours(x, radius, i, cell, sidx, cell_start, dims, skin, k0, nbr, fill):
    """Count (and with ``fill`` store from ``k0`` on) the list neighbours j > i of particle i."""
    c = cell[i]
    cx = c % dims[0]
    cy = (c // dims[0]) % dims[1]
    cz = c // (dims[0] * dims[1])
    k = k0
    for dz in range(-1, 2):
        z = cz + dz
        if z < 0 or z >= dims[2]:
            continue
        for dy in range(-1, 2):
            y = cy + dy
            if y < 0 or y >= dims[1]:
                continue
            for dxc in range(-1, 2):
                xx = cx + dxc
                if xx < 0 or xx >= dims[0]:
                    continue
                cc = (z * dims[1] + y) * dims[0] + xx
                for p in range(cell_start[cc], cell_start[cc + 1]):
                    j = sidx[p]
                    if j <= i:
                        continue
                    r = radius[i] + radius[j] + skin
                    d0 = x[i, 0] - x[j, 0]
                    d1 = x[i, 1] - x[j, 1]
                    d2 = x[i, 2] - x[j, 2]
                    if d0 * d0 + d1 * d1 + d2 * d2 < r * r:
                        if fill:
                            nbr[k] = j
                        k += 1
    return k - k0


@njit(cache=True)
def active_history(start, nbr, gid, hist, n):
    """Keys, orientation and values of the pairs whose history is non-zero."""
    m = 0
    for i in range(n):
        for k in range(start[i], start[i + 1]):
            if _nonzero(hist, k):
                m += 1
    keys = np.empty(m, dtype=np.int64)
    flip = np.empty(m, dtype=np.bool_)
    vals = np.empty((m, hist.shape[1]))
    m = 0
    for i in range(n):
        for k in range(start[i], start[i + 1]):
            if _nonzero(hist, k):
                a, b = gid[i], gid[nbr[k]]
                keys[m] = min(a, b) * KEY_SHIFT + max(a, b)
                flip[m] = a > b
                vals[m] = hist[k]
                m += 1
    order = np.argsort(keys)
    return keys[order], flip[order], vals[order]


@njit(cache=True)
def _nonzero(hist, k):
    for c in range(hist.shape[1]):
        if hist[k, c] != 0.0:
            return True
    return False


@njit(cache=True, parallel=True)
def restore_history(start, nbr, gid, n, keys, flip, vals, hist):
    """Fill ``hist`` of the new list from the saved active pairs (zero elsewhere)."""
    for i in prange(n):
        for k in range(start[i], start[i + 1]):
            a, b = gid[i], gid[nbr[k]]
            key = min(a, b) * KEY_SHIFT + max(a, b)
            p = np.searchsorted(keys, key)
            if p < len(keys) and keys[p] == key:
                s = -1.0 if (a > b) != flip[p] else 1.0
                for c in range(hist.shape[1]):
                    hist[k, c] = s * vals[p, c]
            else:
                for c in range(hist.shape[1]):
                    hist[k, c] = 0.0
