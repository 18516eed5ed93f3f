"""Particle-particle contact forces over the half neighbour list.

Each pair is evaluated once (Newton's third law).  The particles are split into ``nchunk``
contiguous ranges, one per thread; a range writes its forces into its own buffer, and the
buffers are summed afterwards.  The result is therefore the same for the same thread count,
run after run (no atomics, no race).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .contact import hertz_mindlin, rolling_torque


@njit(cache=True, parallel=True)
def pair_forces(x, v, omega, radius, mass, inertia, material, n, start, nbr, hist, pairs,
                rolling, dt, Fbuf, Tbuf):
    """Contact forces and torques of all list pairs into the per-chunk buffers (zeroed here);
    ``hist`` rows of pairs out of contact are reset.  Returns the number of contacts."""
    nchunk = Fbuf.shape[0]
    contacts = 0
    for c in prange(nchunk):
        Fb = Fbuf[c]
        Tb = Tbuf[c]
        for i in range(n):
            for d in range(3):
                Fb[i, d] = 0.0
                Tb[i, d] = 0.0
        i0 = c * n // nchunk
        i1 = (c + 1) * n // nchunk
        nc = 0
        for i in range(i0, i1):
            Ri = radius[i]
            for k in range(start[i], start[i + 1]):
                j = nbr[k]
                d0 = x[i, 0] - x[j, 0]
                d1 = x[i, 1] - x[j, 1]
                d2 = x[i, 2] - x[j, 2]
                dist2 = d0 * d0 + d1 * d1 + d2 * d2
                Rj = radius[j]
                rs = Ri + Rj
                if dist2 >= rs * rs:
                    for q in range(hist.shape[1]):
                        hist[k, q] = 0.0
                    continue
                nc += 1
                dist = math.sqrt(dist2)
                nx, ny, nz = d0 / dist, d1 / dist, d2 / dist  # from j to i
                delta = rs - dist
                Reff = Ri * Rj / rs
                meff = mass[i] * mass[j] / (mass[i] + mass[j])
                # relative velocity of the contact points: v_i - v_j - (R_i w_i + R_j w_j) x n
                sx = Ri * omega[i, 0] + Rj * omega[j, 0]
                sy = Ri * omega[i, 1] + Rj * omega[j, 1]
                sz = Ri * omega[i, 2] + Rj * omega[j, 2]
                vx = v[i, 0] - v[j, 0] - (sy * nz - sz * ny)
                vy = v[i, 1] - v[j, 1] - (sz * nx - sx * nz)
                vz = v[i, 2] - v[j, 2] - (sx * ny - sy * nx)
                pair = pairs[material[i], material[j]]
                fx, fy, fz, fn = hertz_mindlin(nx, ny, nz, delta, vx, vy, vz, Reff, meff, pair,
                                               dt, hist[k, 0:3])
                Fb[i, 0] += fx
                Fb[i, 1] += fy
                Fb[i, 2] += fz
                Fb[j, 0] -= fx
                Fb[j, 1] -= fy
                Fb[j, 2] -= fz
                # the tangential force acts at the contact point: torque -R n x F_t on both
                gx, gy, gz = fx - fn * nx, fy - fn * ny, fz - fn * nz
                cx = ny * gz - nz * gy
                cy = nz * gx - nx * gz
                cz = nx * gy - ny * gx
                Tb[i, 0] -= Ri * cx
                Tb[i, 1] -= Ri * cy
                Tb[i, 2] -= Ri * cz
                Tb[j, 0] -= Rj * cx
                Tb[j, 1] -= Rj * cy
                Tb[j, 2] -= Rj * cz
                if rolling > 0:
                    ii = inertia[i] + mass[i] * Ri * Ri
                    ij = inertia[j] + mass[j] * Rj * Rj
                    mx, my, mz = rolling_torque(
                        rolling, nx, ny, nz, omega[i, 0] - omega[j, 0],
                        omega[i, 1] - omega[j, 1], omega[i, 2] - omega[j, 2], Reff, fn, delta,
                        ii * ij / (ii + ij), pair, dt, hist[k, 3:6])
                    Tb[i, 0] += mx
                    Tb[i, 1] += my
                    Tb[i, 2] += mz
                    Tb[j, 0] -= mx
                    Tb[j, 1] -= my
                    Tb[j, 2] -= mz
        contacts += nc
    return contacts


@njit(cache=True, parallel=True)
def reduce_chunks(Fbuf, Tbuf, n, F, T):
    """F, T = sum of the chunk buffers."""
    nchunk = Fbuf.shape[0]
    for i in prange(n):
        for d in range(3):
            f = 0.0
            t = 0.0
            for c in range(nchunk):
                f += Fbuf[c, i, d]
                t += Tbuf[c, i, d]
            F[i, d] = f
            T[i, d] = t


def allocate_buffers(nchunk: int, capacity: int):
    return np.zeros((nchunk, capacity, 3)), np.zeros((nchunk, capacity, 3))
