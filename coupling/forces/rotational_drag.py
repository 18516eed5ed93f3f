"""Fluid torque on a rotating sphere (Rubinow & Keller 1961; Dennis, Singh & Ingham 1980,
J. Fluid Mech. 101:257):

    T = (ρ/2) (d/2)^5 C_R |Ω| Ω,   Ω = ½ ∇×u - ω_p,   Re_R = ρ (d/2)² |Ω| / μ,
    C_R = 64π/Re_R (Re_R <= 32),   12.9/√Re_R + 128.4/Re_R (32 < Re_R < 1000),

whose Stokes limit is T = π μ d³ Ω."""

import math

from numba import njit


@njit(cache=True)
def torque(d, Om, rho, mu, out):
    om = math.sqrt(Om[0] ** 2 + Om[1] ** 2 + Om[2] ** 2)
    r = 0.5 * d
    re = rho * r * r * om / mu
    if re <= 32.0:
        c = math.pi * mu * d**3  # (ρ/2) r^5 (64π/Re_R) |Ω|
    else:
        c = 0.5 * rho * r**5 * (12.9 / math.sqrt(re) + 128.4 / re) * om
    for k in range(3):
        out[k] += c * Om[k]
