"""Beetstra, van der Hoef & Kuipers (2007), AIChE J. 53:489, eq. 9 (monodisperse): lattice-
Boltzmann fit of the drag normalised by Stokes' law at the superficial velocity, φ = 1 - ε,

    F/(3π μ d ε|w|) = 10 φ/ε² + ε² (1 + 1.5 √φ)
        + 0.413 Re/(24 ε²) (1/ε + 3 ε φ + 8.4 Re^-0.343) / (1 + 10^(3φ) Re^(-(1 + 4φ)/2)),

with Re = ε ρ d |w| / μ; the first term is Carman-Kozeny (180/150 of Ergun's viscous term)."""

import math

from numba import njit


@njit(cache=True)
def normalised(eps, re):
    phi = 1.0 - eps
    f = 10.0 * phi / eps**2 + eps**2 * (1.0 + 1.5 * math.sqrt(phi))
    if re > 0.0:
        f += (0.413 * re / (24.0 * eps**2) * (1.0 / eps + 3.0 * eps * phi + 8.4 * re**-0.343)
              / (1.0 + 10.0 ** (3.0 * phi) * re ** (-0.5 * (1.0 + 4.0 * phi))))
    return f


@njit(cache=True)
def beta(d, eps, w, rho, mu):
    return 3.0 * math.pi * mu * d * eps * normalised(eps, eps * rho * d * w / mu)
