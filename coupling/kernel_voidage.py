"""A particle-scale voidage for the drag law (``coupling.drag_voidage = "kernel"``).

A cell-wise α_f jumps where a particle crosses a cell face, and so does its drag: a face where
the drag below carries a particle and the one above does not holds the top of a fluidised bed
(docs/coupling.md, the fluidised bed).  Here each particle's drag sees instead

    ε_i = 1 - Σ_{j≠i} V_j W(|x_i - x_j|),   W(r) = 105/(32π L³) (1 - r²/L²)²  (r < L),

the other particles' volume around it, smoothed by the quartic kernel of radius L, and the
interstitial velocity its cell's superficial flux gives at that voidage, u α_cell/ε_i.  The fluid
keeps its cell-wise α_f; the manager hands the fluid the drag with that velocity, so the
exchange still conserves momentum to round-off.

The sphere itself is left out (its mirror images are not): at L = 2d it alone would add 0.22
to the solid fraction.  Around it no other centre comes within d, and its first shell of
neighbours sits just beyond; at L = 4d (the default) the two nearly cancel: in random packings
at ε 0.75 the kernel reads the core 0.006-0.012 too dilute, a side wall 0.015-0.019
(tests/test_kernel_voidage.py).  Planar walls are mirrors: a kernel cut by a wall does not
read the space behind it as fluid (method of images; for a Gaussian kernel the zero-flux walls
of Sun & Xiao's diffusion smoothing, Int. J. Multiphase Flow 72:233, 2015, are the same);
curved walls are refused.  The exact-1D check (benchmarks/fluidised_bed_1d.py, variant
``kernel``: the fluid on the FEM's cell layers, the drag on this voidage) puts the scene's bed
within 1.8 % of Richardson-Zaki at 0.1-0.5 u_t, where the cell layers trap its top at +7.6 %
(0.1 u_t).  Under MPI every rank gathers all particle centres once a fluid
step (24 bytes each)."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from .errors import CouplingError

MAX_PLANES = 64  # more distinct wall planes than this: a curved wall (not corrected)


def wall_planes(walls, comm=None) -> np.ndarray:
    """(k, 4): unit normal and offset (n·x = d) of each distinct plane the DEM's walls lie in
    (its planes and the planes of its triangles, gathered over the ranks)."""
    if walls.cylinders:
        raise CouplingError("coupling.drag_voidage = 'kernel': the DEM has cylinder walls; the "
                            "kernel's wall correction (mirror images) is for planar walls only")
    rows = [np.append(n, np.dot(n, p)) for p, n, *_ in walls.planes]
    for V, T, *_ in walls.meshes:
        n = np.cross(V[T[:, 1]] - V[T[:, 0]], V[T[:, 2]] - V[T[:, 0]])
        n /= np.linalg.norm(n, axis=1)[:, None]
        rows.extend(np.column_stack([n, np.einsum("ij,ij->i", n, V[T[:, 0]])]))
    P = np.array(rows, float).reshape(-1, 4)
    if comm is not None and comm.size > 1:
        P = np.vstack(comm.allgather(P))
    if len(P) == 0:
        return P
    # one orientation per plane (the first non-zero normal component positive), then distinct
    lead = np.take_along_axis(P[:, :3], np.argmax(np.abs(P[:, :3]) > 1e-9, axis=1)[:, None], 1)
    P = P * np.sign(lead)
    scale = max(1.0, float(np.abs(P[:, 3]).max()))
    _, first = np.unique(np.round(P / [1, 1, 1, scale], 9), axis=0, return_index=True)
    P = P[np.sort(first)]
    if len(P) > MAX_PLANES:
        raise CouplingError(f"coupling.drag_voidage = 'kernel': the walls lie in {len(P)} "
                            f"distinct planes (at most {MAX_PLANES}: curved walls are not "
                            "corrected); use drag_voidage = 'cell'")
    return P


class KernelVoidage:
    """ε at the centres of the owned particles (see the module docstring)."""

    def __init__(self, comm, planes: np.ndarray, radius: float):
        if not radius > 0:
            raise CouplingError(f"coupling.kernel_radius = {radius!r}: must be > 0 (m)")
        self.comm, self.planes, self.L = comm, np.asarray(planes, float), float(radius)
        self.w0 = 105.0 / (32.0 * np.pi * self.L**3)

    def __call__(self, x: np.ndarray, volume: np.ndarray) -> np.ndarray:
        n = len(x)
        if self.comm.size > 1:  # every centre, with the owned rows' place among them
            xs, vs = self.comm.allgather(x), self.comm.allgather(volume)
            start = sum(len(a) for a in xs[: self.comm.rank])
            X, V = np.vstack(xs), np.concatenate(vs)
        else:
            start, X, V = 0, x, volume
        L = self.L
        pts, vol = [X], [V]
        for normal, d in zip(self.planes[:, :3], self.planes[:, 3]):  # the mirror image of
            s = X @ normal - d  # each centre within L of a wall
            near = np.flatnonzero(np.abs(s) < L)
            pts.append(X[near] - 2.0 * s[near, None] * normal)
            vol.append(V[near])
        pts, vol = np.vstack(pts), np.concatenate(vol)
        pairs = cKDTree(pts).sparse_distance_matrix(cKDTree(x), L, output_type="ndarray")
        pairs = pairs[pairs["i"] != pairs["j"] + start]  # not the sphere itself (its image is a
        # neighbour of the mirrored packing, as every other image is)
        w = self.w0 * (1.0 - (pairs["v"] / L) ** 2) ** 2
        return 1.0 - np.bincount(pairs["j"], w * vol[pairs["i"]], n)
