"""Rate-controlled insertion of particles ("birth rate", as in EDEM and LIGGGHTS insert/stream).

An :class:`Inserter` adds, at the start of an interval, the particles a constant rate lets in
over it: through a disk (each particle placed upstream of the disk, where it is now if it
crosses the disk at a random moment of the interval, moving with the insertion velocity: at the
interval's end the stream fills the space behind the disk uniformly, as LIGGGHTS' insert/stream
does from its extruded volume), or at random in a box.  Positions
never overlap existing or new particles; what cannot be placed is carried over to the next call
and counted.  Random numbers come from one seeded generator whose state is checkpointed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .errors import DEMError, require

SIZE_KINDS = ("constant", "uniform", "normal", "discrete")


@dataclass(frozen=True)
class SizeDistribution:
    """Particle diameters: ``constant`` (d), ``uniform`` (d_min..d_max), ``normal`` (mean d,
    std, truncated to mean ± 3 std and > 0), ``discrete`` (values with weights)."""

    kind: str = "constant"
    d: float = 1e-4
    d_min: float = 0.0
    d_max: float = 0.0
    std: float = 0.0
    values: tuple = ()
    weights: tuple = ()

    def __post_init__(self):
        require(self.kind in SIZE_KINDS, "size.kind", self.kind, f"one of {SIZE_KINDS}")
        if self.kind in ("constant", "normal"):
            require(self.d > 0, "size.d", self.d, "must be > 0 (m)")
        if self.kind == "normal":
            require(0 <= self.std < self.d / 3, "size.std", self.std, "must be in [0, d/3)")
        if self.kind == "uniform":
            require(0 < self.d_min <= self.d_max, "size.d_min/d_max", (self.d_min, self.d_max),
                    "need 0 < d_min <= d_max")
        if self.kind == "discrete":
            require(len(self.values) > 0 and len(self.values) == len(self.weights)
                    and all(v > 0 for v in self.values) and all(w >= 0 for w in self.weights)
                    and sum(self.weights) > 0, "size.values/weights",
                    (self.values, self.weights), "equal-length lists, diameters > 0, weights >= 0")

    @property
    def largest(self) -> float:
        return {"constant": self.d, "uniform": self.d_max, "normal": self.d + 3 * self.std,
                "discrete": max(self.values) if self.values else 0.0}[self.kind]

    def sample(self, rng: np.random.Generator, k: int) -> np.ndarray:
        if self.kind == "constant":
            return np.full(k, self.d)
        if self.kind == "uniform":
            return rng.uniform(self.d_min, self.d_max, k)
        if self.kind == "normal":
            return np.clip(rng.normal(self.d, self.std, k), self.d - 3 * self.std,
                           self.d + 3 * self.std)
        w = np.asarray(self.weights, float)
        return rng.choice(np.asarray(self.values, float), size=k, p=w / w.sum())


@dataclass(frozen=True)
class Disk:
    """Insertion disk: centre, unit normal (the direction particles move in), radius."""

    centre: tuple
    normal: tuple
    radius: float


@dataclass(frozen=True)
class Box:
    lower: tuple
    upper: tuple


class Inserter:
    """Insert ``rate`` particles per second into ``region`` with ``velocity`` (m/s, plus a
    Gaussian spread of std ``velocity_spread`` per component), sizes from ``size``."""

    def __init__(self, region: Disk | Box, rate: float, velocity, size: SizeDistribution,
                 density: float, material: int = 0, velocity_spread: float = 0.0, seed: int = 0,
                 attempts: int = 50):
        require(rate >= 0 and math.isfinite(rate), "rate", rate, "must be >= 0 (particles/s)")
        require(density > 0, "density", density, "must be > 0 (kg/m^3)")
        require(velocity_spread >= 0, "velocity_spread", velocity_spread, "must be >= 0 (m/s)")
        self.region = region
        self.rate = float(rate)
        self.velocity = np.asarray(velocity, float)
        if self.velocity.shape != (3,):
            raise DEMError(f"velocity = {velocity!r}: three numbers (m/s)")
        self.size = size
        self.density = float(density)
        self.material = int(material)
        self.spread = float(velocity_spread)
        self.attempts = int(attempts)
        self.rng = np.random.default_rng(seed)
        self.owed = 0.0  # particles due but not yet placed
        # (global ids, the time after the interval's start at which each crosses the disk;
        # 0 in a box) of the last insert()
        self.last_added = (np.zeros(0, dtype=np.int64), np.zeros(0))
        self.inserted = 0
        self.missed = 0
        if isinstance(region, Disk):
            n = np.asarray(region.normal, float)
            require(np.linalg.norm(n) > 0 and region.radius > 0, "region", region,
                    "a disk needs a non-zero normal and a radius > 0")
            self._n = n / np.linalg.norm(n)
            a = np.eye(3)[np.argmin(np.abs(self._n))]
            self._t1 = np.cross(self._n, a)
            self._t1 /= np.linalg.norm(self._t1)
            self._t2 = np.cross(self._n, self._t1)
            require(self.velocity @ self._n > 0, "velocity", velocity,
                    "must cross the insertion disk along its normal (v·n > 0)")

    def _positions(self, k: int, dt: float) -> np.ndarray:
        rng = self.rng
        reg = self.region
        if isinstance(reg, Box):
            lo, hi = np.asarray(reg.lower, float), np.asarray(reg.upper, float)
            return lo + rng.random((k, 3)) * (hi - lo)
        r = reg.radius * np.sqrt(rng.random(k))
        phi = 2 * np.pi * rng.random(k)
        # crosses the disk within the coming interval: now up to v_n dt upstream of it (placed
        # downstream instead, the space within v_n dt behind the disk would be empty at the
        # interval's end, when the fluid sees the particles; a void of the step's thickness)
        travelled = -rng.random(k) * (self.velocity @ self._n) * dt
        return (np.asarray(reg.centre, float) + np.outer(r * np.cos(phi), self._t1)
                + np.outer(r * np.sin(phi), self._t2) + np.outer(travelled, self._n))

    def reach(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) of a box that holds every new sphere of the next ``insert(.., dt)``: the
        centres it may place, widened by its largest radius (an existing particle whose centre
        is farther from it than its own radius cannot be in the way)."""
        reg = self.region
        a = 0.5 * self.size.largest
        if isinstance(reg, Box):
            return np.asarray(reg.lower, float) - a, np.asarray(reg.upper, float) + a
        c = np.asarray(reg.centre, float)
        h = reg.radius + abs(float(self.velocity @ self._n)) * dt + a
        return c - h, c + h

    def insert(self, particles, dt: float, existing=None) -> int:
        """Insert what the rate owes over the coming interval ``dt``; returns how many were
        placed.  ``existing`` (x, radius): the particles new ones must not overlap, if not
        those of ``particles`` (a DEM split over ranks passes every rank's particles near the
        region, in the same order everywhere, so that every rank inserts the same ones)."""
        self.owed += self.rate * dt
        k = int(self.owed)
        self.last_added = (np.zeros(0, dtype=np.int64), np.zeros(0))
        if k == 0:
            return 0
        d = self.size.sample(self.rng, k)
        r_new = 0.5 * d
        if existing is None:
            n = particles.n
            alive = particles.alive[:n]
            old_x = particles.x[:n][alive]
            old_r = particles.radius[:n][alive]
        else:
            old_x, old_r = (np.asarray(a, float) for a in existing)
        tree = cKDTree(old_x) if len(old_x) else None
        rmax_old = float(old_r.max()) if len(old_r) else 0.0
        placed_x, placed_r = [], []
        for i in range(k):
            for _ in range(self.attempts):
                p = self._positions(1, dt)[0]
                ok = True
                if tree is not None:
                    for j in tree.query_ball_point(p, r_new[i] + rmax_old):
                        if np.linalg.norm(p - old_x[j]) < r_new[i] + old_r[j]:
                            ok = False
                            break
                if ok:
                    for q, rq in zip(placed_x, placed_r):
                        if np.linalg.norm(p - q) < r_new[i] + rq:
                            ok = False
                            break
                if ok:
                    placed_x.append(p)
                    placed_r.append(r_new[i])
                    break
        m = len(placed_x)
        self.owed -= m  # the shortfall stays owed
        self.missed += k - m
        if m:
            v = self.velocity + (self.rng.normal(0, self.spread, (m, 3)) if self.spread else 0.0)
            x = np.array(placed_x)
            gids = particles.add(x, np.array(placed_r), self.density, material=self.material,
                                 v=v)
            delay = np.zeros(m)
            if isinstance(self.region, Disk):  # (a particle that does not move in: never)
                vn = np.broadcast_to(v, (m, 3)) @ self._n
                with np.errstate(divide="ignore"):
                    delay = np.where(vn > 0, ((np.asarray(self.region.centre) - x) @ self._n)
                                     / vn, np.inf)
            self.last_added = (np.asarray(gids, dtype=np.int64), delay)
        self.inserted += m
        return m

    def state(self) -> dict:
        return {"owed": self.owed, "inserted": self.inserted, "missed": self.missed,
                "rng": self.rng.bit_generator.state}

    def restore(self, d: dict) -> None:
        self.owed, self.inserted, self.missed = d["owed"], d["inserted"], d["missed"]
        self.rng.bit_generator.state = d["rng"]
