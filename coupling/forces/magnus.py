"""Magnus (spin) lift of Oesterlé & Bui Dinh (1998), Exp. Fluids 25:16, eq. 11:

    F = (π/8) ρ d² C_LR |w| (Ω × w)/|Ω|,   Ω = ½ ∇×u - ω_p  (rotation relative to the fluid),
    C_LR = 0.45 + (2Ω* - 0.45) exp(-0.075 Ω*^0.4 Re_p^0.7),   Ω* = d|Ω|/(2|w|),

which for Re_p -> 0 is Rubinow & Keller's (1961) F = (π/8) ρ d³ Ω × w (valid Re_p < 140)."""

import math

from numba import njit


@njit(cache=True)
def force(d, w, Om, rho, mu, out):
    """Adds the lift to ``out``; ``Om`` is the relative rotation Ω (3,)."""
    wm = math.sqrt(w[0] ** 2 + w[1] ** 2 + w[2] ** 2)
    om = math.sqrt(Om[0] ** 2 + Om[1] ** 2 + Om[2] ** 2)
    if wm <= 0.0 or om <= 0.0:
        return
    spin = 0.5 * d * om / wm
    re = rho * d * wm / mu
    c_lr = 0.45 + (2.0 * spin - 0.45) * math.exp(-0.075 * spin**0.4 * re**0.7)
    c = 0.125 * math.pi * rho * d * d * c_lr * wm / om
    out[0] += c * (Om[1] * w[2] - Om[2] * w[1])
    out[1] += c * (Om[2] * w[0] - Om[0] * w[2])
    out[2] += c * (Om[0] * w[1] - Om[1] * w[0])
