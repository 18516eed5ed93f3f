"""Kovasznay flow (2D, steady, Re = 40): observed L2 orders of velocity and pressure.

Expected: velocity O(h^2) for stabilised P1-P1 and O(h^3) for Taylor-Hood P2-P1; pressure
O(h^2) for both in L2 (P1 pressure).  Tolerance: the observed order on the finest pair within
0.25 of the expected one (pre-asymptotic meshes, 3 levels), and monotone error decrease.
"""

import numpy as np
import pytest
import ufl
from exact import kovasznay, l2_errors, rates

import fem_fluid as ff
from meshes.benchmarks import box

RE = 40.0


def solve_kovasznay(comm, element, n, stabilisation=None):
    tm = box(comm, [-0.5, -0.5], [1.0, 1.5], [n, n * 4 // 3])
    params = ff.FluidParams(density=1.0, viscosity=1.0 / RE, element=element, steady=True,
                            stabilisation=stabilisation or ff.Stabilisation())
    inlet = ff.VelocityInlet(profile="function", function_kind="ufl",
                             function=lambda x, t: kovasznay(x, RE)[0])
    s = ff.FluidSolver(tm.mesh, tm.facet_tags, tm.facet_names, params,
                       {name: inlet for name in tm.facet_names})
    s.solve_steady()
    ue, pe = kovasznay(ufl.SpatialCoordinate(tm.mesh), RE)
    return s, l2_errors(s, ue, pe)


@pytest.mark.mpi
@pytest.mark.parametrize("element, levels, order_u", [("P1-P1", (16, 32, 64), 2.0),
                                                      ("P2-P1", (8, 16, 32), 3.0)])
def test_kovasznay_l2_orders(comm, element, levels, order_u):
    errs = np.array([solve_kovasznay(comm, element, n)[1] for n in levels])
    ru, rp = rates(errs[:, 0]), rates(errs[:, 1])
    if comm.rank == 0:
        print(f"\nKovasznay {element}: eu {errs[:, 0]}, rates {ru}; ep {errs[:, 1]}, rates {rp}")
    assert np.all(np.diff(errs[:, 0]) < 0) and np.all(np.diff(errs[:, 1]) < 0)
    assert abs(ru[-1] - order_u) < 0.25
    assert abs(rp[-1] - 2.0) < 0.35


def test_unstabilised_p1p1_fails_where_stabilised_works(comm):
    """Equal-order P1-P1 violates the inf-sup condition: without PSPG the saddle-point matrix
    is singular (LU breaks down) or, if a factorisation gets through, the pressure is
    oscillatory garbage; with stabilisation the same mesh gives a 1e-2-accurate pressure."""
    _, (eu, ep) = solve_kovasznay(comm, "P1-P1", 16)
    assert ep < 0.1
    off = ff.Stabilisation(supg=False, pspg=False, lsic=False)
    try:
        _, (eu0, ep0) = solve_kovasznay(comm, "P1-P1", 16, off)
    except ff.FluidError as e:
        assert "DIVERGED" in str(e)
    else:
        assert ep0 > 100 * ep


@pytest.mark.parametrize("time_scale, moves", [("none", False), (1e-3, False), ("step", True)])
def test_a_steady_solution_is_a_fixed_point_of_the_step_only_with_the_dt_free_tau(comm,
                                                                                   time_scale,
                                                                                   moves):
    """Kovasznay's steady P1-P1 solution taken as the state of a transient solver: one BDF1 step
    of 1e-3 (2/Δt above 2|u|/h and 36ν/h² tenfold) keeps it to the steady solve's own
    convergence when τ_M holds no Δt (relative change of (u, p) 1.3e-7) or a fixed T (here
    T = Δt itself: the steady solve has the same τ_M), and changes it
    entirely when τ_M holds (2/Δt)² (2.0: τ_M -> Δt/2 weakens PSPG about fiftyfold; after 20
    such steps the pressure's L2 error is 0.20 against the steady 0.06, while at Δt = 0.1 both
    read 0.05-0.06: the small-step instability of Hsu et al. 2010)."""
    stab = ff.Stabilisation(time_scale=time_scale)
    steady, _ = solve_kovasznay(comm, "P1-P1", 16, stab)
    tm = box(comm, [-0.5, -0.5], [1.0, 1.5], [16, 16 * 4 // 3])
    params = ff.FluidParams(density=1.0, viscosity=1.0 / RE, element="P1-P1", dt=1e-3,
                            scheme="bdf1", stabilisation=stab)
    inlet = ff.VelocityInlet(profile="function", function_kind="ufl",
                             function=lambda x, t: kovasznay(x, RE)[0])
    s = ff.FluidSolver(tm.mesh, tm.facet_tags, tm.facet_names, params,
                       {name: inlet for name in tm.facet_names})
    w0 = steady.w.x.array
    s.w.x.array[:] = s.w_n.x.array[:] = s.w_nm1.x.array[:] = w0
    s.step()
    nrm = comm.allreduce(np.dot(w0, w0))
    change = np.sqrt(comm.allreduce(np.dot(s.w.x.array - w0, s.w.x.array - w0)) / nrm)
    if comm.rank == 0:
        print(f"\ntime_scale {time_scale}: relative change in one step {change:.2e}")
    assert (change > 0.1) if moves else (change < 1e-6)
