"""Pressure-gradient force F = -V_p ∇p (Anderson & Jackson 1967); with gravity in the fluid, ∇p
holds the hydrostatic part and so the buoyancy: do not add ``buoyancy`` as well."""

from numba import njit


@njit(cache=True)
def force(vp, grad_p, out):
    for k in range(3):
        out[k] -= vp * grad_p[k]
