"""Archimedes' buoyancy F = -ρ V_p g, for scenes whose fluid pressure leaves out the hydrostatic
part (no gravity in the fluid, or no ``pressure-gradient`` force)."""

from numba import njit


@njit(cache=True)
def force(vp, rho, g, out):
    for k in range(3):
        out[k] -= rho * vp * g[k]
