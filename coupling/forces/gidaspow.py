"""Gidaspow (1994, Multiphase Flow and Fluidization, eq. 5.3-5.4): Ergun's equation for ε < 0.8,
Wen & Yu above.  Per particle (V_p the particle volume, w = u - v interstitial):

    ε < 0.8:  F = V_p [150 (1-ε) μ / (ε d²) + 1.75 ρ |w| / d] w,

which in a fixed bed reproduces Ergun's pressure drop exactly (VANS model A: ε ∇p = n F)."""

import math

from numba import njit

from . import schiller_naumann


@njit(cache=True)
def beta(d, eps, w, rho, mu):
    if eps >= 0.8:
        return schiller_naumann.beta(d, eps, w, rho, mu)
    vp = math.pi * d**3 / 6.0
    return vp * (150.0 * (1.0 - eps) * mu / (eps * d * d) + 1.75 * rho * w / d)
