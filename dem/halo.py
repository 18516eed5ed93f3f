"""Ghost particles for a DEM split over MPI ranks.

Each rank advances the particles it owns (rows ``[0, n)`` of its :class:`ParticleSet`); copies
of the other ranks' particles that may touch one of them before the next neighbour-list
rebuild are kept as *ghost* rows ``[n, n + n_ghost)``.  A pair between an owned particle and a
ghost is evaluated on both ranks, each keeping the force on its own particle and its own copy of
the tangential history (LAMMPS' ``newton off``), so ghosts need their positions and velocities
refreshed every step but send nothing back.

Who owns what is the caller's (the coupling hands a particle to the rank whose fluid cell holds
its centre, :meth:`DEMSolver.migrate`).  Ghosts are chosen by boxes: a rank's box covers its
owned particles and its ``region`` (the box of its part of the domain, so that a particle about
to enter it is seen there first); a particle is sent to every rank whose box it is within
R + R_max + skin of (R_max the largest radius on any rank).  With compact parts that is close to
the contact shell; a rank whose part is a thin or bent shape gets more ghosts than it needs.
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


class Halo:
    """The ghost layer of one rank.

    Args:
        comm: the communicator the particles are split over (mpi4py).
        region: (lo, hi) corners of the box of this rank's part of the domain, or None (then
            only its particles make its box).
    """

    def __init__(self, comm, region=None):
        self.comm = comm
        self.region = None
        if region is not None:
            lo, hi = (np.asarray(a, float) for a in region)
            if lo.shape != (3,) or hi.shape != (3,):
                raise DEMError(f"halo region = {region!r}: two corners (lo, hi), 3 numbers each")
            self.region = (lo, hi)
        self.send: dict[int, np.ndarray] = {}  # rank -> owned rows it holds as ghosts
        self.recv_counts = np.zeros(comm.size, dtype=np.int64)  # ghosts from each rank
        self.n_ghost = 0
        self.gid = np.zeros(0, dtype=np.int64)  # the ghosts' ids as of the last build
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

    def _box(self, x) -> np.ndarray:
        lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
        if len(x):
            lo, hi = x.min(axis=0), x.max(axis=0)
        if self.region is not None:
            lo, hi = np.minimum(lo, self.region[0]), np.maximum(hi, self.region[1])
        return np.concatenate([lo, hi])

    def build(self, ps, n: int, reach: float) -> int:
        """Fetch the ghosts for owned rows ``[0, n)``: every other rank's particles within
        R + ``reach`` of this rank's box (``reach`` = R_max + skin, the same on every rank);
        they are written to rows ``[n, n + n_ghost)``.  Returns n_ghost (collective)."""
        comm = self.comm
        x, r = ps.x[:n], ps.radius[:n]
        boxes = np.array(comm.allgather(self._box(x)))
        parts = {}
        self.send = {}
        for q in range(comm.size):
            if q == comm.rank or not np.all(np.isfinite(boxes[q])):
                continue
            m = r + reach
            near = np.all((x + m[:, None] >= boxes[q, :3]) & (x - m[:, None] <= boxes[q, 3:]),
                          axis=1)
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
                "halo_recv": self.recv_counts.copy(), "halo_gid": self.gid.copy()}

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
