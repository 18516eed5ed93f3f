"""Post-processing of run signals (fluid forces for now; contact maps and R* = v·p follow)."""

from __future__ import annotations

import numpy as np


def peaks(t, y):
    """Times and values of the local maxima of a sampled signal, refined by fitting a parabola
    through each discrete maximum and its two neighbours."""
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    i = np.where((y[1:-1] > y[:-2]) & (y[1:-1] >= y[2:]))[0] + 1
    tp, yp = [], []
    for k in i:
        t0, t1, t2 = t[k - 1 : k + 2]
        y0, y1, y2 = y[k - 1 : k + 2]
        A = np.array([[t0**2, t0, 1], [t1**2, t1, 1], [t2**2, t2, 1]])
        a, b, c = np.linalg.solve(A, [y0, y1, y2])
        if a < 0:
            tm = -b / (2 * a)
            tp.append(tm)
            yp.append(c - b**2 / (4 * a))
        else:
            tp.append(t1)
            yp.append(y1)
    return np.array(tp), np.array(yp)


def strouhal(t, lift, length: float, velocity: float, t_from: float = 0.0, min_periods: int = 3):
    """Strouhal number St = f L / U of the lift signal after ``t_from``, from the mean period
    between its maxima.  Returns None when fewer than ``min_periods`` full periods were seen."""
    t = np.asarray(t, float)
    sel = t >= t_from
    tp, _ = peaks(t[sel], np.asarray(lift, float)[sel])
    if len(tp) < min_periods + 1:
        return None
    period = np.mean(np.diff(tp[-(min_periods + 1):]))
    return length / (velocity * period)


def read_particles_vtk(path: str) -> dict:
    """Points and point data of a particle file written by :func:`dem.io.write_vtk`."""
    with open(path) as f:
        lines = f.read().split("\n")
    out = {}
    i = 0
    while i < len(lines):
        w = lines[i].split()
        if w and w[0] == "POINTS":
            m = int(w[1])
            out["x"] = np.loadtxt(lines[i + 1 : i + 1 + m], ndmin=2)
            i += m
        elif w and w[0] == "SCALARS":
            out[w[1]] = np.loadtxt(lines[i + 2 : i + 2 + m], ndmin=1)
            i += m + 1
        elif w and w[0] == "VECTORS":
            out[w[1]] = np.loadtxt(lines[i + 1 : i + 1 + m], ndmin=2)
            i += m
        i += 1
    return out


def slab_solid_fraction(z, radius, area: float, edges) -> np.ndarray:
    """Solid fraction of horizontal slabs [edges[k], edges[k+1]] of cross-section ``area``, with
    each sphere cut exactly by the slab planes (cap volumes), so slabs may be thinner than a
    particle."""
    z = np.asarray(z, float)[:, None]
    r = np.asarray(radius, float)[:, None]
    e = np.asarray(edges, float)[None, :]

    def below(h):  # volume of the sphere part below height h (relative to its centre)
        s = np.clip(h, -r, r)
        return np.pi * (r**2 * (s + r) - (s**3 + r**3) / 3.0)

    v = below(e - z)
    vol = np.diff(v, axis=1).sum(axis=0)
    return vol / (area * np.diff(np.asarray(edges, float)))
