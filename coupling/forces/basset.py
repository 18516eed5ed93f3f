"""Basset history force on a sphere, F_B = K ∫ (dw/dτ) / √(t - τ) dτ with K = (3/2) d² √(π ρ μ)
and w = u - v the slip (Basset 1888; Maxey & Riley 1983, Phys. Fluids 26:883, eq. 6, without
the Faxén terms): the unsteady viscous drag of the boundary layer's diffusion.  Dilute and
creeping-flow (Re_p << 1) in origin; vansdem applies it as written at any Re and α_f.

Discretised at the fluid step Δ with w linear within each step (the kernel integrated
exactly, so its singularity costs nothing): the mean force over the step t_n..t_n+Δ is

    F̄_B = β_B [(w_{n+1} - w_n) + Σ_{k=1}^{M} c_k (w_{n+1-k} - w_{n-k})],
    β_B = 4 K / (3 √Δ),  c_k = (k+1)^{3/2} - 2 k^{3/2} + (k-1)^{3/2}

(vansdem's own quadrature: the product-integration rule of the kernel, averaged over the step).
The history sum is held over the step; the current step's term, with u held, is
β_B (v_n - v_{n+1}), which the DEM kicks take as a drag 2 β_B (v_n - v) towards the velocity
at the step's start (its mean over the step is β_B (v_n - v_{n+1}) for v linear in time): the
Basset force's stiffness is then as implicit as the drag's.  In the DEM sub-steps that drag
grows with v_n - v where the exact term grows with √(t - t_n): the scheme is first order in Δ
(tests/test_coupling.py: 0.34 % of v_t at Δ = τ/20, 0.65 % at τ/10).

The last M steps (``coupling.basset_steps``) are kept as slips; beyond them the kernel is a sum
of 28 exponentials, 1/√s = ∫ e^{-s μ} μ^{-1/2} dμ / √π by the trapezoidal rule in ln μ
(step 1; relative error below 3e-4 for s from M Δ to 1e3 M Δ, 2e-3 to 1e5 M Δ), each a running sum
updated once per step (the window-and-tail idea of van Hinsberg, ten Thije Boonkkamp & Clercx
2011, J. Comput. Phys. 230:1465; vansdem's own exponentials).  Cutting the tail instead errs by
a quarter of v_t at M Δ = τ in that test.  The history starts at the particle's first fluid
step (an initial slip is not charged as an impulsive start), and the fluid step must not
change while the history is in use."""

import math

import numpy as np
from numba import njit, prange

from ..bygid import grown
from ..errors import CouplingError

TAIL_REACH = 1e7  # the exponentials' reach, in units of the window M Δ


def coefficient(d, rho, mu):
    """K (kg/s^(1/2)) of spheres of diameter d (array)."""
    return 1.5 * d * d * math.sqrt(math.pi * rho * mu)


def weights(m: int) -> np.ndarray:
    """c_1 .. c_m of the history sum."""
    k = np.arange(1, m + 1, dtype=float)
    return (k + 1) ** 1.5 - 2 * k**1.5 + (k - 1) ** 1.5


def tail_exponentials(window: float):
    """(a, λ) with Σ a e^{-λ s} = 1/√s for s >= ``window``."""
    y = np.arange(math.log(1.0 / TAIL_REACH) - 8.0, 3.5, 1.0)
    lam = np.exp(y) / window
    return np.sqrt(lam / math.pi), lam


@njit(cache=True, parallel=True)
def _held(step, gid, beta_b, c, g, decay, enter, w, born, y, out):
    """out[i] = β_B (Σ_k c_k Δw + Σ_e g_e Y_e) and Y advanced by one step, for the rows ``gid``
    (see :meth:`BassetHistory.held`); one pass, no temporaries."""
    m = len(c)
    m1 = m + 1
    for i in prange(len(gid)):
        q = gid[i]
        first = max(born[q], 0)
        for d in range(3):
            s = 0.0
            for k in range(1, m + 1):
                j = step - k  # the interval j .. j + 1
                if j < first:
                    break
                s += c[k - 1] * (w[q, (j + 1) % m1, d] - w[q, j % m1, d])
            j = step - m
            leaving = w[q, (j + 1) % m1, d] - w[q, j % m1, d] if j >= first else 0.0
            for e in range(len(g)):
                s += g[e] * y[q, e, d]
                y[q, e, d] = decay[e] * y[q, e, d] + enter[e] * leaving
            out[i, d] = beta_b[i] * s


class BassetHistory:
    """The slip at the start of each of the last ``m`` + 1 fluid steps, by global id, in a ring
    shared by all particles (slot = step mod (m + 1)), and the tail's running sums Y (one per
    exponential); ``born``: each particle's first step."""

    def __init__(self, m: int):
        self.m = m
        self.c = weights(m)
        self.dt = 0.0
        self.w = np.zeros((0, m + 1, 3))
        self.born = np.zeros(0, dtype=np.int64)
        self.y = None

    def _tail_setup(self, dt: float) -> None:
        a, lam = tail_exponentials(self.m * dt)
        x = lam * dt
        self.decay = np.exp(-x)
        self.enter = np.exp(-x * self.m)  # e^{-λ M Δ}: weight of the interval leaving the window
        # the step mean of the kernel over an interval k steps back: e^{-λ (k-1) Δ} G, relative to
        # β_B = 4 K / (3 √Δ)
        self.g = 0.75 * math.sqrt(dt) * a * (-np.expm1(-x) / x) ** 2
        if self.y is None:
            self.y = np.zeros((len(self.w), len(a), 3))

    def record(self, step: int, gid, slip, dt: float) -> None:
        """The slip u - v of the particles ``gid`` at the start of fluid step ``step``."""
        if self.dt == 0.0:
            self.dt = dt
            self._tail_setup(dt)
        elif abs(dt - self.dt) > 1e-12 * self.dt:
            raise CouplingError(f"coupling.forces 'basset': the fluid step changed from "
                                f"{self.dt:g} to {dt:g} s; the history needs a fixed step")
        top = int(gid.max()) + 1 if len(gid) else 0
        self.w = grown(self.w, top, 0.0)
        self.born = grown(self.born, top, -1)
        self.y = grown(self.y, top, 0.0)
        fresh = gid[self.born[gid] < 0]
        self.born[fresh] = step
        self.w[gid, step % (self.m + 1)] = slip

    def held(self, step: int, gid, beta_b) -> np.ndarray:
        """β_B [Σ_k c_k (w_{n+1-k} - w_{n-k}) + the tail] (n, 3) at step n = ``step`` (after
        :meth:`record`); moves the interval leaving the window into the tail."""
        out = np.empty((len(gid), 3))
        _held(step, np.ascontiguousarray(gid, dtype=np.int64), np.ascontiguousarray(beta_b, float),
              self.c, self.g, self.decay, self.enter, self.w, self.born, self.y, out)
        return out

    def tables(self, n_gid: int) -> list:
        """The per-gid arrays, at least ``n_gid`` long (what a particle that changes rank takes
        along)."""
        self.w = grown(self.w, n_gid, 0.0)
        self.born = grown(self.born, n_gid, -1)
        if self.y is None:
            return [self.w, self.born]
        self.y = grown(self.y, n_gid, 0.0)
        return [self.w, self.born, self.y]

    def state(self) -> dict:
        return {"basset_w": self.w.copy(), "basset_born": self.born.copy(),
                "basset_y": self.y.copy() if self.y is not None else np.zeros(0),
                "basset_dt": np.array([self.dt])}

    def restore(self, d: dict) -> None:
        self.w, self.born = d["basset_w"].copy(), d["basset_born"].copy()
        self.dt = float(d["basset_dt"][0])
        if self.dt > 0:
            self.y = d["basset_y"].copy()
            self._tail_setup(self.dt)
