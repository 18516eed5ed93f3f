"""Saffman (1965, J. Fluid Mech. 22:385; 1968 corrigendum) shear lift with Mei's (1992, Int. J.
Multiphase Flow 18:145, eq. 18) finite-Re correction f:

    F = 1.615 d² (ρ μ)^½ |ω|^-½ (w × ω) f,   w = u - v,  ω = ∇×u,
    f = (1 - 0.3314 β^½) exp(-Re_p/10) + 0.3314 β^½   (Re_p <= 40),   0.0524 (β Re_p)^½  (> 40),
    β = Re_s / (2 Re_p),  Re_p = ρ d |w| / μ,  Re_s = ρ d² |ω| / μ  (valid for Re_p <= 100)."""

import math

from numba import njit


@njit(cache=True)
def correction(re_p, re_s):
    b = 0.5 * re_s / re_p
    if re_p <= 40.0:
        sb = 0.3314 * math.sqrt(b)
        return (1.0 - sb) * math.exp(-0.1 * re_p) + sb
    return 0.0524 * math.sqrt(b * re_p)


@njit(cache=True)
def force(d, w, omega, rho, mu, out):
    """Adds the lift to ``out`` (3,); w, omega are (3,) arrays."""
    wm = math.sqrt(w[0] ** 2 + w[1] ** 2 + w[2] ** 2)
    om = math.sqrt(omega[0] ** 2 + omega[1] ** 2 + omega[2] ** 2)
    if wm <= 0.0 or om <= 0.0:
        return
    f = correction(rho * d * wm / mu, rho * d * d * om / mu)
    c = 1.615 * d * d * math.sqrt(rho * mu / om) * f
    out[0] += c * (w[1] * omega[2] - w[2] * omega[1])
    out[1] += c * (w[2] * omega[0] - w[0] * omega[2])
    out[2] += c * (w[0] * omega[1] - w[1] * omega[0])
