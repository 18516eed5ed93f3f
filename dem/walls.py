"""Walls (planes, finite cylinders, triangle meshes) and their contacts with particles.

Each wall primitive has a material (for the pair table) and a tag (a name such as "workpiece",
used by the impact records).  Contacts are numbered by a *feature id* in one space:
planes [0, P), cylinders [P, P + C), then triangle faces, edges and vertices.  A particle keeps
its wall contacts in ``MAX_WALL_CONTACTS`` slots (feature id, tangential and rolling history,
and the impact record under way), so wall history moves with the particle at reordering.

A contact starts when the overlap becomes positive: its time, position, normal and tangential
impact speed are recorded; it ends when the overlap vanishes: the maximum normal force and the
duration complete the record.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import DEMError

MAX_WALL_CONTACTS = 6
# slot info columns
I_T0, I_X, I_Y, I_Z, I_VN, I_VT, I_FMAX, I_TAG = range(8)
N_INFO = 8
# record columns
RECORD_COLUMNS = ("t", "x", "y", "z", "tag", "vn", "vt", "fmax", "duration", "gid", "feature")
N_RECORD = len(RECORD_COLUMNS)


@dataclass
class Walls:
    """Static walls.  Add primitives with :meth:`plane`, :meth:`cylinder`, :meth:`triangles`."""

    planes: list = field(default_factory=list)  # (point, normal, material, tag)
    cylinders: list = field(default_factory=list)  # (p0, axis, radius, length, inside, material, tag)
    tags: list = field(default_factory=list)

    def _tag(self, tag: str) -> int:
        if tag not in self.tags:
            self.tags.append(tag)
        return self.tags.index(tag)

    def plane(self, point, normal, material: int = 0, tag: str = "wall") -> "Walls":
        """Infinite plane through ``point``; particles live on the side ``normal`` points to."""
        n = np.asarray(normal, float)
        if n.shape != (3,) or not np.linalg.norm(n) > 0:
            raise DEMError(f"plane normal = {normal!r}: a non-zero 3-vector")
        self.planes.append((np.asarray(point, float), n / np.linalg.norm(n), int(material),
                            self._tag(tag)))
        return self

    def cylinder(self, p0, axis, radius: float, length: float, inside: bool = True,
                 material: int = 0, tag: str = "wall") -> "Walls":
        """Lateral surface of the cylinder from ``p0`` along ``axis`` (length ``length``);
        ``inside``: particles move inside it (a pipe) or outside (a rod).  Caps are not walls
        (add planes where they are)."""
        a = np.asarray(axis, float)
        if a.shape != (3,) or not np.linalg.norm(a) > 0:
            raise DEMError(f"cylinder axis = {axis!r}: a non-zero 3-vector")
        if not radius > 0 or not length > 0:
            raise DEMError(f"cylinder radius = {radius}, length = {length}: both must be > 0")
        self.cylinders.append((np.asarray(p0, float), a / np.linalg.norm(a), float(radius),
                               float(length), bool(inside), int(material), self._tag(tag)))
        return self

    def box(self, lower, upper, material: int = 0, tag: str = "wall") -> "Walls":
        """Six planes of a closed box, normals pointing inwards."""
        lo, hi = np.asarray(lower, float), np.asarray(upper, float)
        for d in range(3):
            e = np.eye(3)[d]
            self.plane(lo, e, material, tag)
            self.plane(hi, -e, material, tag)
        return self

    def arrays(self):
        """Packed arrays for the kernels."""
        P = np.zeros((len(self.planes), 6))
        Pi = np.zeros((len(self.planes), 2), dtype=np.int64)
        for k, (p, n, m, t) in enumerate(self.planes):
            P[k, :3], P[k, 3:] = p, n
            Pi[k] = (m, t)
        C = np.zeros((len(self.cylinders), 8))
        Ci = np.zeros((len(self.cylinders), 3), dtype=np.int64)
        for k, (p0, a, r, L, inside, m, t) in enumerate(self.cylinders):
            C[k, :3], C[k, 3:6], C[k, 6], C[k, 7] = p0, a, r, L
            Ci[k] = (int(inside), m, t)
        return P, Pi, C, Ci

    def materials(self) -> set[int]:
        return {p[2] for p in self.planes} | {c[5] for c in self.cylinders}


# --- kernels ------------------------------------------------------------------------------------------
from numba import njit, prange  # noqa: E402

from .contact import hertz_mindlin, rolling_torque  # noqa: E402


@njit(cache=True)
def _slot(wfeat, i, f):
    """Slot of feature f for particle i: existing, else a free one (then flagged new), else -1."""
    free = -1
    for s in range(MAX_WALL_CONTACTS):
        if wfeat[i, s] == f:
            return s, False
        if free < 0 and wfeat[i, s] < 0:
            free = s
    return free, True


@njit(cache=True)
def _wall_contact(i, f, tag, mat_w, nx, ny, nz, delta, x, v, omega, radius, mass, inertia,
                  material, pairs, rolling, dt, t, wfeat, whist, winfo, F, T):
    """Force and torque of one wall contact on particle i; returns the slot bit (0 on overflow)."""
    s, new = _slot(wfeat, i, f)
    scratch = MAX_WALL_CONTACTS  # a spare history row when every slot is taken
    row = s if s >= 0 else scratch
    if s < 0:
        for c in range(6):
            whist[i, scratch, c] = 0.0
    R = radius[i]
    # velocity of the particle's contact point x - R n (the wall is at rest)
    wx, wy, wz = omega[i, 0], omega[i, 1], omega[i, 2]
    vx = v[i, 0] - R * (wy * nz - wz * ny)
    vy = v[i, 1] - R * (wz * nx - wx * nz)
    vz = v[i, 2] - R * (wx * ny - wy * nx)
    pair = pairs[material[i], mat_w]
    if new and s >= 0:
        wfeat[i, s] = f
        for c in range(6):
            whist[i, s, c] = 0.0
        vn = vx * nx + vy * ny + vz * nz
        winfo[i, s, I_T0] = t
        winfo[i, s, I_X] = x[i, 0] - R * nx
        winfo[i, s, I_Y] = x[i, 1] - R * ny
        winfo[i, s, I_Z] = x[i, 2] - R * nz
        winfo[i, s, I_VN] = -vn
        tx, ty, tz = vx - vn * nx, vy - vn * ny, vz - vn * nz
        winfo[i, s, I_VT] = np.sqrt(tx * tx + ty * ty + tz * tz)
        winfo[i, s, I_FMAX] = 0.0
        winfo[i, s, I_TAG] = tag
    fx, fy, fz, fn = hertz_mindlin(nx, ny, nz, delta, vx, vy, vz, R, mass[i], pair, dt,
                                   whist[i, row, 0:3])
    F[i, 0] += fx
    F[i, 1] += fy
    F[i, 2] += fz
    # torque of the tangential part, applied at -R n
    gx, gy, gz = fx - fn * nx, fy - fn * ny, fz - fn * nz
    T[i, 0] += -R * (ny * gz - nz * gy)
    T[i, 1] += -R * (nz * gx - nx * gz)
    T[i, 2] += -R * (nx * gy - ny * gx)
    if rolling > 0:
        ieff = inertia[i] + mass[i] * R * R
        mx, my, mz = rolling_torque(rolling, nx, ny, nz, wx, wy, wz, R, fn, delta, ieff, pair, dt,
                                    whist[i, row, 3:6])
        T[i, 0] += mx
        T[i, 1] += my
        T[i, 2] += mz
    if s < 0:
        return np.int64(0)
    if fn > winfo[i, s, I_FMAX]:
        winfo[i, s, I_FMAX] = fn
    return np.int64(1) << np.int64(s)


@njit(cache=True, parallel=True)
def wall_forces(x, v, omega, radius, mass, inertia, material, gid, n, P, Pi, C, Ci, pairs,
                rolling, dt, t, wfeat, whist, winfo, ended, F, T):
    """Add wall contact forces to F, T; closes ended contacts into ``ended`` (gid column >= 0).

    Returns (number of contacts ended, number of contacts without a free slot)."""
    n_end = 0
    n_over = 0
    npl = P.shape[0]
    for i in prange(n):
        R = radius[i]
        seen = np.int64(0)
        over = 0
        for k in range(npl):
            d = ((x[i, 0] - P[k, 0]) * P[k, 3] + (x[i, 1] - P[k, 1]) * P[k, 4]
                 + (x[i, 2] - P[k, 2]) * P[k, 5])
            if d < R:
                b = _wall_contact(i, k, Pi[k, 1], Pi[k, 0], P[k, 3], P[k, 4], P[k, 5], R - d, x,
                                  v, omega, radius, mass, inertia, material, pairs, rolling, dt, t,
                                  wfeat, whist, winfo, F, T)
                seen |= b
                over += b == 0
        for k in range(C.shape[0]):
            r0 = x[i, 0] - C[k, 0]
            r1 = x[i, 1] - C[k, 1]
            r2 = x[i, 2] - C[k, 2]
            sa = r0 * C[k, 3] + r1 * C[k, 4] + r2 * C[k, 5]
            if sa < 0.0 or sa > C[k, 7]:
                continue
            r0 -= sa * C[k, 3]
            r1 -= sa * C[k, 4]
            r2 -= sa * C[k, 5]
            rho = np.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
            if rho == 0.0:
                continue
            if Ci[k, 0] == 1:  # inside: the wall pushes towards the axis
                delta = R - (C[k, 6] - rho)
                sg = -1.0
            else:
                delta = R - (rho - C[k, 6])
                sg = 1.0
            if delta > 0.0:
                b = _wall_contact(i, npl + k, Ci[k, 2], Ci[k, 1], sg * r0 / rho, sg * r1 / rho,
                                  sg * r2 / rho, delta, x, v, omega, radius, mass, inertia,
                                  material, pairs, rolling, dt, t, wfeat, whist, winfo, F, T)
                seen |= b
                over += b == 0
        ne = 0
        for s in range(MAX_WALL_CONTACTS):
            if wfeat[i, s] >= 0 and (seen >> s) & 1 == 0:
                _close(i, s, t, gid, wfeat, whist, winfo, ended)
                ne += 1
        n_end += ne
        n_over += over
    return n_end, n_over


@njit(cache=True)
def _close(i, s, t, gid, wfeat, whist, winfo, ended):
    e = ended[i, s]
    e[0] = winfo[i, s, I_T0]
    e[1] = winfo[i, s, I_X]
    e[2] = winfo[i, s, I_Y]
    e[3] = winfo[i, s, I_Z]
    e[4] = winfo[i, s, I_TAG]
    e[5] = winfo[i, s, I_VN]
    e[6] = winfo[i, s, I_VT]
    e[7] = winfo[i, s, I_FMAX]
    e[8] = t - winfo[i, s, I_T0]
    e[9] = gid[i]
    e[10] = wfeat[i, s]
    wfeat[i, s] = -1
    for c in range(6):
        whist[i, s, c] = 0.0


@njit(cache=True)
def collect_records(ended, n, records, n_rec):
    """Move closed contacts from ``ended`` into ``records`` from row ``n_rec``; returns the new
    count (the caller keeps ``records`` large enough: at most n * MAX_WALL_CONTACTS per step)."""
    for i in range(n):
        for s in range(MAX_WALL_CONTACTS):
            if ended[i, s, 9] >= 0:
                records[n_rec] = ended[i, s]
                ended[i, s, 9] = -1.0
                n_rec += 1
    return n_rec
