"""Di Felice (1994), Int. J. Multiphase Flow 20:153, eq. 12-14: single-sphere drag (Dallavalle's
C_d) times the voidage function ε^(-χ), χ = 3.7 - 0.65 exp(-(1.5 - log10 Re)²/2):

    F = ½ ρ C_d (π d²/4) ε² |w| w ε^(-χ),   Re = ε ρ d |w| / μ,   w = u - v.

F is the drag with the pressure-gradient force counted apart (VANS model A); in a homogeneous
bed at equilibrium it gives U/u_t = ε^(χ+1) ≈ ε^4.7, Richardson-Zaki's low-Re exponent."""

import math

from numba import njit


@njit(cache=True)
def cd_re_dallavalle(re):
    """C_d Re with C_d = (0.63 + 4.8/√Re)² (Dallavalle 1948); finite at Re = 0 (23.04)."""
    s = 0.63 * math.sqrt(re) + 4.8
    return s * s


@njit(cache=True)
def chi(re):
    if re <= 0.0:
        return 3.7
    a = 1.5 - math.log10(re)
    return 3.7 - 0.65 * math.exp(-0.5 * a * a)


@njit(cache=True)
def beta(d, eps, w, rho, mu):
    """Drag coefficient β (kg/s), F = β (u - v): (π/8) μ d (C_d Re) ε^(1-χ)."""
    re = eps * rho * d * w / mu
    return 0.125 * math.pi * mu * d * cd_re_dallavalle(re) * eps ** (1.0 - chi(re))
