r"""Turbulent dispersion of particles by a discrete random walk (eddy interaction model).

A RANS fluid carries only the mean velocity; the eddies that scatter particles across it are
modelled (Gosman & Ioannides 1983, J. Energy 7:482, in the form of the ANSYS Fluent Theory Guide
§ 12.2.2.2): each particle meets a sequence of eddies, each with an isotropic Gaussian fluctuation
u' = ζ √(2k/3) (ζ ~ N(0, 1) per component) that it feels for the eddy interaction time
min(τ_e, t_cross), where τ_e = 2 T_L with the Lagrangian integral time T_L = 0.15 k/ε, and the
eddy-crossing time t_cross = -τ_p ln(1 - L_e / (τ_p |u - v|)) with the eddy size
L_e = C_μ^¾ k^{3/2}/ε (no crossing when L_e >= τ_p |u - v|) and τ_p the particle's Stokes
relaxation time.  A tracer's dispersion then grows as ⟨x_i²⟩ = 2 D t with the eddy diffusivity
D = (2k/3) T_L = 0.1 k²/ε, about ν_t / 0.9 (Taylor 1921), which the tests check.

Scene: ``[coupling] dispersion = "random-walk"`` (needs ``fluid.turbulence``), ``dispersion_seed``.
The draws are counter-based: the j-th eddy of the particle with global id g gets ζ as a hash
of (seed, g, j) (:func:`normals`), so a particle meets the same eddies whichever rank owns it
and in whatever order the particles are stepped: results do not depend on the rank count, and a
checkpoint needs only each particle's eddy count.
"""

from __future__ import annotations

import numpy as np

T_L_COEFF = 0.15  # T_L = 0.15 k/ε for k-ε models (Fluent Theory Guide, eq. 12.2-29)
C_MU = 0.09


_GOLDEN = np.uint64(0x9E3779B97F4A7C15)


def _mix(z: np.ndarray) -> np.ndarray:
    """The splitmix64 finaliser (Steele, Lea & Flood 2014, OOPSLA), a bijection of uint64 whose
    outputs for consecutive inputs pass BigCrush: a counter-based generator."""
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


def normals(seed: int, gid: np.ndarray, count: np.ndarray) -> np.ndarray:
    """(n, 3) standard normal numbers for draw ``count[i]`` of particle ``gid[i]``: a pure
    function of (seed, gid, count), by the Box-Muller transform of four uniforms."""
    with np.errstate(over="ignore"):  # uint64 arithmetic wraps, as meant
        g = np.asarray(gid).astype(np.uint64)
        c = np.asarray(count).astype(np.uint64)
        stream = _mix(_mix(np.uint64(seed) * _GOLDEN + _GOLDEN) ^ (g * _GOLDEN))
        base = _mix(stream + c * np.uint64(4) * _GOLDEN)
        bits = np.stack([_mix(base + np.uint64(k) * _GOLDEN) for k in range(4)], axis=1)
    u = ((bits >> np.uint64(11)).astype(np.float64) + 0.5) * 2.0**-53  # (0, 1)
    r = np.sqrt(-2.0 * np.log(u[:, 0::2]))
    phi = 2.0 * np.pi * u[:, 1::2]
    z = np.concatenate([r * np.cos(phi), r * np.sin(phi)], axis=1)
    return z[:, :3]


class RandomWalk:
    """Eddy fluctuations per particle (by global id), renewed when their interaction time ends."""

    def __init__(self, seed: int = 0):
        self.seed = int(seed)
        self.u_prime = np.zeros((0, 3))
        self.t_end = np.zeros(0)
        self.count = np.zeros(0)  # eddies each gid has met (float: it travels with the others)
        self.eddies = 0  # eddies drawn so far
        self.short_eddies = 0  # of those, shorter than the coupling step (amplitude scaled)

    def _grow(self, n_gid: int) -> None:
        if n_gid > len(self.t_end):
            m = max(n_gid, 2 * len(self.t_end), 64)
            u, t, c = np.zeros((m, 3)), np.full(m, -np.inf), np.zeros(m)
            u[: len(self.t_end)] = self.u_prime
            t[: len(self.t_end)] = self.t_end
            c[: len(self.t_end)] = self.count
            self.u_prime, self.t_end, self.count = u, t, c

    def tables(self, n_gid: int) -> list:
        """The per-gid arrays, at least ``n_gid`` long (what a particle that changes rank takes
        along)."""
        self._grow(n_gid)
        return [self.u_prime, self.t_end, self.count]

    def fluctuation(self, t: float, gid: np.ndarray, k: np.ndarray, eps: np.ndarray,
                    u_rel: np.ndarray, tau_p: np.ndarray, dt: float = 0.0) -> np.ndarray:
        """u' (n, 3) of the particles ``gid`` at time ``t``, held for the coupling step ``dt``;
        those whose eddy has expired meet a new one, from the local k, ε (floored at 0),
        |u - v| ``u_rel`` and Stokes time ``tau_p``.  With ``dt`` an eddy is felt for the whole
        steps nearest its interaction time t_int (at least one: near walls, where ε is large,
        eddies are shorter than the step), its amplitude scaled by √(t_int/(m dt)): the
        dispersion u'² t_int per eddy stays right."""
        self._grow(int(gid.max()) + 1 if len(gid) else 0)
        idx = np.flatnonzero(self.t_end[gid] <= t)
        new = gid[idx]
        if len(new):
            kk = np.maximum(k[idx], 0.0)
            ee = np.maximum(eps[idx], 1e-30)
            zeta = normals(self.seed, new, self.count[new])
            self.count[new] += 1
            tau_e = 2.0 * T_L_COEFF * kk / ee
            L_e = C_MU**0.75 * kk**1.5 / ee
            ratio = L_e / np.maximum(tau_p[idx] * u_rel[idx], 1e-300)
            with np.errstate(divide="ignore", invalid="ignore"):
                t_cross = np.where(ratio < 1.0, -tau_p[idx] * np.log1p(-np.minimum(ratio, 1.0)),
                                   np.inf)
            t_int = np.minimum(tau_e, t_cross)
            amp = np.sqrt(2.0 * kk / 3.0)
            if dt > 0:
                # an eddy is felt for whole steps: the nearest number m >= 1 of them, its
                # amplitude scaled by √(t_int / (m dt)) so that u'² t_int, the dispersion it
                # gives, stays right (held to the first step boundary after t_int instead, each
                # eddy lasted dt/2 too long on average: D 25 % high at t_int = 2 dt)
                x = t_int / dt
                m = np.maximum(1.0, np.floor(x + 0.5))
                amp = amp * np.sqrt(np.where(np.isfinite(x), x / m, 1.0))
                self.short_eddies += int(np.count_nonzero(x < 1.0))
                self.t_end[new] = t + (m - 0.5) * dt  # ends between the m-th and next boundary
            else:
                self.t_end[new] = t + t_int
            self.u_prime[new] = zeta * amp[:, None]
            self.eddies += len(new)
        return self.u_prime[gid]

    # --- checkpoint ---------------------------------------------------------------------------
    def state(self) -> dict:
        return {"dispersion_u": self.u_prime.copy(), "dispersion_t": self.t_end.copy(),
                "dispersion_count": self.count.copy(),
                "dispersion_eddies": np.array([self.eddies, self.short_eddies])}

    def restore(self, d: dict) -> None:
        self.u_prime = d["dispersion_u"].copy()
        self.t_end = d["dispersion_t"].copy()
        self.count = (d["dispersion_count"].copy() if "dispersion_count" in d
                      else np.zeros(len(self.t_end)))
        self.eddies, self.short_eddies = (int(v) for v in d["dispersion_eddies"])
