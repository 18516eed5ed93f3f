"""Walls (planes, finite cylinders, triangle meshes) and their contacts with particles.

Each wall primitive has a material (for the pair table) and a tag (a name such as "workpiece",
used by the impact records).  Contacts are numbered by a *feature id* in one space:
planes [0, P), cylinders [P, P + C), then triangle faces, edges and vertices.  A particle keeps
its wall contacts in ``MAX_WALL_CONTACTS`` slots (feature id, tangential and rolling history,
and the impact record under way), so wall history moves with the particle at reordering.

A contact starts when the overlap becomes positive: its time, position, normal and tangential
impact speed are recorded; it ends when the overlap vanishes: the maximum normal force, the
duration and the normal impulse (the time integral of the normal force, from which the mean
collision pressure on an area follows) complete the record.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

import numpy as np

from .errors import DEMError

MAX_WALL_CONTACTS = 6
# slot info columns: the record under way, the contact's damping prefactor, its latest normal
I_T0, I_X, I_Y, I_Z, I_VN, I_VT, I_FMAX, I_TAG, I_JN, I_VF, I_ST, I_CN, I_NX, I_NY, I_NZ = range(15)
N_INFO = 15
# record columns; in a liquid (dem.lubrication) also the normal speed on entering the wall's film
# (vn_film), the normal speed when the contact ended (vn_out, > 0 leaving) and the impact's
# Stokes number (st); NaN where they do not apply
RECORD_COLUMNS = ("t", "x", "y", "z", "tag", "vn", "vt", "fmax", "duration", "gid", "feature",
                  "impulse", "vn_film", "vn_out", "st")
N_RECORD = len(RECORD_COLUMNS)


@dataclass
class Walls:
    """Static walls.  Add primitives with :meth:`plane`, :meth:`cylinder`, :meth:`triangles`."""

    planes: list = field(default_factory=list)  # (point, normal, material, tag)
    cylinders: list = field(default_factory=list)  # (p0, axis, radius, length, inside, material, tag)
    meshes: list = field(default_factory=list)  # (vertices, faces, material, tag)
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

    def triangles(self, vertices, faces, material: int = 0, tag: str = "wall") -> "Walls":
        """A triangle mesh (vertices (nv, 3), faces (nt, 3) of vertex indices), e.g. a gmsh
        surface or an STL file (:func:`read_stl`).  Contacts are two-sided; each sphere gets one
        contact per touched face, edge or vertex, with faces taking precedence over their edges
        and edges over their vertices (so a sphere on the shared edge of two co-planar triangles
        feels one contact)."""
        V = np.asarray(vertices, float)
        T = np.asarray(faces, np.int64)
        if V.ndim != 2 or V.shape[1] != 3 or T.ndim != 2 or T.shape[1] != 3:
            raise DEMError(f"triangles: vertices {V.shape} and faces {T.shape} must be (nv, 3), (nt, 3)")
        if len(T) and (T.min() < 0 or T.max() >= len(V)):
            raise DEMError("triangles: a face refers to a vertex that does not exist")
        area = 0.5 * np.linalg.norm(np.cross(V[T[:, 1]] - V[T[:, 0]], V[T[:, 2]] - V[T[:, 0]]), axis=1)
        if np.any(area <= 0):
            raise DEMError(f"triangles: {int(np.sum(area <= 0))} degenerate (zero-area) faces")
        self.meshes.append((V, T, int(material), self._tag(tag)))
        return self

    def arrays(self):
        """Packed arrays for the kernels: (P, Pi, C, Ci, V, Tv, Te, Ti, Ev)."""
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
        Vs, Ts, Ti = [np.zeros((0, 3))], [np.zeros((0, 3), np.int64)], [np.zeros((0, 2), np.int64)]
        off = 0
        for V, T, m, t in self.meshes:
            Vs.append(V)
            Ts.append(T + off)
            Ti.append(np.tile([m, t], (len(T), 1)))
            off += len(V)
        V, Tv, Ti = np.concatenate(Vs), np.concatenate(Ts), np.concatenate(Ti).astype(np.int64)
        # unique edges (sorted vertex pairs) and the three edges of every face
        e = np.sort(np.stack([Tv[:, [0, 1]], Tv[:, [1, 2]], Tv[:, [2, 0]]], axis=1), axis=2)
        Ev, inv = np.unique(e.reshape(-1, 2), axis=0, return_inverse=True)
        Te = inv.reshape(-1, 3).astype(np.int64)
        Es, El = _csr(Te, len(Ev))
        Vs_, Vl = _csr(Tv, len(V))
        return (P, Pi, C, Ci, V, Tv, Te, Ti, Ev.astype(np.int64).reshape(-1, 2), Es, El, Vs_, Vl)

    def materials(self) -> set[int]:
        return ({p[2] for p in self.planes} | {c[5] for c in self.cylinders}
                | {m[2] for m in self.meshes})


def _csr(items, n):
    """Inverse of a (nt, 3) table: for each of the n items, the rows (triangles) that hold it."""
    rows = np.repeat(np.arange(len(items)), items.shape[1])
    flat = items.ravel()
    order = np.argsort(flat, kind="stable")
    start = np.zeros(n + 1, dtype=np.int64)
    np.add.at(start, flat + 1, 1)
    return np.cumsum(start), rows[order].astype(np.int64)


def read_stl(path: str):
    """Vertices and faces of an STL file (ASCII or binary), with coincident vertices merged."""
    with open(path, "rb") as f:
        data = f.read()
    if data[:5] == b"solid" and b"facet" in data[:1024]:
        pts = [list(map(float, line.split()[1:4])) for line in data.decode(errors="replace").splitlines()
               if line.strip().startswith("vertex")]
        P = np.array(pts, float)
    else:
        n = int(np.frombuffer(data[80:84], dtype="<u4")[0])
        rec = np.frombuffer(data[84:84 + 50 * n], dtype=np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)),
                                                                  ("a", "<u2")]))
        P = rec["v"].reshape(-1, 3).astype(float)
    if len(P) == 0 or len(P) % 3:
        raise DEMError(f"{path}: not a readable STL file")
    scale = max(1.0, float(np.abs(P).max()))
    V, inv = np.unique(np.round(P / scale, 12), axis=0, return_inverse=True)
    return V * scale, inv.reshape(-1, 3).astype(np.int64)


def read_gmsh(path: str) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Surface triangles of a gmsh file (.msh, or a .geo that gmsh meshes), per 2D physical
    group name: {name: (vertices, faces)}, ready for :meth:`Walls.triangles` with ``tag=name``.
    Second-order triangles contribute their corner nodes.  Needs the gmsh Python module."""
    try:
        import gmsh
    except ImportError as err:
        raise DEMError(f"{path}: reading gmsh files needs the gmsh module ({err})") from None
    if not os.path.exists(path):
        raise DEMError(f"{path}: no such file")
    # gmsh < 4.9 has no isInitialized: then this opens (and closes) its own gmsh session
    started = not getattr(gmsh, "isInitialized", lambda: False)()
    if started:
        gmsh.initialize()
    gmsh.option.setNumber("General.Terminal", 0)
    try:
        gmsh.open(path)
        if path.endswith(".geo"):
            gmsh.model.mesh.generate(2)
        tags, xyz, _ = gmsh.model.mesh.getNodes()
        where = np.full(int(tags.max()) + 1 if len(tags) else 0, -1, dtype=np.int64)
        where[tags.astype(np.int64)] = np.arange(len(tags))
        xyz = xyz.reshape(-1, 3)
        out = {}
        for dim, grp in gmsh.model.getPhysicalGroups(2):
            name = gmsh.model.getPhysicalName(dim, grp) or f"surface_{grp}"
            faces = []
            for ent in gmsh.model.getEntitiesForPhysicalGroup(dim, grp):
                types, _, nodes = gmsh.model.mesh.getElements(2, ent)
                for et, nd in zip(types, nodes):
                    kind, _, _, nn = gmsh.model.mesh.getElementProperties(et)[:4]
                    if kind.startswith("Triangle"):
                        faces.append(nd.astype(np.int64).reshape(-1, nn)[:, :3])
                    else:
                        raise DEMError(f"{path}: physical surface {name!r} has non-triangle "
                                       f"elements; mesh it with triangles")
            if not faces:
                continue
            F = where[np.concatenate(faces)]
            used, inv = np.unique(F, return_inverse=True)
            out[name] = (xyz[used].copy(), inv.reshape(-1, 3).astype(np.int64))
    finally:
        if started:
            gmsh.finalize()
    if not out:
        raise DEMError(f"{path}: no 2D physical group with triangles")
    return out


# --- kernels ------------------------------------------------------------------------------------------
from numba import njit, prange  # noqa: E402

from .contact import hertz_mindlin, rolling_torque  # noqa: E402
from .materials import C_N, C_T, E_REST, E_STAR, ETA_R, G_STAR, MU_R, MU_S  # noqa: E402
from .lubrication import wall_film  # noqa: E402
from .restitution import L_MODEL, L_MU, L_OUTER, L_RHO, stokes_number, wet_damping  # noqa: E402


@njit(cache=True)
def cylinder_gap(r0, r1, r2, ax, ay, az, radius_c, length, inside, R):
    """Gap between a sphere of radius R, centred at r from the cylinder's start point, and the
    lateral surface (axis a, radius radius_c, length ``length``; ``inside``: a pipe), and the
    unit normal from the wall towards the sphere: (on the lateral surface's span, h, nx, ny, nz).
    Scalars in and out, so that the contact and film loops call it per cylinder for free."""
    sa = r0 * ax + r1 * ay + r2 * az
    if sa < 0.0 or sa > length:
        return False, 0.0, 0.0, 0.0, 0.0
    r0 -= sa * ax
    r1 -= sa * ay
    r2 -= sa * az
    rho = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
    if rho == 0.0:
        return False, 0.0, 0.0, 0.0, 0.0
    if inside:  # the wall pushes towards the axis
        return True, (radius_c - rho) - R, -r0 / rho, -r1 / rho, -r2 / rho
    return True, (rho - radius_c) - R, r0 / rho, r1 / rho, r2 / rho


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
                  material, pairs, rolling, dt, t, wfeat, whist, winfo, F, T, liquid, wtab,
                  wfilm):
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
    a = material[i]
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
        winfo[i, s, I_JN] = 0.0
        winfo[i, s, I_CN] = pairs[a, mat_w, C_N]
        winfo[i, s, I_VF] = np.nan
        winfo[i, s, I_ST] = np.nan
        if liquid[L_MODEL] > 0:
            m_t = mass[i] + 2.0 * math.pi / 3.0 * liquid[L_RHO] * R ** 3  # with the added mass
            winfo[i, s, I_ST] = stokes_number(m_t, R, vn, liquid[L_MU])
            if wfilm[i, 1] > 0.0:
                winfo[i, s, I_VF] = wfilm[i, 0]
            if liquid[L_MODEL] == 2:  # wet restitution from the impact's Stokes number
                winfo[i, s, I_CN] = wet_damping(pairs[a, mat_w, E_REST], m_t, R, vn,
                                                pairs[a, mat_w, E_STAR], liquid, wtab)
    cn = winfo[i, s, I_CN] if s >= 0 else pairs[a, mat_w, C_N]
    h = whist[i, row]
    fx, fy, fz, fn, h[0], h[1], h[2] = hertz_mindlin(
        nx, ny, nz, delta, vx, vy, vz, R, mass[i], pairs[a, mat_w, E_STAR], pairs[a, mat_w, G_STAR],
        cn, pairs[a, mat_w, C_T], pairs[a, mat_w, MU_S], dt, h[0], h[1], h[2])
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
        mx, my, mz, h[3], h[4], h[5] = rolling_torque(
            rolling, nx, ny, nz, wx, wy, wz, R, fn, delta, ieff, pairs[a, mat_w, E_STAR],
            pairs[a, mat_w, MU_R], pairs[a, mat_w, ETA_R], dt, h[3], h[4], h[5])
        T[i, 0] += mx
        T[i, 1] += my
        T[i, 2] += mz
    if s < 0:
        return np.int64(0)
    if fn > winfo[i, s, I_FMAX]:
        winfo[i, s, I_FMAX] = fn
    winfo[i, s, I_JN] += fn * dt
    winfo[i, s, I_NX] = nx
    winfo[i, s, I_NY] = ny
    winfo[i, s, I_NZ] = nz
    return np.int64(1) << np.int64(s)


@njit(cache=True, parallel=True)
def wall_forces(x, v, omega, radius, mass, inertia, material, gid, near, geom, tstart, tlist,
                pairs, rolling, dt, t, wfeat, whist, winfo, ended, F, T, liquid, wtab, wfilm,
                nchunk, g, D, ntag, dt_film):
    """Add wall contact forces to F, T of the particles ``near`` walls; closes ended contacts
    into ``ended`` (gid column >= 0).  ``geom`` is :meth:`Walls.arrays`; ``tstart``/``tlist``
    the candidate triangles per particle; ``liquid``, ``wtab``, ``wfilm``: the immersed-
    collision parameters (:mod:`dem.lubrication`), the wet model's β table and each particle's
    film entry speed (and 1 while in a film).  With the film model also the wall films'
    damping tensors D over the step ``dt_film`` (``g``: :func:`dem.lubrication.regular_table`,
    ``ntag`` the number of wall tags: one film per tagged triangle surface).

    Returns (number of contacts ended, number of contacts without a free slot)."""
    # Chunks, not particles, are the parallel items: a call per particle costs more than its
    # work (argument increfs), and numba 0.68 parfors fail on the body inlined under prange.
    # A chunk's call costs about as much as a few contacts (its two dozen array arguments), so
    # ``nchunk`` is a few per thread: enough to even out their loads, few enough to cost nothing.
    nq = near.shape[0]
    nc = max(1, min(nq, nchunk))
    films = liquid[L_MODEL] == 1.0
    scratch = np.empty((nq if films else 1, max(ntag, 1), 4))  # nearest point per tagged mesh
    n_end = 0
    n_over = 0
    for c in prange(nc):
        ne, over = _walls_chunk(c * nq // nc, (c + 1) * nq // nc, near, x, v, omega, radius, mass,
                                inertia, material, gid, geom, tstart, tlist, pairs, rolling, dt,
                                t, wfeat, whist, winfo, ended, F, T, liquid, wtab, wfilm, films,
                                dt_film, g, D, scratch)
        n_end += ne
        n_over += over
    return n_end, n_over


@njit(cache=True)
def _walls_chunk(lo, hi, near, x, v, omega, radius, mass, inertia, material, gid, geom, tstart,
                 tlist, pairs, rolling, dt, t, wfeat, whist, winfo, ended, F, T, liquid, wtab,
                 wfilm, films, dt_film, g, D, scratch):
    """All wall contacts of the particles near[lo:hi]: (contacts ended, without a free slot);
    with ``films`` also their wall films (:func:`dem.lubrication.wall_film`) over the step
    ``dt_film``, from the same gaps and nearest points."""
    P, Pi, C, Ci, V, Tv, Te, Ti, Ev, Es, El, Vs, Vl = geom
    npl = P.shape[0]
    f0 = npl + C.shape[0]  # first face feature id
    nT = Tv.shape[0]
    nE = Ev.shape[0]
    n_end = 0
    n_over = 0
    ntag = scratch.shape[1]
    for q in range(lo, hi):
        i = near[q]
        R = radius[i]
        seen = np.int64(0)
        # the film's reach: a step moves a sphere by far less than R
        freach = 2.0 * liquid[L_OUTER] * R
        hb, vb = np.inf, 0.0  # the nearest film's gap and entry speed
        if films:
            for c in range(6):
                D[i, c] = 0.0
        for k in range(npl):
            d = ((x[i, 0] - P[k, 0]) * P[k, 3] + (x[i, 1] - P[k, 1]) * P[k, 4]
                 + (x[i, 2] - P[k, 2]) * P[k, 5])
            if d < R:
                b = _wall_contact(i, k, Pi[k, 1], Pi[k, 0], P[k, 3], P[k, 4], P[k, 5], R - d, x,
                                  v, omega, radius, mass, inertia, material, pairs, rolling, dt, t,
                                  wfeat, whist, winfo, F, T, liquid, wtab, wfilm)
                seen |= b
                n_over += b == 0
            if films and d - R < freach:
                hk, vk = wall_film(i, P[k, 3], P[k, 4], P[k, 5], d - R, v, radius, dt_film,
                                   liquid, g, D)
                if hk < hb:
                    hb, vb = hk, vk
        for k in range(C.shape[0]):
            on, h, nx, ny, nz = cylinder_gap(x[i, 0] - C[k, 0], x[i, 1] - C[k, 1],
                                             x[i, 2] - C[k, 2], C[k, 3], C[k, 4], C[k, 5],
                                             C[k, 6], C[k, 7], Ci[k, 0] == 1, R)
            if not on:
                continue
            if films and h < freach:
                hk, vk = wall_film(i, nx, ny, nz, h, v, radius, dt_film, liquid, g, D)
                if hk < hb:
                    hb, vb = hk, vk
            delta = -h
            if delta > 0.0:
                b = _wall_contact(i, npl + k, Ci[k, 2], Ci[k, 1], nx, ny, nz, delta, x, v, omega,
                                  radius, mass, inertia,
                                  material, pairs, rolling, dt, t, wfeat, whist, winfo, F, T,
                                  liquid, wtab, wfilm)
                seen |= b
                n_over += b == 0
        if nT > 0:
            R2 = R * R
            px, py, pz = x[i, 0], x[i, 1], x[i, 2]
            near_pt = scratch[q if films else 0]  # per tag: d² and the nearest point
            if films:
                for tg in range(ntag):
                    near_pt[tg, 0] = np.inf
            for p in range(tstart[i], tstart[i + 1]):
                tri = tlist[p]
                cx, cy, cz, region = closest_on_triangle(px, py, pz, tri, V, Tv)
                d2 = (px - cx) ** 2 + (py - cy) ** 2 + (pz - cz) ** 2
                if films:
                    tg = Ti[tri, 1]
                    if d2 < near_pt[tg, 0]:
                        near_pt[tg, 0], near_pt[tg, 1], near_pt[tg, 2], near_pt[tg, 3] = (
                            d2, cx, cy, cz)
                if d2 >= R2 or d2 == 0.0:
                    continue
                f = triangle_feature(px, py, pz, R2, tri, region, V, Tv, Te, Ev, Es, El, Vs, Vl,
                                     nT, nE)
                if f < 0:
                    continue
                d = np.sqrt(d2)
                b = _wall_contact(i, f0 + f, Ti[tri, 1], Ti[tri, 0], (px - cx) / d, (py - cy) / d,
                                  (pz - cz) / d, R - d, x, v, omega, radius, mass, inertia,
                                  material, pairs, rolling, dt, t, wfeat, whist, winfo, F, T,
                                  liquid, wtab, wfilm)
                seen |= b
                n_over += b == 0
            if films and tstart[i + 1] > tstart[i]:  # one film per tagged surface
                for tg in range(ntag):
                    if near_pt[tg, 0] == np.inf or near_pt[tg, 0] == 0.0:
                        continue
                    d = math.sqrt(near_pt[tg, 0])
                    if d - R < freach:
                        hk, vk = wall_film(i, (px - near_pt[tg, 1]) / d,
                                           (py - near_pt[tg, 2]) / d, (pz - near_pt[tg, 3]) / d,
                                           d - R, v, radius, dt_film, liquid, g, D)
                        if hk < hb:
                            hb, vb = hk, vk
        for s in range(MAX_WALL_CONTACTS):
            if wfeat[i, s] >= 0 and (seen >> s) & 1 == 0:
                _close(i, s, t, gid, v, wfeat, whist, winfo, ended)
                n_end += 1
        if films:  # after the contacts, which read the entry speed of the step before
            if hb < np.inf:
                if wfilm[i, 1] == 0.0:
                    wfilm[i, 0] = vb
                    wfilm[i, 1] = 1.0
            else:
                wfilm[i, 1] = 0.0
    return n_end, n_over


@njit(cache=True, parallel=True)
def near_walls(x, radius, n, geom, tstart, reach):
    """Particles within R + reach of a plane or cylinder, or with candidate triangles: the only
    ones that can touch a wall before the next neighbour-list rebuild."""
    P, C = geom[0], geom[2]
    nT = geom[5].shape[0]
    flag = np.zeros(n, dtype=np.bool_)
    for i in prange(n):
        r = radius[i] + reach
        hit = nT > 0 and tstart[i + 1] > tstart[i]
        for k in range(P.shape[0]):
            d = ((x[i, 0] - P[k, 0]) * P[k, 3] + (x[i, 1] - P[k, 1]) * P[k, 4]
                 + (x[i, 2] - P[k, 2]) * P[k, 5])
            if d < r:
                hit = True
        for k in range(C.shape[0]):
            r0 = x[i, 0] - C[k, 0]
            r1 = x[i, 1] - C[k, 1]
            r2 = x[i, 2] - C[k, 2]
            sa = r0 * C[k, 3] + r1 * C[k, 4] + r2 * C[k, 5]
            if sa < -r or sa > C[k, 7] + r:
                continue
            rho = np.sqrt(max(r0 * r0 + r1 * r1 + r2 * r2 - sa * sa, 0.0))
            if abs(rho - C[k, 6]) < r:
                hit = True
        flag[i] = hit
    return np.nonzero(flag)[0].astype(np.int64)


@njit(cache=True)
def permute_contacts(order, m, wfeat, whist, winfo):
    """The wall-contact slots in a rebuild's order (new row k: old row order[k]; rows from m on
    get none).  Only the rows with an open contact carry their history and info: a slot's are
    reset when a contact opens in it, so the other rows' are never read (and most particles
    touch no wall: this is most of a rebuild's copying saved)."""
    ns = wfeat.shape[1]
    feat = np.empty((m, ns), dtype=np.int64)
    rows = np.empty(m, dtype=np.int64)
    na = 0
    for k in range(m):
        o = order[k]
        active = False
        for s in range(ns):
            feat[k, s] = wfeat[o, s]
            active |= wfeat[o, s] >= 0
        if active:
            rows[na] = k
            na += 1
    hist = np.empty((na, whist.shape[1], whist.shape[2]))
    info = np.empty((na, winfo.shape[1], winfo.shape[2]))
    for a in range(na):
        hist[a] = whist[order[rows[a]]]
        info[a] = winfo[order[rows[a]]]
    wfeat[:m] = feat
    wfeat[m:] = -1
    for a in range(na):
        whist[rows[a]] = hist[a]
        winfo[rows[a]] = info[a]


@njit(cache=True)
def permute_films(order, near, wfilm, wdamp):
    """The wall-film rows in a rebuild's order (new row k: old row order[k]) for the particles
    ``near`` walls (new rows); every other row zero, since no wall film reaches it."""
    nn = near.shape[0]
    f = np.empty((nn, wfilm.shape[1]))
    d = np.empty((nn, wdamp.shape[1]))
    for a in range(nn):
        f[a] = wfilm[order[near[a]]]
        d[a] = wdamp[order[near[a]]]
    wfilm[:] = 0.0
    wdamp[:] = 0.0
    for a in range(nn):
        wfilm[near[a]] = f[a]
        wdamp[near[a]] = d[a]


@njit(cache=True)
def _close(i, s, t, gid, v, wfeat, whist, winfo, ended):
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
    e[11] = winfo[i, s, I_JN]
    e[12] = winfo[i, s, I_VF]
    e[13] = v[i, 0] * winfo[i, s, I_NX] + v[i, 1] * winfo[i, s, I_NY] + v[i, 2] * winfo[i, s, I_NZ]
    e[14] = winfo[i, s, I_ST]
    wfeat[i, s] = -1
    for c in range(6):
        whist[i, s, c] = 0.0


@njit(cache=True)
def collect_records(ended, near, records, n_rec):
    """Move closed contacts of the particles ``near`` walls (the only ones with wall contacts)
    from ``ended`` into ``records`` from row ``n_rec``; returns the new count (the caller keeps
    ``records`` large enough: at most len(near) * MAX_WALL_CONTACTS per step)."""
    for i in near:
        for s in range(MAX_WALL_CONTACTS):
            if ended[i, s, 9] >= 0:
                records[n_rec] = ended[i, s]
                ended[i, s, 9] = -1.0
                n_rec += 1
    return n_rec


@njit(cache=True)
def closest_on_triangle(px, py, pz, t, V, Tv):
    """Closest point of triangle t to p and its region: 0 face, 1-3 edge k-1 (v0v1, v1v2, v2v0),
    4-6 vertex k-4 (Ericson 2005, Real-Time Collision Detection, §5.1.5)."""
    a, b, c = Tv[t, 0], Tv[t, 1], Tv[t, 2]
    ax, ay, az = V[a, 0], V[a, 1], V[a, 2]
    abx, aby, abz = V[b, 0] - ax, V[b, 1] - ay, V[b, 2] - az
    acx, acy, acz = V[c, 0] - ax, V[c, 1] - ay, V[c, 2] - az
    apx, apy, apz = px - ax, py - ay, pz - az
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    if d1 <= 0.0 and d2 <= 0.0:
        return ax, ay, az, 4
    bpx, bpy, bpz = px - V[b, 0], py - V[b, 1], pz - V[b, 2]
    d3 = abx * bpx + aby * bpy + abz * bpz
    d4 = acx * bpx + acy * bpy + acz * bpz
    if d3 >= 0.0 and d4 <= d3:
        return V[b, 0], V[b, 1], V[b, 2], 5
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        w = d1 / (d1 - d3)
        return ax + w * abx, ay + w * aby, az + w * abz, 1
    cpx, cpy, cpz = px - V[c, 0], py - V[c, 1], pz - V[c, 2]
    d5 = abx * cpx + aby * cpy + abz * cpz
    d6 = acx * cpx + acy * cpy + acz * cpz
    if d6 >= 0.0 and d5 <= d6:
        return V[c, 0], V[c, 1], V[c, 2], 6
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        w = d2 / (d2 - d6)
        return ax + w * acx, ay + w * acy, az + w * acz, 3
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        bx, by, bz = V[b, 0], V[b, 1], V[b, 2]
        return bx + w * (V[c, 0] - bx), by + w * (V[c, 1] - by), bz + w * (V[c, 2] - bz), 2
    den = 1.0 / (va + vb + vc)
    v = vb * den
    w = vc * den
    return (ax + abx * v + acx * w, ay + aby * v + acy * w, az + abz * v + acz * w, 0)


@njit(cache=True)
def _dist2_region(px, py, pz, t, V, Tv):
    cx, cy, cz, r = closest_on_triangle(px, py, pz, t, V, Tv)
    return (px - cx) ** 2 + (py - cy) ** 2 + (pz - cz) ** 2, r


@njit(cache=True)
def _edge_has(Ev, e, vtx):
    return Ev[e, 0] == vtx or Ev[e, 1] == vtx


@njit(cache=True)
def triangle_feature(px, py, pz, R2, t, region, V, Tv, Te, Ev, Es, El, Vs, Vl, nT, nE):
    """Feature id (relative to the first face) of the contact of triangle t in ``region``, or -1
    when it is not a contact of its own: faces win over their edges and vertices, edges over
    their vertices, and of several triangles reporting one edge or vertex the lowest wins; an
    edge or vertex whose closest point is not a local minimum of the distance to the surface
    (the sphere's centre lies over a neighbouring face, as when the contact patch on a flat
    mesh covers a vertex) is no contact either."""
    if region == 0:
        return t
    if region <= 3:
        e = Te[t, region - 1]
        for q in range(Es[e], Es[e + 1]):
            u = El[q]
            if u == t:
                continue
            d2, r = _dist2_region(px, py, pz, u, V, Tv)
            if d2 < R2 and (r == 0 or (1 <= r <= 3 and Te[u, r - 1] == e and u < t)):
                return -1
        if not _edge_is_minimum(px, py, pz, e, V, Tv, Ev, Es, El):
            return -1
        return nT + e
    vtx = Tv[t, region - 4]
    for q in range(Vs[vtx], Vs[vtx + 1]):
        u = Vl[q]
        if u == t:
            continue
        d2, r = _dist2_region(px, py, pz, u, V, Tv)
        if d2 < R2:
            if r == 0:
                return -1
            if 1 <= r <= 3 and _edge_has(Ev, Te[u, r - 1], vtx):
                return -1
            if r >= 4 and Tv[u, r - 4] == vtx and u < t:
                return -1
    if not _vertex_is_minimum(px, py, pz, vtx, V, Tv, Vs, Vl):
        return -1
    return nT + nE + vtx


_ANGLE_TOL = 1e-9  # cosine tolerance of the local-minimum tests: rounding, not geometry


@njit(cache=True)
def _edge_is_minimum(px, py, pz, e, V, Tv, Ev, Es, El):
    """Whether the closest point c of edge e to p is a local minimum of the distance over the
    edge's faces: moving from c into any adjacent face must not bring it closer to p."""
    a, b = Ev[e, 0], Ev[e, 1]
    ex, ey, ez = V[b, 0] - V[a, 0], V[b, 1] - V[a, 1], V[b, 2] - V[a, 2]
    ee = ex * ex + ey * ey + ez * ez
    s = ((px - V[a, 0]) * ex + (py - V[a, 1]) * ey + (pz - V[a, 2]) * ez) / ee
    s = min(1.0, max(0.0, s))
    wx, wy, wz = px - V[a, 0] - s * ex, py - V[a, 1] - s * ey, pz - V[a, 2] - s * ez
    w = math.sqrt(wx * wx + wy * wy + wz * wz)
    for q in range(Es[e], Es[e + 1]):
        u = El[q]
        o = Tv[u, 0]
        for k in range(3):
            if Tv[u, k] != a and Tv[u, k] != b:
                o = Tv[u, k]
        ox, oy, oz = V[o, 0] - V[a, 0], V[o, 1] - V[a, 1], V[o, 2] - V[a, 2]
        f = (ox * ex + oy * ey + oz * ez) / ee
        mx, my, mz = ox - f * ex, oy - f * ey, oz - f * ez  # into face u, normal to the edge
        m = math.sqrt(mx * mx + my * my + mz * mz)
        if wx * mx + wy * my + wz * mz > _ANGLE_TOL * w * m:
            return False
    return True


@njit(cache=True)
def _vertex_is_minimum(px, py, pz, vtx, V, Tv, Vs, Vl):
    """Whether vertex vtx is a local minimum of the distance to p: no edge leaving it (and so
    no face around it) leads closer to p."""
    wx, wy, wz = px - V[vtx, 0], py - V[vtx, 1], pz - V[vtx, 2]
    w = math.sqrt(wx * wx + wy * wy + wz * wz)
    for q in range(Vs[vtx], Vs[vtx + 1]):
        u = Vl[q]
        for k in range(3):
            o = Tv[u, k]
            if o == vtx:
                continue
            dx, dy, dz = V[o, 0] - V[vtx, 0], V[o, 1] - V[vtx, 1], V[o, 2] - V[vtx, 2]
            d = math.sqrt(dx * dx + dy * dy + dz * dz)
            if wx * dx + wy * dy + wz * dz > _ANGLE_TOL * w * d:
                return False
    return True


def bin_base(V, Tv) -> float:
    """1/64 of the triangles' extent: the smallest edge of :func:`bin_size`."""
    if not len(Tv):
        return 1.0
    P = V[np.unique(Tv)]
    return float((P.max(axis=0) - P.min(axis=0)).max()) / 64.0 or 1.0


def bin_size(base: float, rmax: float, reach: float) -> float:
    """Edge of the triangle bins: ``base`` (:func:`bin_base`: at most 64 bins a direction), or
    the power-of-two multiple of it that covers 2 (R_max + reach).  Any size gives the same
    candidates (a particle looks at every bin its reach overlaps); rounding it lets the rebuilds
    of a changing skin reuse the bins (:class:`dem.DEMSolver` keeps them)."""
    need = 2.0 * (rmax + reach)
    return base if need <= base else base * 2.0 ** math.ceil(math.log2(need / base))


@njit(cache=True)
def triangle_bins(V, Tv, h):
    """The triangles binned by bounding box into a uniform grid of cells of edge h: (their boxes
    lo, hi, their cell ranges, the grid's origin, its dims, CSR start and list of the bins)."""
    nT = Tv.shape[0]
    lo = np.empty((nT, 3))
    hi = np.empty((nT, 3))
    for t in range(nT):
        for d in range(3):
            a, b, c = V[Tv[t, 0], d], V[Tv[t, 1], d], V[Tv[t, 2], d]
            lo[t, d] = min(a, min(b, c))
            hi[t, d] = max(a, max(b, c))
    glo = np.empty(3)
    dims = np.empty(3, dtype=np.int64)
    for d in range(3):
        glo[d] = lo[:, d].min()
        dims[d] = int((hi[:, d].max() - glo[d]) / h) + 1
    tc = np.empty((nT, 6), dtype=np.int64)  # cell range of each triangle's box
    for t in range(nT):
        for d in range(3):
            tc[t, d] = min(dims[d] - 1, int((lo[t, d] - glo[d]) / h))
            tc[t, 3 + d] = min(dims[d] - 1, int((hi[t, d] - glo[d]) / h))
    bstart = np.zeros(dims[0] * dims[1] * dims[2] + 1, dtype=np.int64)
    for t in range(nT):
        for a in range(tc[t, 0], tc[t, 3] + 1):
            for b in range(tc[t, 1], tc[t, 4] + 1):
                for c in range(tc[t, 2], tc[t, 5] + 1):
                    bstart[(a * dims[1] + b) * dims[2] + c + 1] += 1
    for k in range(len(bstart) - 1):
        bstart[k + 1] += bstart[k]
    bins = np.empty(bstart[-1], dtype=np.int64)
    fill = bstart[:-1].copy()
    for t in range(nT):
        for a in range(tc[t, 0], tc[t, 3] + 1):
            for b in range(tc[t, 1], tc[t, 4] + 1):
                for c in range(tc[t, 2], tc[t, 5] + 1):
                    k = (a * dims[1] + b) * dims[2] + c
                    bins[fill[k]] = t
                    fill[k] += 1
    return lo, hi, tc, glo, dims, bstart, bins


def triangle_candidates(x, radius, n, V, Tv, reach, bins=None):
    """Per particle, the triangles closer than R + reach (CSR: start, list); called at
    neighbour-list rebuilds, with the :func:`triangle_bins` of edge h (made here when not
    given: ``bins = (h, triangle_bins(V, Tv, h))``).  A particle looks only at the bins its
    reach overlaps, and takes a triangle from the first such bin only."""
    if bins is None:
        rmax = float(radius[:n].max()) if n else 0.0
        h = bin_size(bin_base(V, Tv), rmax, reach)
        bins = (h, triangle_bins(V, Tv, h))
    return _triangle_query(x, radius, n, V, Tv, reach, bins[0], *bins[1])


@njit(cache=True, parallel=True)
def _triangle_query(x, radius, n, V, Tv, reach, h, lo, hi, tc, glo, dims, bstart, bins):
    count = np.zeros(n + 1, dtype=np.int64)
    for i in prange(n):
        count[i + 1] = _candidates(x, radius[i] + reach, i, lo, hi, tc, glo, h, dims, bstart,
                                   bins, V, Tv, 0, count, False)
    for i in range(n):
        count[i + 1] += count[i]
    out = np.empty(count[n], dtype=np.int64)
    for i in prange(n):
        _candidates(x, radius[i] + reach, i, lo, hi, tc, glo, h, dims, bstart, bins, V, Tv,
                    count[i], out, True)
    return count, out


@njit(cache=True)
def _candidates(x, r, i, lo, hi, tc, glo, h, dims, bstart, bins, V, Tv, k0, out, fill):
    k = k0
    q = np.empty(6, dtype=np.int64)  # the particle's cell range
    for d in range(3):
        a = int(math.floor((x[i, d] - r - glo[d]) / h))
        b = int(math.floor((x[i, d] + r - glo[d]) / h))
        if b < 0 or a >= dims[d]:
            return 0
        q[d] = max(a, 0)
        q[3 + d] = min(b, dims[d] - 1)
    for a in range(q[0], q[3] + 1):
        for b in range(q[1], q[4] + 1):
            for c in range(q[2], q[5] + 1):
                cell = (a * dims[1] + b) * dims[2] + c
                for p in range(bstart[cell], bstart[cell + 1]):
                    t = bins[p]
                    # the first cell shared by the two ranges owns the pair: no duplicates
                    if (a != max(q[0], tc[t, 0]) or b != max(q[1], tc[t, 1])
                            or c != max(q[2], tc[t, 2])):
                        continue
                    if (x[i, 0] + r < lo[t, 0] or x[i, 0] - r > hi[t, 0]
                            or x[i, 1] + r < lo[t, 1] or x[i, 1] - r > hi[t, 1]
                            or x[i, 2] + r < lo[t, 2] or x[i, 2] - r > hi[t, 2]):
                        continue
                    d2, _ = _dist2_region(x[i, 0], x[i, 1], x[i, 2], t, V, Tv)
                    if d2 < r * r:
                        if fill:
                            out[k] = t
                        k += 1
    return k - k0
