"""Ghost particles for a DEM split over MPI ranks.

Each rank advances the particles it owns (rows ``[0, n)`` of its :class:`ParticleSet`); copies
of the other ranks' particles that may touch one of them before the next neighbour-list
rebuild are kept as *ghost* rows ``[n, n + n_ghost)``.  A pair between an owned particle and a
ghost is evaluated on both ranks, each keeping the force on its own particle and its own copy of
the tangential history (LAMMPS' ``newton off``), so ghosts need their positions and velocities
refreshed every step but send nothing back.

Who owns what is the caller's (the coupling hands a particle to the rank whose fluid cell holds
its centre, :meth:`DEMSolver.migrate`).  Ghosts are chosen on a voxel grid common to every rank
(edge h): a rank's *territory* is the set of voxels its ``region`` boxes touch (the boxes of its
fluid cells, so that a particle whose sphere reaches into one of them is seen there) and the
voxels of its owned particles; a particle goes to every rank whose territory has a voxel within
k = ceil((R + R_max + skin) / h) voxels of its own.  Two centres closer than that reach are at
most k voxels apart along each axis, so no contact is missed; what is sent beyond the contact
shell is at most ~2h thick, whatever shape a rank's part has (bounding boxes of a bent part
cover most of the domain).  The territory's region part is exchanged once; at each rebuild only
the voxels of particles outside their owner's region go round.
"""

from __future__ import annotations

import numpy as np

from .errors import DEMError

# what a ghost carries at a rebuild (columns of the packed rows); at every step: x, v, omega
GHOST_FIELDS = ("x", "v", "omega", "radius", "mass", "inertia", "material", "gid")


def _width(ps, f) -> int:
    return int(np.prod(getattr(ps, f).shape[1:]))


def pack(ps, rows, fields) -> np.ndarray:
    """Rows of the particle set as one float64 array, the fields side by side (ids and
    materials are exact in float64 below 2^53)."""
    cols = [getattr(ps, f)[rows].reshape(len(rows), _width(ps, f)).astype(np.float64)
            for f in fields]
    return np.hstack(cols) if cols else np.zeros((len(rows), 0))


def unpack(ps, start, data, fields) -> None:
    """Write packed rows into the particle set from row ``start`` on."""
    c = 0
    k = len(data)
    for f in fields:
        a = getattr(ps, f)
        w = _width(ps, f)
        a[start:start + k] = data[:, c:c + w].reshape((k,) + a.shape[1:]).astype(a.dtype)
        c += w


def alltoallv(comm, parts: dict, width: int) -> tuple[np.ndarray, np.ndarray]:
    """Send ``parts[q]`` ((k_q, width) float64) to rank q; returns what arrived, in rank order,
    and the number of rows from each rank (collective)."""
    counts = np.zeros(comm.size, dtype=np.int64)
    for q, a in parts.items():
        counts[q] = len(a)
    return alltoallv_known(comm, parts, width, comm.alltoall(counts.tolist()))


# voxel (i, j, k) packed in one int64, 21 bits an axis; indices clipped to +-2^19 around the
# origin (non-expansive: two points a voxel apart stay at most a voxel apart), so that adding an
# offset of up to 2^19 voxels never carries into the next field
_OFF, _LIM = 1 << 20, 1 << 19


def _pack3(i) -> np.ndarray:
    i = np.clip(i, -_LIM, _LIM).astype(np.int64) + _OFF
    return (i[:, 0] << 42) | (i[:, 1] << 21) | i[:, 2]


def _unpack3(ids) -> np.ndarray:
    """(n, 3) voxel indices of packed ids (the inverse of :func:`_pack3` inside its clip)."""
    ids = np.asarray(ids, np.int64)
    m = (1 << 21) - 1
    return np.column_stack([ids >> 42, (ids >> 21) & m, ids & m]) - _OFF


def near_box(ids, lo, hi, k: int) -> np.ndarray:
    """The ids among the packed voxel ids ``ids`` within k voxels (along each axis) of the
    box of voxel indices [lo, hi]: no other can be within k of a voxel in it."""
    if len(ids) == 0:
        return ids
    ijk = _unpack3(ids)
    return ids[np.all((ijk >= lo - k) & (ijk <= hi + k), axis=1)]


def voxels(x, h: float) -> np.ndarray:
    """Packed voxel ids of points x (n, 3) on the grid of edge h."""
    return _pack3(np.floor(np.asarray(x, float).reshape(-1, 3) / h))


def box_voxels(boxes, h: float, which: bool = False):
    """Sorted ids of every voxel that boxes (m, 6: lo, hi) touch; with ``which``, also the
    first box that touches each."""
    b = np.asarray(boxes, float).reshape(-1, 6)
    if len(b) == 0:
        none = np.zeros(0, dtype=np.int64)
        return (none, none) if which else none
    lo = np.floor(b[:, :3] / h).astype(np.int64)
    span = np.floor(b[:, 3:] / h).astype(np.int64) - lo + 1
    span = np.maximum(span, 1)
    count = span.prod(axis=1)
    if count.sum() > 5e7:
        raise DEMError(f"halo: the region boxes cover {int(count.sum())} voxels of edge {h:.3g} m"
                       " (more than 5e7): the voxel edge is too small for the boxes")
    box = np.repeat(np.arange(len(b)), count)
    local = np.arange(len(box)) - np.repeat(np.cumsum(count) - count, count)
    sy, sz = span[box, 1], span[box, 2]
    ijk = lo[box] + np.column_stack([local // (sy * sz), (local // sz) % sy, local % sz])
    if not which:
        return np.unique(_pack3(ijk))
    ids, first = np.unique(_pack3(ijk), return_index=True)
    return ids, box[first]


def dilate(ids, k: int) -> np.ndarray:
    """Sorted ids of the voxels within k voxels (along each axis) of the voxels ``ids``."""
    if len(ids) == 0:
        return np.zeros(0, dtype=np.int64)
    d = np.arange(-k, k + 1, dtype=np.int64)
    off = ((d[:, None, None] << 42) + (d[None, :, None] << 21) + d[None, None, :]).ravel()
    return np.unique((np.asarray(ids, np.int64)[:, None] + off[None, :]).ravel())


def lookup(sorted_ids, ids) -> tuple[np.ndarray, np.ndarray]:
    """(index, hit): where each of ``ids`` is in the sorted array ``sorted_ids``, and whether it
    is there at all (index is meaningless where hit is False)."""
    if len(sorted_ids) == 0:
        return np.zeros(len(ids), dtype=np.int64), np.zeros(len(ids), dtype=np.bool_)
    i = np.minimum(np.searchsorted(sorted_ids, ids), len(sorted_ids) - 1)
    return i, sorted_ids[i] == ids


def member(sorted_ids, ids) -> np.ndarray:
    """Whether each of ``ids`` is in the sorted array ``sorted_ids``."""
    return lookup(sorted_ids, ids)[1]


class Halo:
    """The ghost layer of one rank.

    Args:
        comm: the communicator the particles are split over (mpi4py).
        region: boxes of this rank's part of the domain ((m, 6) lo, hi corners, or one (lo, hi)
            pair), or None (then only its particles make its territory).
        voxel: the voxel edge h (the same on every rank); None: the contact reach at the first
            build (R_max + R_max + skin).  About the fluid cells' size suits cell boxes.
    """

    def __init__(self, comm, region=None, voxel: float | None = None):
        self.comm = comm
        if region is None:
            boxes = np.zeros((0, 6))
        elif len(region) == 2 and np.shape(region[0]) == (3,):
            boxes = np.concatenate([np.asarray(region[0], float), np.asarray(region[1], float)])
        else:
            boxes = np.asarray(region, float)
        if boxes.size % 6:
            raise DEMError(f"halo region: boxes of 6 numbers (lo, hi) each, got shape "
                           f"{np.shape(region)}")
        self.boxes = boxes.reshape(-1, 6)
        self.boxes = self.boxes[np.all(np.isfinite(self.boxes), axis=1)]
        if voxel is not None and not voxel > 0:
            raise DEMError(f"halo voxel = {voxel!r}: must be > 0 (m)")
        self.voxel = None if voxel is None else float(voxel)
        self._region = None  # sorted voxel ids of each rank's region (from the first build)
        self._dilated: dict = {}  # (rank, k) -> those dilated by k voxels
        self.send: dict[int, np.ndarray] = {}  # rank -> owned rows it holds as ghosts
        self.recv_counts = np.zeros(comm.size, dtype=np.int64)  # ghosts from each rank
        self.n_ghost = 0
        self.gid = np.zeros(0, dtype=np.int64)  # the ghosts' ids as of the last build
        self.built = np.zeros(2, dtype=np.int64)  # ghosts and owned rows, summed over builds
        self._flag = np.zeros(1, dtype=np.int32)

    def any(self, flag: bool) -> bool:
        """True on every rank if ``flag`` is true on some rank (collective; once a step, so
        through a buffer, not a pickled object)."""
        from mpi4py import MPI
        self._flag[0] = bool(flag)
        self.comm.Allreduce(MPI.IN_PLACE, self._flag, op=MPI.MAX)
        return bool(self._flag[0])

    def max(self, value: float) -> float:
        from mpi4py import MPI
        return float(self.comm.allreduce(float(value), op=MPI.MAX))

    def region_voxels(self, q: int) -> np.ndarray:
        """Sorted voxel ids of rank q's region (collective on the first call: every rank's
        are gathered once)."""
        if self._region is None:
            if self.voxel is None:
                raise DEMError("halo: region voxels before the first build (voxel edge unset)")
            self._region = self.comm.allgather(box_voxels(self.boxes, self.voxel))
        return self._region[q]

    def _near_region(self, q: int, k: int) -> np.ndarray:
        key = (q, k)
        if key not in self._dilated:
            self._dilated[key] = dilate(self.region_voxels(q), k)
        return self._dilated[key]

    def build(self, ps, n: int, reach: float) -> int:
        """Fetch the ghosts for owned rows ``[0, n)``: every other rank's particles that may
        come within R + ``reach`` of one of this rank's particles or of its region before the
        next rebuild (``reach`` = R_max + skin, the same on every rank); they are written to
        rows ``[n, n + n_ghost)``.  Returns n_ghost (collective)."""
        comm = self.comm
        x = ps.x[:n]
        rmax = float(ps.radius[:n].max()) if n else 0.0
        if self.voxel is None:
            self.voxel = self.max(reach + rmax)
        h = self.voxel
        vox = voxels(x, h)
        # particles outside their own region: the rest of this rank's territory
        outside = np.unique(vox[~member(self.region_voxels(comm.rank), vox)])
        transit = comm.allgather(outside)
        k = int(np.ceil((reach + rmax) / h * (1 + 1e-12)))  # this rank's largest sphere
        ijk = _unpack3(vox)
        lo, hi = (ijk.min(axis=0), ijk.max(axis=0)) if n else (np.zeros(3), -np.ones(3))
        parts = {}
        self.send = {}
        for q in range(comm.size):
            if q == comm.rank:
                continue
            # the other rank's particles' voxels that can be near some of ours: dilating only
            # those (the layer at the interface, not all of a rank's particles in DEM-only use)
            near = (member(self._near_region(q, k), vox)
                    | member(dilate(near_box(transit[q], lo, hi, k), k), vox))
            rows = np.flatnonzero(near)
            self.send[q] = rows
            parts[q] = pack(ps, rows, GHOST_FIELDS)
        width = sum(_width(ps, f) for f in GHOST_FIELDS)
        data, self.recv_counts = alltoallv(comm, parts, width)
        g = len(data)
        ps._grow(n + g)
        unpack(ps, n, data, GHOST_FIELDS)
        ps.alive[n:n + g] = True
        self.n_ghost = g
        self.gid = ps.gid[n:n + g].copy()
        self.built += (g, n)
        return g

    def refresh(self, ps, n: int) -> None:
        """The ghosts' positions, velocities and spins from their owners (collective)."""
        parts = {}
        for q, rows in self.send.items():
            buf = np.empty((len(rows), 9))
            np.take(ps.x, rows, axis=0, out=buf[:, 0:3])
            np.take(ps.v, rows, axis=0, out=buf[:, 3:6])
            np.take(ps.omega, rows, axis=0, out=buf[:, 6:9])
            parts[q] = buf
        data, _ = alltoallv_known(self.comm, parts, 9, self.recv_counts)
        g = len(data)
        ps.x[n:n + g], ps.v[n:n + g], ps.omega[n:n + g] = data[:, 0:3], data[:, 3:6], data[:, 6:9]

    def _blocks(self) -> np.ndarray:
        return np.concatenate([[0], np.cumsum(self.recv_counts)])

    def forward(self, values) -> np.ndarray:
        """Per-particle ``values`` of the owned rows ((n, ...) array) -> the same for the
        ghost rows, from their owners (collective)."""
        a = np.asarray(values, dtype=np.float64)
        tail = a.shape[1:]
        w = int(np.prod(tail))
        flat = a.reshape(len(a), w)
        parts = {q: flat[rows] for q, rows in self.send.items()}
        data, _ = alltoallv_known(self.comm, parts, w, self.recv_counts)
        return data.reshape((len(data),) + tail)

    def reverse(self, values, n: int) -> np.ndarray:
        """Per-ghost ``values`` ((n_ghost, ...)) summed into the owners' rows: returns (n, ...)
        of what the other ranks' copies of this rank's n owned particles hold (collective)."""
        a = np.asarray(values, dtype=np.float64)
        tail = a.shape[1:]
        w = int(np.prod(tail))
        flat = a.reshape(len(a), w)
        offs = self._blocks()
        parts = {q: flat[offs[q]:offs[q + 1]] for q in range(self.comm.size)
                 if q != self.comm.rank and self.recv_counts[q]}
        sizes = np.zeros(self.comm.size, dtype=np.int64)
        for q, rows in self.send.items():
            sizes[q] = len(rows)
        data, _ = alltoallv_known(self.comm, parts, w, sizes)
        out = np.zeros((n, w))
        start = 0
        for q in sorted(self.send):
            k = len(self.send[q])
            np.add.at(out, self.send[q], data[start:start + k])
            start += k
        return out.reshape((n,) + tail)

    def state(self) -> dict:
        sizes = np.array([len(self.send.get(q, ())) for q in range(self.comm.size)],
                         dtype=np.int64)
        rows = (np.concatenate([self.send[q] for q in sorted(self.send)])
                if self.send else np.zeros(0, dtype=np.int64))
        return {"halo_send_sizes": sizes, "halo_send_rows": rows.astype(np.int64),
                "halo_recv": self.recv_counts.copy(), "halo_gid": self.gid.copy(),
                "halo_voxel": np.array(np.nan if self.voxel is None else self.voxel),
                "halo_built": self.built.copy()}

    def restore(self, d: dict) -> None:
        if len(d["halo_send_sizes"]) != self.comm.size:
            raise DEMError(f"checkpoint: written on {len(d['halo_send_sizes'])} ranks, restored "
                           f"on {self.comm.size}; a partitioned DEM restarts on as many ranks")
        offs = np.concatenate([[0], np.cumsum(d["halo_send_sizes"])])
        self.send = {q: d["halo_send_rows"][offs[q]:offs[q + 1]].copy()
                     for q in range(self.comm.size) if q != self.comm.rank}
        self.recv_counts = d["halo_recv"].copy()
        self.gid = d["halo_gid"].copy()
        self.n_ghost = len(self.gid)
        self.built = np.array(d.get("halo_built", np.zeros(2)), dtype=np.int64)
        h = float(d.get("halo_voxel", np.nan))  # the grid the saved ghosts were chosen on
        if np.isfinite(h) and h != self.voxel:
            self.voxel, self._region, self._dilated = h, None, {}


def alltoallv_known(comm, parts: dict, width: int, counts) -> tuple[np.ndarray, np.ndarray]:
    """:func:`alltoallv` when the receiver already knows how many rows each rank sends
    (``counts``; the per-step refresh needs no count exchange)."""
    counts = np.asarray(counts, dtype=np.int64)
    out = np.empty((int(counts.sum()), width))
    offs = np.concatenate([[0], np.cumsum(counts)])
    me = comm.rank
    reqs = []
    for q in range(comm.size):
        if counts[q] and q != me:
            reqs.append(comm.Irecv(out[offs[q]:offs[q + 1]], source=q, tag=78))
    for q, a in parts.items():
        if len(a) and q != me:
            reqs.append(comm.Isend(np.ascontiguousarray(a, dtype=np.float64), dest=q, tag=78))
    if counts[me]:
        out[offs[me]:offs[me + 1]] = parts[me]
    for r in reqs:
        r.Wait()
    return out, counts
