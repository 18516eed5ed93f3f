"""Rong, Dong & Yu (2013), Chem. Eng. Sci. 99:44, eq. 14: Di Felice's form with a voidage
exponent fitted to lattice-Boltzmann data of random packings (0.4 <= ε <= 0.9, Re <= 1000),

    χ = 2.65 (ε + 1) - (5.3 - 3.5 ε) ε² exp(-(1.5 - log10 Re)²/2)."""

import math

from numba import njit

from .di_felice import cd_re_dallavalle


@njit(cache=True)
def chi(eps, re):
    if re <= 0.0:
        return 2.65 * (eps + 1.0)
    a = 1.5 - math.log10(re)
    return 2.65 * (eps + 1.0) - (5.3 - 3.5 * eps) * eps * eps * math.exp(-0.5 * a * a)


@njit(cache=True)
def beta(d, eps, w, rho, mu):
    re = eps * rho * d * w / mu
    return 0.125 * math.pi * mu * d * cd_re_dallavalle(re) * eps ** (1.0 - chi(eps, re))
