"""Schiller & Naumann (1933) single-sphere drag, C_d = 24/Re (1 + 0.15 Re^0.687) (0.44 above
Re = 1000), with Wen & Yu's (1966, Chem. Eng. Prog. Symp. Ser. 62:100) voidage correction:

    F = ½ ρ C_d (π d²/4) |w| w ε^(-1.65),   Re = ε ρ d |w| / μ,   w = u - v.

Model-A drag (pressure-gradient force apart): U/u_t = ε^4.65 in a Stokes bed (Richardson-Zaki)."""

import math

from numba import njit


@njit(cache=True)
def cd_re(re):
    """C_d Re of Schiller-Naumann (24 at Re = 0)."""
    if re < 1000.0:
        return 24.0 * (1.0 + 0.15 * re**0.687)
    return 0.44 * re


@njit(cache=True)
def beta(d, eps, w, rho, mu):
    """β (kg/s), F = β (u - v): (π/8) μ d (C_d Re) ε^(-2.65)."""
    re = eps * rho * d * w / mu
    return 0.125 * math.pi * mu * d * cd_re(re) * eps**-2.65
