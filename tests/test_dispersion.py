"""The discrete random walk of coupling.dispersion against Taylor's dispersion law."""

import numpy as np
import pytest

from coupling.dispersion import C_MU, T_L_COEFF, RandomWalk, normals


@pytest.mark.parametrize("steps_per_eddy", [20, 2.5, 1.5, 0.25])
def test_tracers_spread_with_the_eddy_diffusivity(steps_per_eddy):
    """Tracers (no slip, so no eddy crossing) in homogeneous turbulence: each velocity component
    has variance 2k/3 and ⟨x_i²⟩ = 2 D t with D = (2k/3) T_L, T_L = 0.15 k/ε (Taylor 1921: the
    eddies last τ_e = 2 T_L, so x is a sum of t/τ_e independent steps u' τ_e).  20,000 tracers x
    3 components: the variance estimates scatter by about sqrt(2/60000) = 0.6 %; 3 % is 5 sigma.
    With eddies 4x shorter than the step (near a wall) the weaker, step-long fluctuation keeps the
    same diffusivity.  Eddies of 2.5 and 1.5 steps are felt for 3 and 2 steps, weaker by
    √(2.5/3) and √(1.5/2): held to the first step boundary after their end at full strength
    instead, they overstated D by 19 % and 33 % (measured)."""
    k, eps = 2.0, 300.0
    n = 20000
    walk = RandomWalk(seed=1)
    gid = np.arange(n)
    T_L = T_L_COEFF * k / eps
    dt = 2 * T_L / steps_per_eddy
    x = np.zeros((n, 3))
    steps = int(40 * max(steps_per_eddy, 1))  # 40 eddy lifetimes, or 40 steps
    var_u = []
    for i in range(steps):
        u = walk.fluctuation(i * dt, gid, np.full(n, k), np.full(n, eps), np.zeros(n),
                             np.full(n, 1e-9), dt)
        if i % max(int(steps_per_eddy), 1) == 0:
            var_u.append(np.mean(u**2))
        x += u * dt
    held = max(1.0, np.floor(steps_per_eddy + 0.5))  # whole steps an eddy is felt for
    assert np.mean(var_u) == pytest.approx(2 * k / 3 * steps_per_eddy / held, rel=0.01)
    D = 2 * k / 3 * T_L
    assert np.mean(x**2) / (2 * steps * dt) == pytest.approx(D, rel=0.03)
    assert walk.eddies == n * int(np.ceil(steps / held))


def test_a_fast_particle_crosses_the_eddy_before_it_decays():
    """t_int = min(τ_e, -τ_p ln(1 - L_e/(τ_p |u - v|))), L_e = C_μ^¾ k^{3/2}/ε."""
    k, eps, tau = 1.0, 100.0, 1e-3
    L_e = C_MU**0.75 * k**1.5 / eps
    walk = RandomWalk()
    slips = np.array([0.0, 2 * L_e / tau, 100 * L_e / tau])  # trapped, crossing, fast crossing
    walk.fluctuation(0.0, np.arange(3), np.full(3, k), np.full(3, eps), slips, np.full(3, tau))
    tau_e = 2 * T_L_COEFF * k / eps
    expected = [tau_e, min(tau_e, -tau * np.log(1 - 0.5)), -tau * np.log(1 - 0.01)]
    assert walk.t_end[:3] == pytest.approx(expected, rel=1e-12)
    assert walk.t_end[2] < walk.t_end[1] < walk.t_end[0]


def test_no_turbulence_no_fluctuation_and_a_restart_draws_the_same_eddies():
    walk = RandomWalk(seed=5)
    u0 = walk.fluctuation(0.0, np.arange(4), np.zeros(4), np.ones(4), np.zeros(4), np.ones(4))
    assert np.all(u0 == 0.0)
    k, e = np.full(6, 1.0), np.full(6, 10.0)
    walk.fluctuation(0.0, np.arange(6), k, e, np.zeros(6), np.ones(6))
    saved = walk.state()
    a = walk.fluctuation(1.0, np.arange(6), k, e, np.zeros(6), np.ones(6))
    other = RandomWalk(seed=5)  # the scene's seed; the state holds each particle's eddy count
    other.restore(saved)
    b = other.fluctuation(1.0, np.arange(6), k, e, np.zeros(6), np.ones(6))
    assert np.array_equal(a, b) and other.eddies == walk.eddies


def test_each_particle_meets_the_same_eddies_whoever_steps_it():
    """Counter-based draws: the eddies of particle g depend on (seed, g, its eddy count) only,
    so one walk over all particles and two walks over halves in another order (two ranks, and
    one particle handed over between them with its per-gid rows) give the same u'."""
    rng = np.random.default_rng(0)
    n = 40
    k, e = rng.uniform(0.5, 2.0, n), rng.uniform(5.0, 20.0, n)
    u_rel, tau = rng.uniform(0, 1, n), np.full(n, 1e-3)
    one = RandomWalk(seed=3)
    a, b = RandomWalk(seed=3), RandomWalk(seed=3)
    mine = {0: np.arange(0, n, 2), 1: np.arange(1, n, 2)[::-1]}
    for step in range(30):
        t = 0.01 * step
        want = one.fluctuation(t, np.arange(n), k, e, u_rel, tau, 0.01)
        got = np.empty_like(want)
        for walk, r in ((a, 0), (b, 1)):
            g = mine[r]
            got[g] = walk.fluctuation(t, g, k[g], e[g], u_rel[g], tau[g], 0.01)
        assert np.array_equal(got, want), step
        if step == 10:  # particle 4 moves from a to b with its rows, as ownership hands it over
            for src, dst in zip(a.tables(n), b.tables(n)):
                dst[4] = src[4]
            mine = {0: mine[0][mine[0] != 4], 1: np.append(mine[1], 4)}
    assert one.eddies == a.eddies + b.eddies > n


def test_the_counter_based_normals_are_standard_normal_and_independent():
    """Moments of 200,000 draws within 5 standard errors; draws of neighbouring gids, counts
    and seeds uncorrelated (|r| < 5/sqrt(N))."""
    N = 200_000
    z = normals(0, np.arange(N), np.zeros(N))
    se = 5 / np.sqrt(N)
    assert np.all(np.abs(z.mean(axis=0)) < se)
    assert np.all(np.abs(z.var(axis=0) - 1) < 5 * np.sqrt(2 / N))
    assert abs(np.mean(z[:, 0] ** 4) - 3) < 5 * np.sqrt(96 / N)
    for other in (normals(0, np.arange(N), np.ones(N)), normals(1, np.arange(N), np.zeros(N)),
                  normals(0, np.arange(1, N + 1), np.zeros(N))):
        assert abs(np.corrcoef(z[:, 0], other[:, 0])[0, 1]) < se
    assert np.all(np.abs(np.corrcoef(z.T)[np.triu_indices(3, 1)]) < se)
    assert np.array_equal(normals(7, [12, 5], [3, 0]), normals(7, [5, 12], [0, 3])[::-1])
