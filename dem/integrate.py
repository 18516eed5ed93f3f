"""Velocity Verlet for translation and rotation (spheres: I = 2/5 m R²).

    v(t + dt/2) = v(t) + dt/2 F(t)/m,   x(t + dt) = x(t) + dt v(t + dt/2),
    v(t + dt)   = v(t + dt/2) + dt/2 F(t + dt)/m,
and the same for ω with the torque and the moment of inertia (Allen & Tildesley 1987, ch. 3).
Forces are evaluated with the half-step velocities, as in LIGGGHTS.

External fluid forces enter through the kick: a constant part F_ext (pressure gradient, lift,
...) and a drag β (u - v) with β >= 0 treated implicitly in v, so that particles whose relaxation
time m/β is far below dt stay stable:  v_new = (v + h (F + F_ext + β u)/m) / (1 + h β / m).
A virtual (added) mass m_a, the -m_a dv/dt part of the virtual-mass force, joins m on the left:
(m + m_a) dv/dt = F + F_ext + β (u - v) + m g.
With external forces each kick also adds h v_new to ``v_sum``: the drag the particle felt over
the kicks is then exactly β (Σh u - v_sum), the impulse the fluid must be given back.
"""

from __future__ import annotations

from numba import njit, prange


@njit(cache=True)
def _with_added_mass(m, m_a):
    """1/(m + m_a) and the factor m/(m + m_a) of gravity (exactly 1 without added mass)."""
    if m_a == 0.0:
        return 1.0 / m, 1.0
    inv = 1.0 / (m + m_a)
    return inv, m * inv


@njit(cache=True, parallel=True)
def kick(v, omega, F, T, mass, inertia, n, h, gravity, has_ext, ext_F, ext_T, beta, u_fluid,
         added, v_sum):
    for i in prange(n):
        inv_m = 1.0 / mass[i]
        inv_i = 1.0 / inertia[i]
        if has_ext:
            inv_m, gf = _with_added_mass(mass[i], added[i])
            a = h * beta[i] * inv_m
            for d in range(3):
                v[i, d] = (v[i, d] + h * ((F[i, d] + ext_F[i, d] + beta[i] * u_fluid[i, d]) * inv_m
                                          + gf * gravity[d])) / (1.0 + a)
                v_sum[i, d] += h * v[i, d]
                omega[i, d] += h * (T[i, d] + ext_T[i, d]) * inv_i
        else:
            for d in range(3):
                v[i, d] += h * (F[i, d] * inv_m + gravity[d])
                omega[i, d] += h * T[i, d] * inv_i


@njit(cache=True, parallel=True)
def kick_drift(x, v, omega, F, T, mass, inertia, n, h, dt, gravity, has_ext, ext_F, ext_T, beta,
               u_fluid, added, v_sum, x_ref, limit2):
    """:func:`kick` by h, then x += dt v, in one sweep over the particles; returns how many
    particles are now farther than sqrt(limit2) from x_ref (the positions of the last
    neighbour-list build), or not finite."""
    moved = 0
    for i in prange(n):
        inv_m = 1.0 / mass[i]
        inv_i = 1.0 / inertia[i]
        d2 = 0.0
        gf = 1.0
        if has_ext:
            inv_m, gf = _with_added_mass(mass[i], added[i])
        for d in range(3):
            if has_ext:
                v[i, d] = (v[i, d] + h * ((F[i, d] + ext_F[i, d] + beta[i] * u_fluid[i, d]) * inv_m
                                          + gf * gravity[d])) / (1.0 + h * beta[i] * inv_m)
                v_sum[i, d] += h * v[i, d]
                omega[i, d] += h * (T[i, d] + ext_T[i, d]) * inv_i
            else:
                v[i, d] += h * (F[i, d] * inv_m + gravity[d])
                omega[i, d] += h * T[i, d] * inv_i
            x[i, d] += dt * v[i, d]
            e = x[i, d] - x_ref[i, d]
            d2 += e * e
        if not d2 <= limit2:  # NaN too: the rebuild that follows names the particle
            moved += 1
    return moved
